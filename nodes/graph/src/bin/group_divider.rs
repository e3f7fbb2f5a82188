//! `group_divider`: the group division in force, for every step of the states.

use std::process::ExitCode;

use v2x_graph::divider::{DividerOptions, GroupDivider};
use v2x_graph::run::{parse_args, run_node, NodeArgs, NodeCli};

/// Divides the active vehicles into groups (motif adjacency matrix + spectral
/// clustering) and publishes the division in force on /v2x/groups for every
/// /v2x/vehicle_states message.
#[derive(Debug, clap::Parser)]
#[command(version)]
struct Cli {
    /// Regroup every this many seconds of simulation time (and whenever the set of
    /// active vehicles changes).
    #[arg(long, default_value_t = DividerOptions::default().regroup_period)]
    regroup_period: f64,
    /// Most groups the clustering may form.
    #[arg(long, default_value_t = DividerOptions::default().grouping.cluster.max_groups)]
    max_groups: usize,
    #[command(flatten)]
    node: NodeArgs,
}

impl NodeCli for Cli {
    fn node(&self) -> &NodeArgs {
        &self.node
    }
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    if !(cli.regroup_period.is_finite() && cli.regroup_period > 0.0) {
        anyhow::bail!(
            "--regroup-period must be a number of seconds > 0, got {}",
            cli.regroup_period
        );
    }
    if cli.max_groups == 0 {
        anyhow::bail!("--max-groups must be at least 1");
    }
    let mut opts = DividerOptions {
        regroup_period: cli.regroup_period,
        ..DividerOptions::default()
    };
    opts.grouping.cluster.max_groups = cli.max_groups;
    run_node(&cli.node, &cli.default_namespace(), GroupDivider::new(opts)).await?;
    Ok(())
}

fn main() -> ExitCode {
    let cli = parse_args::<Cli, GroupDivider>().cli;
    cli.node.init_logging();
    v2x_graph::run::main_with(run(cli), "group_divider")
}

#[cfg(test)]
mod tests {
    use super::*;
    use v2x_graph::params::{check_defaults, DEFAULTS_FILE};
    use v2x_graph::Logic;

    #[test]
    fn the_launch_defaults_are_the_nodes_defaults() {
        check_defaults(
            GroupDivider::NAME,
            &[],
            DEFAULTS_FILE,
            Cli::fully_qualified::<GroupDivider>,
        )
        .unwrap();
    }
}
