//! `graph_visualizer`: the scene on /v2x/markers for Foxglove and RViz.

use std::process::ExitCode;

use v2x_graph::run::{parse_args, run_node, NodeArgs, NodeCli};
use v2x_graph::visualizer::Visualizer;

/// Draws every step of the episode on /v2x/markers (visualization_msgs/MarkerArray, frame
/// map): the vehicles as boxes coloured by group with their id and rank, the conflict
/// points of the division, the lanes and the RSU's global order. Decides nothing.
#[derive(Debug, clap::Parser)]
#[command(version)]
struct Cli {
    #[command(flatten)]
    node: NodeArgs,
}

impl NodeCli for Cli {
    fn node(&self) -> &NodeArgs {
        &self.node
    }
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    run_node(&cli.node, &cli.default_namespace(), Visualizer::new()).await?;
    Ok(())
}

fn main() -> ExitCode {
    let cli = parse_args::<Cli, Visualizer>().cli;
    cli.node.init_logging();
    v2x_graph::run::main_with(run(cli), "graph_visualizer")
}

#[cfg(test)]
mod tests {
    use super::*;
    use v2x_graph::params::{check_defaults, DEFAULTS_FILE};
    use v2x_graph::Logic;

    #[test]
    fn the_launch_defaults_are_the_nodes_defaults() {
        check_defaults(
            Visualizer::NAME,
            &[],
            DEFAULTS_FILE,
            Cli::fully_qualified::<Visualizer>,
        )
        .unwrap();
    }
}
