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
    /// The episode video of a bag (vehicles by group with ids and ranks, conflict zones,
    /// time, division, negotiation outcome): runs bridge_py's `v2x-render`.
    Render(RenderArgs),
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

/// `v2x bag render DIR --out FILE.gif|.mp4`.
#[derive(Debug, Clone, PartialEq, Eq, Args)]
pub struct RenderArgs {
    /// The bag directory (or its .mcap file).
    pub dir: PathBuf,
    /// The video to write: FILE.gif, or FILE.mp4 (needs ffmpeg on PATH).
    #[arg(long)]
    pub out: PathBuf,
    /// Draw every N-th step (and the last).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..))]
    pub every: u32,
    /// Title on the frames (default: the bag's name).
    #[arg(long)]
    pub title: Option<String>,
    /// The renderer to run: the Python entry point of bridge_py (found on PATH, as
    /// `launch_scripts/env.sh` sets it).
    #[arg(long, default_value = "v2x-render")]
    pub renderer: PathBuf,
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
            BagCommand::Render(a) => a.run(),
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

impl RenderArgs {
    /// The renderer's command line.
    pub fn command(&self) -> std::process::Command {
        let mut cmd = std::process::Command::new(&self.renderer);
        cmd.arg(&self.dir)
            .arg("--out")
            .arg(&self.out)
            .arg("--every")
            .arg(self.every.to_string());
        if let Some(title) = &self.title {
            cmd.arg("--title").arg(title);
        }
        cmd
    }

    /// Replaces this process with the renderer, so that its output and exit status (2
    /// with one line for bad input) are the command's. The drawing lives in Python
    /// beside the bridge, which draws the same frames live (`--gif`).
    ///
    /// # Errors
    /// [`BagError::Renderer`] when it cannot be started.
    pub fn run(&self) -> BagResult<()> {
        use std::os::unix::process::CommandExt;
        let cause = self.command().exec();
        Err(BagError::Renderer {
            program: self.renderer.clone(),
            cause,
        })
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
        let Cli::Bag(a) = Cli::try_parse_from([
            "v2x", "bag", "render", "d", "--out", "v.mp4", "--every", "3",
        ])
        .unwrap();
        let BagCommand::Render(r) = &a.command else {
            panic!("{a:?}")
        };
        assert_eq!((r.every, r.title.as_deref()), (3, None));
        let cmd = r.command();
        assert_eq!(cmd.get_program(), "v2x-render");
        let args: Vec<_> = cmd.get_args().collect();
        assert_eq!(args, ["d", "--out", "v.mp4", "--every", "3"]);
        assert!(Cli::try_parse_from([
            "v2x", "bag", "render", "d", "--out", "v.gif", "--every", "0"
        ])
        .is_err());
        assert!(Cli::try_parse_from(["v2x", "bag", "render", "d"]).is_err());
        assert!(Cli::try_parse_from(["v2x", "bag", "info"]).is_err());
        assert!(Cli::try_parse_from(["v2x", "bag", "play", "d"]).is_err());
    }
}
