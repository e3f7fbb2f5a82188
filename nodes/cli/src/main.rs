//! `v2x`: the command line of v2x-coop. Thin: parse, call the core, print JSON.
//!
//! Every failure prints one line on stderr and exits with status 2.

mod experiment;
mod graph;
mod io;
mod negotiate;
mod pipeline;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "v2x",
    version,
    about = "Vehicle-infrastructure cooperative decision making"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Direct (Eq. 2), normalised and cumulative (Eq. 3) influence of a scene.
    Influence(pipeline::InfluenceArgs),
    /// Motif adjacency matrix (Eq. 4) of a weighted digraph `{"adj": [[...]]}`.
    Mam(pipeline::MamArgs),
    /// Cooperative group division of a scene.
    Group(pipeline::GroupArgs),
    /// Conflicts, pass-order negotiation (ivd, ign, iign; fcfs, optimal) and plans of a
    /// scene.
    Negotiate(negotiate::NegotiateArgs),
    /// The paper's evaluation over the node graph: episodes, summary, figures.
    Experiment(experiment::ExperimentArgs),
    /// The processes of one episode of the node graph (executables, arguments), as
    /// JSON: what `experiment` starts and the Python launchers run.
    Graph(graph::GraphArgs),
    /// Recorded bags: info, negotiation records as JSON lines, recovery, the episode video.
    Bag(v2x_recorder::cli::BagArgs),
    /// An OpenAI-compatible server (/v1/chat/completions, /v1/models) over the
    /// embedded model, until SIGINT/SIGTERM.
    LlmServe(v2x_llm::server::ServeArgs),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(), // --help, --version
        Err(e) => {
            let text = e.to_string();
            let first = text.lines().next().unwrap_or_default();
            eprintln!("v2x: {first}");
            return ExitCode::from(2);
        }
    };
    let result = match &cli.command {
        Command::Influence(args) => pipeline::influence(args),
        Command::Mam(args) => pipeline::mam(args),
        Command::Group(args) => pipeline::group(args),
        Command::Negotiate(args) => negotiate::run(args),
        Command::Experiment(args) => experiment::run(args),
        Command::Graph(args) => graph::run(args),
        Command::Bag(args) => args
            .run(&mut std::io::stdout().lock())
            .map_err(anyhow::Error::from),
        Command::LlmServe(args) => args.run().map_err(anyhow::Error::from),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("v2x: error: {}", one_line(&e));
            ExitCode::from(2)
        }
    }
}

/// The error and its causes on one line.
fn one_line(e: &anyhow::Error) -> String {
    e.chain()
        .map(|c| c.to_string().replace('\n', " "))
        .collect::<Vec<_>>()
        .join(": ")
}
