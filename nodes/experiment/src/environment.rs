//! The environment the graph's processes need (the venv's bridge, the colcon-built
//! `v2x_msgs`, Fast DDS's profile, ...), found without the caller having sourced
//! `launch_scripts/env.sh`: the checkout is `V2X_ROOT` or the one this executable was
//! built in, and its variables are what `env.sh` sets, obtained by sourcing it in a child
//! bash, so that `env.sh` stays the one place that says what they are.

use std::collections::HashMap;
use std::ffi::OsString;
use std::io;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use thiserror::Error;

use crate::graph::ProcessSpec;

/// The script, relative to the checkout, that says what the environment is.
pub const ENV_SH: &str = "launch_scripts/env.sh";

/// Why the environment cannot be set up; each says what to do.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum EnvError {
    /// `V2X_ROOT` is unset and the executable is not inside a checkout.
    #[error(
        "cannot find the v2x-coop checkout: {exe} is not inside one and V2X_ROOT is not set \
         (set V2X_ROOT to the checkout, or run the v2x it builds, target/release/v2x)"
    )]
    NoRoot {
        /// This executable.
        exe: PathBuf,
    },
    /// `V2X_ROOT` names a directory without `launch_scripts/env.sh`.
    #[error("V2X_ROOT={0} is not a v2x-coop checkout (it has no {ENV_SH})")]
    BadRoot(PathBuf),
    /// `env.sh` refused (its own message, e.g. that `setup.sh` has not been run).
    #[error("{0}")]
    NotSetUp(String),
    /// A program of the graph is not there.
    #[error("cannot start {name}: no {program} (run launch_scripts/setup.sh, which builds it)")]
    Missing {
        /// The process.
        name: String,
        /// Its program, as given (a bare name is looked up on `PATH`).
        program: PathBuf,
    },
    /// bash could not be run or its output read.
    #[error("sourcing {script} with bash: {source}")]
    Bash {
        /// The script.
        script: PathBuf,
        /// What failed.
        source: io::Error,
    },
}

/// The checkout: `v2x_root` (the value of `V2X_ROOT`) if given, else the nearest
/// ancestor of `exe` that holds [`ENV_SH`].
///
/// # Errors
/// [`EnvError::BadRoot`], [`EnvError::NoRoot`].
pub fn locate_root(v2x_root: Option<OsString>, exe: &Path) -> Result<PathBuf, EnvError> {
    match v2x_root.filter(|r| !r.is_empty()) {
        Some(root) => {
            let root = PathBuf::from(root);
            if root.join(ENV_SH).is_file() {
                Ok(root)
            } else {
                Err(EnvError::BadRoot(root))
            }
        }
        None => exe
            .ancestors()
            .skip(1)
            .find(|dir| dir.join(ENV_SH).is_file())
            .map(Path::to_path_buf)
            .ok_or_else(|| EnvError::NoRoot {
                exe: exe.to_path_buf(),
            }),
    }
}

/// The variables `env.sh` of `root` sets or changes in the current environment (empty
/// when it has been sourced already), each with its new value.
///
/// # Errors
/// [`EnvError::NotSetUp`] with `env.sh`'s message when it fails, [`EnvError::Bash`].
pub fn env_sh_changes(root: &Path) -> Result<Vec<(String, String)>, EnvError> {
    let script = root.join(ENV_SH);
    let bash_error = |source| EnvError::Bash {
        script: script.clone(),
        source,
    };
    // The environment before and after sourcing, NUL-separated, with an empty record
    // between them (no variable is empty-named). env.sh's own output goes to stderr.
    let out = Command::new("bash")
        .args([
            "--noprofile",
            "--norc",
            "-c",
            r#"env -0 && printf '\0' && source "$1" >&2 && env -0"#,
            "v2x",
        ])
        .arg(&script)
        .stdin(Stdio::null())
        .output()
        .map_err(bash_error)?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let line = stderr.lines().rev().find(|l| !l.trim().is_empty());
        return Err(EnvError::NotSetUp(line.map_or_else(
            || format!("sourcing {} failed ({})", script.display(), out.status),
            str::to_owned,
        )));
    }
    let text = String::from_utf8(out.stdout)
        .map_err(|e| bash_error(io::Error::new(io::ErrorKind::InvalidData, e)))?;
    let (before, after) = text.split_once("\0\0").ok_or_else(|| {
        bash_error(io::Error::new(
            io::ErrorKind::InvalidData,
            "no separator in the output",
        ))
    })?;
    Ok(changes(before, after))
}

/// bash's own bookkeeping, which differs between two commands of one shell.
const SHELL_VARS: [&str; 4] = ["SHLVL", "_", "PWD", "OLDPWD"];

/// `NAME=value` records (NUL-terminated) of `after` that are new or differ in `before`,
/// bash's bookkeeping aside.
fn changes(before: &str, after: &str) -> Vec<(String, String)> {
    let records = |s: &'_ str| -> Vec<(String, String)> {
        s.split('\0')
            .filter_map(|r| r.split_once('='))
            .map(|(k, v)| (k.to_owned(), v.to_owned()))
            .collect()
    };
    let old: HashMap<String, String> = records(before).into_iter().collect();
    let mut new: Vec<(String, String)> = records(after)
        .into_iter()
        .filter(|(k, v)| old.get(k) != Some(v) && !SHELL_VARS.contains(&k.as_str()))
        .collect();
    new.sort();
    new
}

