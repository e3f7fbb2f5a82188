//! `rsu_negotiator`: the roadside unit (V2I).

use std::process::ExitCode;

use v2x_core::schedule::SearchOptions;
use v2x_graph::options::timeout;
use v2x_graph::rsu::{Rsu, RsuOptions};
use v2x_graph::run::{parse_args, run_node, NodeArgs, NodeCli};
use v2x_graph::{make_reasoner, DecisionArgs, ReasonerArgs};

/// The roadside unit: the global pass order from the groups' orders (I&IGN), or the
/// reference schedules (FCFS, optimal), on /v2x/pass_order, with the negotiation
/// records.
#[derive(Debug, clap::Parser)]
#[command(version)]
struct Cli {
    /// Wall seconds to wait for every group's local order; a missing group's members
    /// then go first come, first served.
    #[arg(long, default_value_t = RsuOptions::default().order_timeout.as_secs_f64())]
    order_timeout: f64,
    /// Optimal mode: most search nodes (planned vehicles) before taking the best order
    /// found.
    #[arg(long, default_value_t = SearchOptions::default().max_nodes)]
    max_nodes: u64,
    /// Wall seconds the inter-group negotiation may take; reasoner calls after that
    /// fail and the fallback decides.
    #[arg(long, default_value_t = RsuOptions::default().negotiation_deadline.as_secs_f64())]
    negotiation_deadline: f64,
    #[command(flatten)]
    decision: DecisionArgs,
    #[command(flatten)]
    reasoner: ReasonerArgs,
    #[command(flatten)]
    node: NodeArgs,
}

impl NodeCli for Cli {
    fn node(&self) -> &NodeArgs {
        &self.node
    }
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    let decision = cli.decision.decision_options()?;
    let reasoner = make_reasoner(&cli.reasoner, &decision.planner)?;
    let opts = RsuOptions {
        mode: cli.decision.mode,
        decision,
        order_timeout: timeout("order-timeout", cli.order_timeout)?,
        negotiation_deadline: timeout("negotiation-deadline", cli.negotiation_deadline)?,
        search: SearchOptions {
            max_nodes: cli.max_nodes,
        },
    };
    run_node(
        &cli.node,
        &cli.default_namespace(),
        Rsu::new(opts, reasoner),
    )
    .await?;
    Ok(())
}

fn main() -> ExitCode {
    let cli = parse_args::<Cli, Rsu>().cli;
    cli.node.init_logging();
    v2x_graph::run::main_with(run(cli), "rsu_negotiator")
}

#[cfg(test)]
mod tests {
    use super::*;
    use v2x_graph::params::{check_defaults, DEFAULTS_FILE};
    use v2x_graph::Logic;

    #[test]
    fn the_launch_defaults_are_the_nodes_defaults() {
        check_defaults(Rsu::NAME, &[], DEFAULTS_FILE, Cli::fully_qualified::<Rsu>).unwrap();
    }
}
