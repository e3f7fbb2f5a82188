//! Starting and stopping the processes of one graph: no orphans.
//!
//! Every child gets its own log file, dies with the supervisor (`PR_SET_PDEATHSIG`, so
//! even a killed supervisor leaves nothing behind), and is stopped with SIGTERM, then
//! SIGKILL after a grace period, when the supervisor is dropped.

use std::fs::File;
use std::io;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How long a child may take to exit after SIGTERM.
pub const GRACE: Duration = Duration::from_secs(3);

/// One process of the graph.
pub struct Process {
    /// Name in logs and failure messages.
    pub name: String,
    /// File that takes its stdout and stderr.
    pub log: PathBuf,
    child: Child,
}

impl Process {
    /// Exit status if the process has ended.
    pub fn try_wait(&mut self) -> io::Result<Option<ExitStatus>> {
        self.child.try_wait()
    }

    /// Operating-system process id.
    pub fn id(&self) -> u32 {
        self.child.id()
    }
}

/// The set of processes of one graph.
#[derive(Default)]
pub struct Supervisor {
    processes: Vec<Process>,
}

impl Supervisor {
    /// No processes yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts `program args` with stdout and stderr in `log_dir/name.log`.
    pub fn spawn(
        &mut self,
        name: &str,
        program: &Path,
        args: &[String],
        env: &[(String, String)],
        log_dir: &Path,
    ) -> io::Result<usize> {
        let log = log_dir.join(format!("{name}.log"));
        let out = File::create(&log)?;
        let err = out.try_clone()?;
        let mut command = Command::new(program);
        command
            .args(args)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err);
        for (k, v) in env {
            command.env(k, v);
        }
        // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = command.spawn().map_err(|e| {
            io::Error::new(e.kind(), format!("starting {}: {e}", program.display()))
        })?;
        self.processes.push(Process {
            name: name.to_owned(),
            log,
            child,
        });
        Ok(self.processes.len() - 1)
    }

    /// The process [`Supervisor::spawn`] returned `index` for.
    pub fn process(&mut self, index: usize) -> &mut Process {
        &mut self.processes[index]
    }

    /// The first process other than `except` that has exited, with its status.
    pub fn first_exited(&mut self, except: usize) -> io::Result<Option<(String, ExitStatus)>> {
        for (i, p) in self.processes.iter_mut().enumerate() {
            if i != except {
                if let Some(status) = p.child.try_wait()? {
                    return Ok(Some((p.name.clone(), status)));
                }
            }
        }
        Ok(None)
    }

    /// Sends `signal` to process `index` if it still runs and waits up to `grace` for it
    /// to exit (SIGKILL after that); returns its exit status. The process stays in the
    /// set: stopping it again returns the same status.
    pub fn stop(
        &mut self,
        index: usize,
        signal: libc::c_int,
        grace: Duration,
    ) -> io::Result<ExitStatus> {
        self.stop_where(|i| i == index, signal, grace);
        self.processes[index].child.wait()
    }

    /// SIGTERM to every live process except `keep`, SIGKILL to those still alive after
    /// [`GRACE`]; `keep` runs on (to be stopped last, e.g. a recorder that should see
    /// everything the others send).
    pub fn stop_all_but(&mut self, keep: usize) {
        self.stop_where(|i| i != keep, libc::SIGTERM, GRACE);
    }

    /// SIGTERM to every live process, SIGKILL to those still alive after [`GRACE`].
    pub fn stop_all(&mut self) {
        self.stop_where(|_| true, libc::SIGTERM, GRACE);
        self.processes.clear();
    }

    /// Signals the picked live processes at once, then waits for them together until
    /// `grace` has passed, kills the rest and reaps them all.
    fn stop_where(&mut self, pick: impl Fn(usize) -> bool, signal: libc::c_int, grace: Duration) {
        for (i, p) in self.processes.iter_mut().enumerate() {
            if pick(i) && matches!(p.child.try_wait(), Ok(None)) {
                // SAFETY: plain kill(2) on a child we own and have not reaped.
                unsafe { libc::kill(p.child.id() as libc::pid_t, signal) };
            }
        }
        let deadline = Instant::now() + grace;
        for (i, p) in self.processes.iter_mut().enumerate() {
            if !pick(i) {
                continue;
            }
            while matches!(p.child.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
            if matches!(p.child.try_wait(), Ok(None)) {
                let _ = p.child.kill(); // already dead is fine; we reap below
            }
            let _ = p.child.wait();
        }
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.stop_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stops_children_and_reports_exits() {
        let dir = std::env::temp_dir().join(format!("v2x-supervisor-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut s = Supervisor::new();
        let sleeper = s
            .spawn(
                "sleeper",
                Path::new("/bin/sleep"),
                &["30".into()],
                &[],
                &dir,
            )
            .unwrap();
        s.spawn(
            "quick",
            Path::new("/bin/sh"),
            &["-c".into(), "echo hi; exit 3".into()],
            &[],
            &dir,
        )
        .unwrap();
        let pid = s.process(sleeper).id();
        let exited = loop {
            if let Some(e) = s.first_exited(sleeper).unwrap() {
                break e;
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        assert_eq!((exited.0.as_str(), exited.1.code()), ("quick", Some(3)));
        assert_eq!(
            std::fs::read_to_string(dir.join("quick.log")).unwrap(),
            "hi\n"
        );
        drop(s);
        // The sleeper is gone (kill(pid, 0) fails with ESRCH once reaped).
        assert_ne!(unsafe { libc::kill(pid as libc::pid_t, 0) }, 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn stops_one_process_last_with_its_own_signal() {
        let dir = std::env::temp_dir().join(format!("v2x-supervisor-last-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut s = Supervisor::new();
        // Exits 7 on SIGINT only (SIGTERM would kill it with status "signal 15").
        let script = "trap 'exit 7' INT; while :; do sleep 0.05; done".to_owned();
        let last = s
            .spawn(
                "last",
                Path::new("/bin/sh"),
                &["-c".into(), script],
                &[],
                &dir,
            )
            .unwrap();
        let other = s
            .spawn("other", Path::new("/bin/sleep"), &["30".into()], &[], &dir)
            .unwrap();
        std::thread::sleep(Duration::from_millis(200)); // the trap is set
        s.stop_all_but(last);
        assert!(s.process(other).try_wait().unwrap().is_some());
        assert!(
            s.process(last).try_wait().unwrap().is_none(),
            "the kept process runs on"
        );
        let status = s.stop(last, libc::SIGINT, Duration::from_secs(5)).unwrap();
        assert_eq!(status.code(), Some(7));
        assert_eq!(
            s.stop(last, libc::SIGINT, Duration::from_secs(5))
                .unwrap()
                .code(),
            Some(7)
        );
        drop(s);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
