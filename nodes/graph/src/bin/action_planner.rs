//! `action_planner`: the acceleration commands of every control step.

use std::process::ExitCode;

use v2x_graph::options::timeout;
use v2x_graph::planner::{ActionPlanner, PlannerNodeOptions};
use v2x_graph::run::{parse_args, run_node, NodeArgs, NodeCli};
use v2x_graph::DecisionArgs;

/// Answers every /v2x/vehicle_states message with one /v2x/acceleration_commands
/// message (same step): each driving vehicle planned from the orders of the division
/// in force at that step, keeping the safety time gap.
#[derive(Debug, clap::Parser)]
#[command(version)]
struct Cli {
    /// Wall seconds to wait for the orders of a step's division before planning from
    /// the previous orders.
    #[arg(long, default_value_t = PlannerNodeOptions::default().order_timeout.as_secs_f64())]
    order_timeout: f64,
    /// Simulation seconds after the states' stamp up to which the commands may still
    /// be applied (AccelerationCommandArray.valid_until).
    #[arg(long, default_value_t = PlannerNodeOptions::default().command_validity.as_secs_f64())]
    command_validity: f64,
    /// Never wait for orders (real time): plan every step at once from the best order at
    /// hand; a newer order replaces it only where the switch is feasible.
    #[arg(long)]
    anytime: bool,
    #[command(flatten)]
    decision: DecisionArgs,
    #[command(flatten)]
    node: NodeArgs,
}

impl NodeCli for Cli {
    fn node(&self) -> &NodeArgs {
        &self.node
    }
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    let opts = PlannerNodeOptions {
        mode: cli.decision.mode,
        decision: cli.decision.decision_options()?,
        order_timeout: timeout("order-timeout", cli.order_timeout)?,
        command_validity: timeout("command-validity", cli.command_validity)?,
        anytime: cli.anytime,
    };
    run_node(
        &cli.node,
        &cli.default_namespace(),
        ActionPlanner::new(opts),
    )
    .await?;
    Ok(())
}

fn main() -> ExitCode {
    let cli = parse_args::<Cli, ActionPlanner>().cli;
    cli.node.init_logging();
    v2x_graph::run::main_with(run(cli), "action_planner")
}

#[cfg(test)]
mod tests {
    use super::*;
    use v2x_graph::params::{check_defaults, DEFAULTS_FILE};
    use v2x_graph::Logic;

    #[test]
    fn the_launch_defaults_are_the_nodes_defaults() {
        check_defaults(
            ActionPlanner::NAME,
            &[],
            DEFAULTS_FILE,
            Cli::fully_qualified::<ActionPlanner>,
        )
        .unwrap();
    }
}
