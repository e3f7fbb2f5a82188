//! ROS parameters for the nodes: `--ros-args -p NAME:=VALUE`, `--params-file FILE`
//! (rcl's YAML layout), `-r __ns:=/ns`, `-r __node:=NAME` and `--log-level`, beside the
//! nodes' own flags, mapped onto those flags: a node's parameters are its clap options,
//! named with `_` for `-` (`--dt-safe` is `dt_safe`), typed from the option's value
//! parser (a switch is a bool), so there is no second list of options to keep in sync.
//!
//! Precedence: parameter files in order, then `-p` in order, then `--log-level` (a later
//! value wins); a flag given on the command line wins over every parameter (so a
//! launcher's composition stays in force over a defaults file); `-r __ns:=` and
//! `-r __node:=` win over `--namespace` and `--node-name`. A parameter this node does not
//! have, a value of the wrong type, a malformed or misshapen file: one line, exit 2.

mod args;
mod yaml;

use std::any::TypeId;
use std::ffi::OsString;
use std::path::PathBuf;

use clap::{ArgAction, ArgMatches, Command, CommandFactory, FromArgMatches};
use thiserror::Error;

pub use args::{split_ros_args, RosArgs};
pub use yaml::{node_matches, parse_file, scalar, Entry, Value};

/// Options that are the node's name and namespace, set by remapping, not parameters.
const REMAPPED: [&str; 2] = ["namespace", "node-name"];

/// Why a node's command line cannot be used.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ParamError {
    /// A malformed or unsupported ROS argument.
    #[error("{0}")]
    Argument(String),
    /// A parameter file that cannot be read.
    #[error("--params-file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A parameter file that is not YAML in rcl's layout.
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// A parameter this node does not have.
    #[error("unknown parameter {name} ({origin}) for {node}; its parameters: {known}")]
    Unknown {
        /// The parameter.
        name: String,
        /// Where it was set.
        origin: String,
        /// The node's fully qualified name.
        node: String,
        /// The node's parameters.
        known: String,
    },
    /// A value of the wrong type.
    #[error("parameter {name} ({origin}) must be {expected}, got {got} {value}")]
    WrongType {
        /// The parameter.
        name: String,
        /// Where it was set.
        origin: String,
        /// Its type.
        expected: &'static str,
        /// The value's type.
        got: &'static str,
        /// The value.
        value: Value,
    },
    /// The node's namespace follows from a parameter that depends on the namespace.
    #[error("the node's name keeps changing with its parameters ({0}); give -r __ns:=")]
    Unstable(String),
    /// The options themselves (clap's message; `--help` and `--version` too).
    #[error("{}", first_line(.0))]
    Cli(clap::Error),
}

/// clap's message up to the usage, on one line.
fn first_line(e: &clap::Error) -> String {
    let text = e.to_string();
    let lines: Vec<&str> = text
        .lines()
        .take_while(|l| !l.trim().is_empty())
        .map(str::trim)
        .collect();
    let line = lines.join(" ");
    line.strip_prefix("error: ").unwrap_or(&line).to_owned()
}

/// The type of a parameter, from its option.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A switch (`--strict`): `true` gives it, `false` leaves it out.
    Bool,
    /// An integer option.
    Integer,
    /// A floating-point option (an integer value is taken too).
    Double,
    /// Any other option (strings, paths, names of choices).
    String,
}

impl Kind {
    fn of(arg: &clap::Arg) -> Self {
        if matches!(arg.get_action(), ArgAction::SetTrue) {
            return Self::Bool;
        }
        let t = arg.get_value_parser().type_id();
        let integers = [
            TypeId::of::<u8>(),
            TypeId::of::<u16>(),
            TypeId::of::<u32>(),
            TypeId::of::<u64>(),
            TypeId::of::<usize>(),
            TypeId::of::<i32>(),
            TypeId::of::<i64>(),
        ];
        if t == TypeId::of::<f64>() || t == TypeId::of::<f32>() {
            Self::Double
        } else if integers.iter().any(|i| t == *i) {
            Self::Integer
        } else {
            Self::String
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::Bool => "a bool",
            Self::Integer => "an integer",
            Self::Double => "a double",
            Self::String => "a string",
        }
    }

    /// `raw` (an option's value as given or defaulted) as this type.
    fn value(self, raw: &str) -> Value {
        let parsed = match self {
            Self::Bool => raw.parse().ok().map(Value::Bool),
            Self::Integer => raw.parse().ok().map(Value::Integer),
            Self::Double => raw.parse().ok().map(Value::Double),
            Self::String => None,
        };
        parsed.unwrap_or_else(|| Value::String(raw.to_owned()))
    }
}

/// A parameter: an option of the node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Parameter {
    /// `dt_safe`.
    pub name: String,
    /// `dt-safe`.
    pub flag: String,
    /// Its type.
    pub kind: Kind,
    id: String,
}

