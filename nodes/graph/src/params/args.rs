//! The ROS part of a node's command line: every `--ros-args ... [--]` section, as rcl
//! reads it (`-p`/`--param NAME:=VALUE`, `--params-file FILE`, `-r`/`--remap
//! [NODE:]__ns:=NS` and `__node:=NAME`, `--log-level LEVEL`); everything else is the
//! node's own flags.

use std::ffi::OsString;
use std::path::PathBuf;

use super::yaml::{scalar, Value};
use super::ParamError;

/// What the `--ros-args` sections say.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-p NAME:=VALUE`, in order (a later one wins).
    pub params: Vec<(String, Value)>,
    /// `--params-file FILE`, in order.
    pub files: Vec<PathBuf>,
    /// `-r __ns:=NS`: the node's namespace.
    pub namespace: Option<String>,
    /// `-r __node:=NAME`: the node's name.
    pub node_name: Option<String>,
    /// `--log-level LEVEL`.
    pub log_level: Option<String>,
}

/// Splits `argv` (without the program name) into the node's own arguments and the ROS
/// arguments. A remapping prefixed with a node name (`NODE:__ns:=/x`) applies only
/// when `NODE` is `node`, this node's default name (as in rcl).
///
/// # Errors
/// [`ParamError::Argument`] for a malformed or unsupported ROS argument.
pub fn split_ros_args(
    argv: impl IntoIterator<Item = OsString>,
    node: &str,
) -> Result<(Vec<OsString>, RosArgs), ParamError> {
    let mut own = Vec::new();
    let mut ros = RosArgs::default();
    let mut argv = argv.into_iter();
    let mut in_ros = false;
    while let Some(arg) = argv.next() {
        if !in_ros {
            if arg == "--ros-args" {
                in_ros = true;
            } else {
                own.push(arg);
            }
            continue;
        }
        let flag = utf8(&arg)?;
        let mut value = || {
            argv.next()
                .ok_or_else(|| bad(&flag, "needs a value"))
                .and_then(|v| utf8(&v))
        };
        match flag.as_str() {
            "--" => in_ros = false,
            "--ros-args" => {}
            "-p" | "--param" => {
                let v = value()?;
                let (name, text) = assignment(&flag, &v)?;
                let parsed = scalar(text).map_err(|e| bad(&flag, &format!("{v}: {e}")))?;
                ros.params.push((name.to_owned(), parsed));
            }
            "--params-file" => ros.files.push(PathBuf::from(value()?)),
            "-r" | "--remap" => {
                let v = value()?;
                remap(&mut ros, &flag, &v, node)?;
            }
            "--log-level" => {
                let v = value()?;
                if v.contains(":=") {
                    return Err(bad(&flag, "per-logger levels are not supported"));
                }
                ros.log_level = Some(v.to_lowercase());
            }
            other => {
                return Err(bad(
                    other,
                    "is not supported (supported: -p, --params-file, -r __ns:=, -r __node:=, --log-level)",
                ))
            }
        }
    }
    Ok((own, ros))
}

fn utf8(arg: &OsString) -> Result<String, ParamError> {
    arg.to_str()
        .map(str::to_owned)
        .ok_or_else(|| bad(&arg.to_string_lossy(), "is not UTF-8"))
}

fn bad(arg: &str, reason: &str) -> ParamError {
    ParamError::Argument(format!("--ros-args {arg} {reason}"))
}

/// `NAME:=VALUE` split at the first `:=`.
fn assignment<'a>(flag: &str, v: &'a str) -> Result<(&'a str, &'a str), ParamError> {
    v.split_once(":=")
        .filter(|(name, _)| !name.is_empty())
        .ok_or_else(|| bad(flag, &format!("{v}: expected NAME:=VALUE")))
}

