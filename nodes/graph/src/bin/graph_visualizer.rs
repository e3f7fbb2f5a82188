//! `graph_visualizer`: the scene on /v2x/markers for Foxglove and RViz.

use std::process::ExitCode;

use clap::Parser;
use v2x_graph::run::{run_node, NodeArgs};
use v2x_graph::visualizer::Visualizer;

/// Draws every step of the episode on /v2x/markers (visualization_msgs/MarkerArray, frame
/// map): the vehicles as boxes coloured by group with their id and rank, the conflict
/// points of the division, the lanes and the RSU's global order. Decides nothing.
#[derive(Debug, Parser)]
#[command(version)]
struct Cli {
    #[command(flatten)]
    node: NodeArgs,
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    run_node(&cli.node, "/", Visualizer::new()).await?;
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    cli.node.init_logging();
    v2x_graph::run::main_with(run(cli), "graph_visualizer")
}