/// The parameters of a command: its long options, except help, version and the
/// remapped name and namespace.
pub fn parameters(cmd: &Command) -> Vec<Parameter> {
    cmd.get_arguments()
        .filter(|a| !matches!(a.get_action(), ArgAction::Help | ArgAction::Version))
        .filter_map(|a| {
            let flag = a.get_long()?;
            (!REMAPPED.contains(&flag)).then(|| Parameter {
                name: flag.replace('-', "_"),
                flag: flag.to_owned(),
                kind: Kind::of(a),
                id: a.get_id().as_str().to_owned(),
            })
        })
        .collect()
}

/// A set parameter with where it was set.
#[derive(Debug, Clone, PartialEq)]
struct Setting {
    name: String,
    value: Value,
    origin: String,
}

/// The parameters that apply to the node `fqn`, in precedence order, each once.
fn resolve(files: &[(String, Vec<Entry>)], ros: &RosArgs, fqn: &str) -> Vec<Setting> {
    let from_files = files.iter().flat_map(|(path, entries)| {
        entries
            .iter()
            .filter(|e| node_matches(&e.node, fqn))
            .map(move |e| Setting {
                name: e.name.clone(),
                value: e.value.clone(),
                origin: format!("{path}, key {}", e.node),
            })
    });
    let from_args = ros.params.iter().map(|(name, value)| Setting {
        name: name.clone(),
        value: value.clone(),
        origin: "-p".to_owned(),
    });
    let log_level = ros.log_level.iter().map(|level| Setting {
        name: "log_level".to_owned(),
        value: Value::String(level.clone()),
        origin: "--log-level".to_owned(),
    });
    let mut out: Vec<Setting> = Vec::new();
    for s in from_files.chain(from_args).chain(log_level) {
        match out.iter_mut().find(|o| o.name == s.name) {
            Some(o) => *o = s,
            None => out.push(s),
        }
    }
    out
}

/// The option tokens of `settings`; `lenient`: leaving out those this node does not
/// take (while its name, which selects them, is not yet known).
fn tokens(
    params: &[Parameter],
    settings: &[Setting],
    fqn: &str,
    lenient: bool,
) -> Result<Vec<OsString>, ParamError> {
    let mut out = Vec::new();
    for s in settings {
        match token(params, s, fqn) {
            Ok(t) => out.extend(t),
            Err(_) if lenient => {}
            Err(e) => return Err(e),
        }
    }
    Ok(out.into_iter().map(OsString::from).collect())
}

fn token(params: &[Parameter], s: &Setting, fqn: &str) -> Result<Option<String>, ParamError> {
    let Some(p) = params.iter().find(|p| p.name == s.name) else {
        let known: Vec<&str> = params.iter().map(|p| p.name.as_str()).collect();
        return Err(ParamError::Unknown {
            name: s.name.clone(),
            origin: s.origin.clone(),
            node: fqn.to_owned(),
            known: known.join(", "),
        });
    };
    let flag = &p.flag;
    Ok(match (p.kind, &s.value) {
        (Kind::Bool, Value::Bool(true)) => Some(format!("--{flag}")),
        (Kind::Bool, Value::Bool(false)) => None,
        (Kind::Integer | Kind::Double, Value::Integer(i)) => Some(format!("--{flag}={i}")),
        (Kind::Double, Value::Double(x)) => Some(format!("--{flag}={x}")),
        (Kind::String, Value::String(v)) => Some(format!("--{flag}={v}")),
        (kind, value) => {
            return Err(ParamError::WrongType {
                name: s.name.clone(),
                origin: s.origin.clone(),
                expected: kind.name(),
                got: value.type_name(),
                value: value.clone(),
            })
        }
    })
}

/// A node's parsed command line.
#[derive(Debug)]
pub struct Parsed<C> {
    /// The options, parameters applied.
    pub cli: C,
    /// Every parameter with its value in force (options without a value left out).
    pub values: Vec<(String, Value)>,
}

/// The value in force of every parameter of `matches`.
fn values(params: &[Parameter], matches: &ArgMatches) -> Vec<(String, Value)> {
    params
        .iter()
        .filter_map(|p| {
            let value = match p.kind {
                Kind::Bool => Value::Bool(matches.get_flag(&p.id)),
                kind => {
                    let raw = matches.get_raw(&p.id)?.next()?;
                    kind.value(&raw.to_string_lossy())
                }
            };
            Some((p.name.clone(), value))
        })
        .collect()
}