fn remap(ros: &mut RosArgs, flag: &str, v: &str, node: &str) -> Result<(), ParamError> {
    let (from, to) = assignment(flag, v)?;
    // `NODE:FROM` applies to the node of that name only.
    let from = match from.rsplit_once(':') {
        Some((target, _)) if target != node => return Ok(()),
        Some((_, from)) => from,
        None => from,
    };
    match from {
        "__ns" => ros.namespace = Some(check_namespace(to)?),
        "__node" | "__name" => ros.node_name = Some(check_node_name(to)?),
        _ => {
            return Err(bad(
                flag,
                &format!("{v}: only __ns and __node can be remapped (the topic names are fixed)"),
            ))
        }
    }
    Ok(())
}

/// A ROS name token: a letter or `_`, then letters, digits, `_`.
fn is_token(t: &str) -> bool {
    let mut chars = t.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// An absolute namespace: `/` or `/token(/token)*`.
fn check_namespace(ns: &str) -> Result<String, ParamError> {
    let ok = ns == "/" || (ns.starts_with('/') && ns[1..].split('/').all(is_token));
    if ok {
        Ok(ns.to_owned())
    } else {
        Err(ParamError::Argument(format!(
            "--ros-args -r __ns:={ns}: a namespace is absolute, /name(/name)*, each name a letter or _ then letters, digits, _"
        )))
    }
}

fn check_node_name(name: &str) -> Result<String, ParamError> {
    if is_token(name) {
        Ok(name.to_owned())
    } else {
        Err(ParamError::Argument(format!(
            "--ros-args -r __node:={name}: a node name is a letter or _ then letters, digits, _"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn split(args: &[&str]) -> Result<(Vec<String>, RosArgs), ParamError> {
        let (own, ros) = split_ros_args(args.iter().map(OsString::from), "vehicle_agent")?;
        Ok((
            own.into_iter().map(|a| a.into_string().unwrap()).collect(),
            ros,
        ))
    }

    #[test]
    fn ros_sections_are_taken_out_and_the_rest_kept_in_order() {
        let (own, ros) = split(&[
            "--mode",
            "ign",
            "--ros-args",
            "-p",
            "dt_safe:=2.5",
            "--param",
            "vehicle_id:=cav1",
            "--params-file",
            "a.yaml",
            "-r",
            "__ns:=/fleet/cav1",
            "-r",
            "vehicle_agent:__node:=agent1",
            "-r",
            "rsu_negotiator:__ns:=/ignored",
            "--log-level",
            "DEBUG",
            "--",
            "--strict",
            "--ros-args",
            "-p",
            "strict:=true",
        ])
        .unwrap();
        assert_eq!(own, ["--mode", "ign", "--strict"]);
        assert_eq!(
            ros.params,
            [
                ("dt_safe".to_owned(), Value::Double(2.5)),
                ("vehicle_id".to_owned(), Value::String("cav1".into())),
                ("strict".to_owned(), Value::Bool(true)),
            ]
        );
        assert_eq!(ros.files, [PathBuf::from("a.yaml")]);
        assert_eq!(ros.namespace.as_deref(), Some("/fleet/cav1"));
        assert_eq!(ros.node_name.as_deref(), Some("agent1"));
        assert_eq!(ros.log_level.as_deref(), Some("debug"));
    }

    #[test]
    fn malformed_or_unsupported_ros_arguments_are_refused() {
        for (args, says) in [
            (&["--ros-args", "-p"][..], "needs a value"),
            (&["--ros-args", "-p", "dt_safe=1"][..], "NAME:=VALUE"),
            (&["--ros-args", "-p", ":=1"][..], "NAME:=VALUE"),
            (&["--ros-args", "-p", "a:=[1, 2"][..], "a:=[1, 2"),
            (
                &["--ros-args", "-r", "/v2x/groups:=/g"][..],
                "topic names are fixed",
            ),
            (&["--ros-args", "-r", "__ns:=relative"][..], "absolute"),
            (&["--ros-args", "-r", "__ns:=/a//b"][..], "absolute"),
            (&["--ros-args", "-r", "__node:=9lives"][..], "node name"),
            (&["--ros-args", "--enclave", "/e"][..], "not supported"),
            (
                &["--ros-args", "--log-level", "rcl:=debug"][..],
                "per-logger",
            ),
        ] {
            let e = split(args).unwrap_err().to_string();
            assert!(e.contains(says), "{args:?}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