/// `program` as a child finds it: a path as it is, a bare name on the `PATH` list.
pub fn find_program(program: &Path, path: &std::ffi::OsStr) -> Option<PathBuf> {
    if program.components().count() > 1 {
        return program.is_file().then(|| program.to_path_buf());
    }
    std::env::split_paths(path)
        .map(|dir| dir.join(program))
        .find(|p| p.is_file())
}

/// Fails unless every process's program can be found with the `PATH` list `path`.
///
/// # Errors
/// [`EnvError::Missing`] for the first one that cannot.
pub fn check_programs(processes: &[ProcessSpec], path: &std::ffi::OsStr) -> Result<(), EnvError> {
    match processes
        .iter()
        .find(|p| find_program(&p.program, path).is_none())
    {
        Some(p) => Err(EnvError::Missing {
            name: p.name.clone(),
            program: p.program.clone(),
        }),
        None => Ok(()),
    }
}

/// The project's environment for the processes a `v2x` command starts.
#[derive(Debug, Clone, PartialEq)]
pub struct RepoEnv {
    /// The checkout.
    pub root: PathBuf,
    /// What `env.sh` sets beside the current environment.
    pub vars: Vec<(String, String)>,
}

impl RepoEnv {
    /// The checkout of this executable (or `V2X_ROOT`) and its `env.sh` variables.
    ///
    /// # Errors
    /// [`EnvError`]: no checkout, or it is not set up.
    pub fn find() -> Result<Self, EnvError> {
        let exe = std::env::current_exe().map_err(|source| EnvError::Bash {
            script: PathBuf::from(ENV_SH),
            source,
        })?;
        let root = locate_root(std::env::var_os("V2X_ROOT"), &exe)?;
        let vars = env_sh_changes(&root)?;
        Ok(Self { root, vars })
    }

    /// Sets the variables in this process, so that every child inherits them. Call
    /// before any thread is started (the environment is process-wide).
    pub fn apply(&self) {
        for (k, v) in &self.vars {
            std::env::set_var(k, v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checkout(dir: &Path, script: &str) {
        std::fs::create_dir_all(dir.join("launch_scripts")).unwrap();
        std::fs::write(dir.join(ENV_SH), script).unwrap();
    }

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("v2x-env-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn the_root_is_v2x_root_or_an_ancestor_of_the_executable() {
        let dir = temp("root");
        checkout(&dir, "");
        let exe = dir.join("target/release/v2x");
        assert_eq!(locate_root(None, &exe).unwrap(), dir);
        assert_eq!(locate_root(Some("".into()), &exe).unwrap(), dir);
        let other = temp("other");
        checkout(&other, "");
        assert_eq!(
            locate_root(Some(other.clone().into()), &exe).unwrap(),
            other
        );
        let bad = locate_root(Some(dir.join("target").into()), &exe).unwrap_err();
        assert!(matches!(bad, EnvError::BadRoot(_)), "{bad}");
        let none = locate_root(None, Path::new("/nonexistent/bin/v2x")).unwrap_err();
        assert!(none.to_string().contains("V2X_ROOT"), "{none}");
        std::fs::remove_dir_all(dir).unwrap();
        std::fs::remove_dir_all(other).unwrap();
    }

    #[test]
    fn the_changes_are_what_env_sh_sets_and_its_refusal_is_its_own_line() {
        let dir = temp("changes");
        checkout(
            &dir,
            "export V2X_TEST_NEW=\"a b\"\nexport PATH=\"/opt/x:$PATH\"\necho noise\n",
        );
        let vars = env_sh_changes(&dir).unwrap();
        let path = format!("/opt/x:{}", std::env::var("PATH").unwrap());
        assert_eq!(
            vars,
            [
                ("PATH".to_owned(), path),
                ("V2X_TEST_NEW".to_owned(), "a b".to_owned())
            ]
        );
        checkout(
            &dir,
            "echo 'env.sh: not set up; run setup.sh first' >&2\nreturn 1\n",
        );
        let e = env_sh_changes(&dir).unwrap_err();
        assert_eq!(e.to_string(), "env.sh: not set up; run setup.sh first");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn programs_are_found_as_a_child_finds_them() {
        let spec = |name: &str, program: &str| ProcessSpec {
            name: name.to_owned(),
            program: program.into(),
            args: vec![],
            env: vec![],
        };
        let path = std::ffi::OsString::from("/nonexistent:/bin");
        assert_eq!(
            find_program(Path::new("sh"), &path),
            Some(PathBuf::from("/bin/sh"))
        );
        assert!(check_programs(&[spec("a", "/bin/sh"), spec("b", "sh")], &path).is_ok());
        let e =
            check_programs(&[spec("a", "sh"), spec("bridge", "no-such-v2x")], &path).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("cannot start bridge: no no-such-v2x"),
            "{e}"
        );
        assert!(find_program(Path::new("./no/such"), &path).is_none());
    }

    #[test]
    fn unchanged_variables_are_not_changes() {
        let got = changes("A=1\0B=2\0SHLVL=0\0", "A=1\0B=3\0C=x=y\0SHLVL=1\0");
        assert_eq!(
            got,
            [
                ("B".to_owned(), "3".to_owned()),
                ("C".to_owned(), "x=y".to_owned())
            ]
        );
    }
}
