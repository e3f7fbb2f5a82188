//! Clean shutdown on SIGINT/SIGTERM (or on request).

use std::sync::Arc;

use tokio::signal::unix::{signal, SignalKind};
use tokio::sync::watch;

use crate::error::{RosError, RosResult};

/// Why the node is shutting down.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShutdownReason {
    /// SIGINT (Ctrl-C).
    Interrupt,
    /// SIGTERM.
    Terminate,
    /// [`Shutdown::trigger`] was called.
    Requested,
}

/// A shutdown flag shared by the tasks of a node; clone it into each task.
///
/// Without handlers a signal kills the process at once: destructors do not run and
/// RustDDS cannot tell its peers that the node's endpoints are gone. With
/// [`Shutdown::on_signals`], SIGINT/SIGTERM only set the flag.
#[derive(Debug, Clone)]
pub struct Shutdown {
    tx: Arc<watch::Sender<Option<ShutdownReason>>>,
    rx: watch::Receiver<Option<ShutdownReason>>,
}

impl Default for Shutdown {
    fn default() -> Self {
        Self::new()
    }
}

impl Shutdown {
    /// A flag only [`Shutdown::trigger`] sets.
    pub fn new() -> Self {
        let (tx, rx) = watch::channel(None);
        Self {
            tx: Arc::new(tx),
            rx,
        }
    }

    /// A flag that SIGINT and SIGTERM set. A second signal while shutting down is left
    /// to the handler too: stop hanging work with a timeout of your own.
    ///
    /// # Errors
    /// [`RosError::Signal`] if the handlers cannot be installed.
    ///
    /// # Panics
    /// Outside a tokio runtime.
    pub fn on_signals() -> RosResult<Self> {
        let shutdown = Self::new();
        let mut interrupt = signal(SignalKind::interrupt()).map_err(RosError::Signal)?;
        let mut terminate = signal(SignalKind::terminate()).map_err(RosError::Signal)?;
        let tx = Arc::clone(&shutdown.tx);
        tokio::spawn(async move {
            loop {
                let reason = tokio::select! {
                    _ = interrupt.recv() => ShutdownReason::Interrupt,
                    _ = terminate.recv() => ShutdownReason::Terminate,
                };
                tx.send_if_modified(|current| {
                    current.is_none() && current.replace(reason).is_none()
                });
            }
        });
        Ok(shutdown)
    }

    /// Sets the flag (the first reason wins).
    pub fn trigger(&self) {
        self.tx.send_if_modified(|current| {
            current.is_none() && current.replace(ShutdownReason::Requested).is_none()
        });
    }

    /// The reason, once the flag is set.
    pub fn reason(&self) -> Option<ShutdownReason> {
        *self.rx.borrow()
    }

    /// Waits until the flag is set and returns why.
    pub async fn wait(&self) -> ShutdownReason {
        let mut rx = self.rx.clone();
        loop {
            if let Some(reason) = *rx.borrow_and_update() {
                return reason;
            }
            if rx.changed().await.is_err() {
                // The sender lives in `self`, so this only happens while dropping.
                return ShutdownReason::Requested;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn trigger_wakes_every_clone_and_first_reason_wins() {
        let shutdown = Shutdown::new();
        let waiter = {
            let s = shutdown.clone();
            tokio::spawn(async move { s.wait().await })
        };
        assert_eq!(shutdown.reason(), None);
        shutdown.trigger();
        shutdown.trigger();
        assert_eq!(waiter.await.unwrap(), ShutdownReason::Requested);
        assert_eq!(shutdown.reason(), Some(ShutdownReason::Requested));
    }

    #[tokio::test]
    async fn sigterm_sets_the_flag_instead_of_killing() {
        let shutdown = Shutdown::on_signals().unwrap();
        // SIGTERM to this very process: without the handler it would end the test run.
        let pid = std::process::id().to_string();
        let status = std::process::Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap();
        assert!(status.success());
        let reason = tokio::time::timeout(std::time::Duration::from_secs(5), shutdown.wait()).await;
        assert_eq!(reason.unwrap(), ShutdownReason::Terminate);
    }
}
