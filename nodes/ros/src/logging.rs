//! A small stderr logger for the node executables.

use std::io::Write;

use log::{Level, LevelFilter, Log, Metadata, Record};

struct StderrLogger {
    ours: LevelFilter,
    others: LevelFilter,
}

impl StderrLogger {
    fn limit(&self, target: &str) -> LevelFilter {
        if target.starts_with("v2x") {
            self.ours
        } else {
            self.others
        }
    }
}

impl Log for StderrLogger {
    fn enabled(&self, metadata: &Metadata) -> bool {
        metadata.level() <= self.limit(metadata.target())
    }

    fn log(&self, record: &Record) {
        if self.enabled(record.metadata()) {
            let level = match record.level() {
                Level::Error => "ERROR",
                Level::Warn => "WARN",
                Level::Info => "INFO",
                Level::Debug => "DEBUG",
                Level::Trace => "TRACE",
            };
            // Losing a log line is better than failing the node over a closed stderr.
            let _ = writeln!(std::io::stderr().lock(), "{level} {}", record.args());
        }
    }

    fn flush(&self) {}
}

/// The level named by `value` (`error`, `warn`, `info`, `debug`, `trace`, `off`).
fn parse_level(value: &str) -> Option<LevelFilter> {
    value.trim().parse().ok()
}

/// Sends `log` records to stderr: the v2x crates' at the level of `V2X_LOG` (default
/// `info`), other crates' (RustDDS is chatty) at `warn`. Call once at the start of
/// `main`; later calls do nothing.
pub fn init_stderr_logging() {
    let ours = std::env::var("V2X_LOG")
        .ok()
        .and_then(|v| parse_level(&v))
        .unwrap_or(LevelFilter::Info);
    let logger = StderrLogger {
        ours,
        others: LevelFilter::Warn.min(ours.max(LevelFilter::Warn)),
    };
    if log::set_boxed_logger(Box::new(logger)).is_ok() {
        log::set_max_level(ours.max(LevelFilter::Warn));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_and_targets() {
        assert_eq!(parse_level("DEBUG"), Some(LevelFilter::Debug));
        assert_eq!(parse_level("nope"), None);
        let l = StderrLogger {
            ours: LevelFilter::Debug,
            others: LevelFilter::Warn,
        };
        let meta = |level, target| Metadata::builder().level(level).target(target).build();
        assert!(l.enabled(&meta(Level::Debug, "v2x")));
        assert!(!l.enabled(&meta(Level::Info, "rustdds::rtps")));
        assert!(l.enabled(&meta(Level::Warn, "rustdds::rtps")));
    }
}