/// Parses the arguments `argv` (without the program name) of the node named `node` by
/// default: its flags, with the parameters and remappings of its `--ros-args` applied.
/// `fqn` gives the node's fully qualified name from its options (its name and
/// namespace, which may follow from a parameter, as a vehicle agent's does), which
/// selects the node keys of the parameter files.
///
/// # Errors
/// [`ParamError`]; [`ParamError::Cli`] also for `--help` and `--version`.
pub fn parse<C: CommandFactory + FromArgMatches>(
    node: &'static str,
    argv: impl IntoIterator<Item = OsString>,
    fqn: impl Fn(&C) -> String,
) -> Result<Parsed<C>, ParamError> {
    let (own, ros) = split_ros_args(argv, node)?;
    let mut files = Vec::new();
    for path in &ros.files {
        let text = std::fs::read_to_string(path).map_err(|source| ParamError::Read {
            path: path.clone(),
            source,
        })?;
        let shown = path.display().to_string();
        files.push((shown.clone(), parse_file(&text, &shown)?));
    }
    let cmd = C::command().name(node).args_override_self(true);
    let params = parameters(&cmd);
    let mut remaps = Vec::new();
    if let Some(ns) = &ros.namespace {
        remaps.push(OsString::from(format!("--namespace={ns}")));
    }
    if let Some(name) = &ros.node_name {
        remaps.push(OsString::from(format!("--node-name={name}")));
    }
    let parse_with = |settings: &[Setting], fqn: &str, lenient: bool| {
        let argv: Vec<OsString> = std::iter::once(OsString::from(node))
            .chain(tokens(&params, settings, fqn, lenient)?)
            .chain(own.iter().cloned())
            .chain(remaps.iter().cloned())
            .collect();
        let matches = cmd
            .clone()
            .try_get_matches_from(argv)
            .map_err(ParamError::Cli)?;
        let cli = C::from_arg_matches(&matches).map_err(ParamError::Cli)?;
        Ok::<_, ParamError>((cli, matches))
    };
    // First guess: the remapped name in the root namespace; then the name the options
    // give, until it no longer changes; then every setting for that name is checked.
    let mut guess = format!(
        "{}/{}",
        ros.namespace.as_deref().unwrap_or("").trim_end_matches('/'),
        ros.node_name.as_deref().unwrap_or(node)
    );
    let mut seen = Vec::new();
    loop {
        let settings = resolve(&files, &ros, &guess);
        let (cli, _) = parse_with(&settings, &guess, true)?;
        let name = fqn(&cli);
        if name == guess {
            let (cli, matches) = parse_with(&settings, &guess, false)?;
            return Ok(Parsed {
                values: values(&params, &matches),
                cli,
            });
        }
        seen.push(std::mem::replace(&mut guess, name));
        if seen.len() > 2 {
            return Err(ParamError::Unstable(seen.join(" -> ")));
        }
    }
}

/// [`parse`] of this process's arguments; on an error its one line on stderr and exit
/// status 2 (`--help` and `--version` print and exit 0).
pub fn parse_or_exit<C: CommandFactory + FromArgMatches>(
    node: &'static str,
    fqn: impl Fn(&C) -> String,
) -> Parsed<C> {
    match parse(node, std::env::args_os().skip(1), fqn) {
        Ok(parsed) => parsed,
        Err(ParamError::Cli(e)) if !e.use_stderr() => e.exit(),
        Err(e) => {
            eprintln!("{node}: error: {e}");
            std::process::exit(2)
        }
    }
}

/// The graph's defaults file, which the ros2 launch file passes to every node.
pub const DEFAULTS_FILE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../launch_scripts/params/v2x_graph.yaml"
);

/// Checks that the parameter file `path` sets every parameter of the node `node` run
/// with the flags `given` (but those flags, and options without a default) to the
/// value it has without the file: the nodes' tests of [`DEFAULTS_FILE`].
///
/// # Errors
/// What differs or is missing, or why the command lines cannot be parsed.
pub fn check_defaults<C: CommandFactory + FromArgMatches>(
    node: &'static str,
    given: &[&str],
    path: &str,
    fqn: impl Fn(&C) -> String + Copy,
) -> Result<(), String> {
    let args =
        |more: &[&str]| -> Vec<OsString> { given.iter().chain(more).map(OsString::from).collect() };
    let plain = parse(node, args(&[]), fqn).map_err(|e| e.to_string())?;
    let with = parse(node, args(&["--ros-args", "--params-file", path]), fqn)
        .map_err(|e| e.to_string())?;
    if plain.values != with.values {
        return Err(format!(
            "{path} changes {node}: {:?} instead of {:?}",
            with.values, plain.values
        ));
    }
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let entries = parse_file(&text, path).map_err(|e| e.to_string())?;
    let name = fqn(&with.cli);
    let set: Vec<&str> = entries
        .iter()
        .filter(|e| node_matches(&e.node, &name))
        .map(|e| e.name.as_str())
        .collect();
    let flags: Vec<String> = given
        .iter()
        .filter_map(|g| g.strip_prefix("--"))
        .map(|f| f.replace('-', "_"))
        .collect();
    let missing: Vec<&str> = plain
        .values
        .iter()
        .map(|(n, _)| n.as_str())
        .filter(|n| !set.contains(n) && !flags.iter().any(|f| f == n))
        .collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{path} does not set {} for {name}",
            missing.join(", ")
        ))
    }
}

#[cfg(test)]
mod tests;
