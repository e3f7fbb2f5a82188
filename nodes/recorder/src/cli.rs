//! Command-line arguments of `v2x bag` (clap), for the `v2x` binary to embed:
//!
//! ```no_run
//! use clap::Parser;
//! use v2x_recorder::cli::BagArgs;
//!
//! #[derive(Parser)]
//! enum Cli {
//!     /// Inspect recorded bags.
//!     Bag(BagArgs),
//! }
//! match Cli::parse() {
//!     Cli::Bag(args) => args.run(&mut std::io::stdout().lock())?,
//! }
//! # Ok::<(), v2x_recorder::BagError>(())
//! ```

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};

use crate::error::{BagError, BagResult};

/// `v2x bag`: inspect recorded bags.
#[derive(Debug, Clone, PartialEq, Eq, Args)]
pub struct BagArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: BagCommand,
}

/// The `v2x bag` subcommands.
#[derive(Debug, Clone, PartialEq, Eq, Subcommand)]
pub enum BagCommand {
    /// Topics, types, message counts and duration of a bag.
    Info(InfoArgs),
    /// The negotiation records of a bag (groups, viewpoints, rounds with transcripts,
    /// pass orders) as JSON lines.
    Negotiations(NegotiationsArgs),
    /// Make a bag whose recording was cut off (crash, kill) complete again.
    Recover(RecoverArgs),
}

/// `v2x bag info DIR`.
#[derive(Debug, Clone, PartialEq, Eq, Args)]
pub struct InfoArgs {
    /// The bag directory (or its .mcap file).
    pub dir: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `v2x bag negotiations DIR`.
#[derive(Debug, Clone, PartialEq, Eq, Args)]
pub struct NegotiationsArgs {
    /// The bag directory (or its .mcap file).
    pub dir: PathBuf,
    /// Write the lines to this file instead of standard output.
    #[arg(long, short)]
    pub output: Option<PathBuf>,
}

/// `v2x bag recover DIR`.
#[derive(Debug, Clone, PartialEq, Eq, Args)]
pub struct RecoverArgs {
    /// The bag directory.
    pub dir: PathBuf,
}

impl BagArgs {
    /// Runs the subcommand, printing to `out`.
    ///
    /// # Errors
    /// The subcommand's [`BagError`].
    pub fn run(&self, out: &mut impl Write) -> BagResult<()> {
        match &self.command {
            BagCommand::Info(a) => a.run(out),
            BagCommand::Negotiations(a) => a.run(out),
            BagCommand::Recover(a) => a.run(out),
        }
    }
}

impl InfoArgs {
    /// Prints the bag's summary.
    ///
    /// # Errors
    /// As [`crate::info`], or [`BagError::Output`].
    pub fn run(&self, out: &mut impl Write) -> BagResult<()> {
        let info = crate::info(&self.dir)?;
        if self.json {
            serde_json::to_writer_pretty(&mut *out, &info)
                .map_err(|e| BagError::Output(e.into()))?;
            writeln!(out).map_err(BagError::Output)
        } else {
            write!(out, "{info}").map_err(BagError::Output)
        }
    }
}

impl NegotiationsArgs {
    /// Writes the negotiation events as JSON lines.
    ///
    /// # Errors
    /// As [`crate::negotiations`], or an I/O error on the output.
    pub fn run(&self, out: &mut impl Write) -> BagResult<()> {
        let events = crate::negotiations(&self.dir)?;
        match &self.output {
            Some(path) => {
                let file = std::fs::File::create(path).map_err(BagError::io(path))?;
                crate::write_json_lines(&events, &mut std::io::BufWriter::new(file))
            }
            None => crate::write_json_lines(&events, out),
        }
    }
}

impl RecoverArgs {
    /// Recovers the bag and says what was done.
    ///
    /// # Errors
    /// As [`crate::recover`], or [`BagError::Output`].
    pub fn run(&self, out: &mut impl Write) -> BagResult<()> {
        let report = crate::recover(&self.dir)?;
        let m = &report.metadata;
        let what = match &report.damaged_copy {
            Some(copy) => format!("recovered; the cut-off file is kept as {}", copy.display()),
            None if report.wrote_metadata_yaml => {
                "complete; wrote the missing metadata.yaml".into()
            }
            None => "complete; nothing to do".into(),
        };
        writeln!(
            out,
            "{}: {what}\n{} messages on {} topics, {:.3}s",
            self.dir.display(),
            m.message_count,
            m.topics.len(),
            m.duration_ns as f64 * 1e-9
        )
        .map_err(BagError::Output)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    enum Cli {
        Bag(BagArgs),
    }

    #[test]
    fn parses_the_subcommands() {
        let Cli::Bag(a) = Cli::try_parse_from(["v2x", "bag", "info", "runs/x", "--json"]).unwrap();
        assert_eq!(
            a.command,
            BagCommand::Info(InfoArgs {
                dir: "runs/x".into(),
                json: true
            })
        );
        let Cli::Bag(a) =
            Cli::try_parse_from(["v2x", "bag", "negotiations", "d", "-o", "n.jsonl"]).unwrap();
        assert_eq!(
            a.command,
            BagCommand::Negotiations(NegotiationsArgs {
                dir: "d".into(),
                output: Some("n.jsonl".into())
            })
        );
        assert!(Cli::try_parse_from(["v2x", "bag", "info"]).is_err());
        assert!(Cli::try_parse_from(["v2x", "bag", "play", "d"]).is_err());
    }
}
