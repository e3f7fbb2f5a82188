//! `action_planner`: the acceleration commands of every control step.

use std::process::ExitCode;

use clap::Parser;
use v2x_graph::options::timeout;
use v2x_graph::planner::{ActionPlanner, PlannerNodeOptions};
use v2x_graph::run::{run_node, NodeArgs};
use v2x_graph::DecisionArgs;

/// Answers every /v2x/vehicle_states message with one /v2x/acceleration_commands
/// message (same step): each driving vehicle planned from the orders of the division
/// in force at that step, keeping the safety time gap.
#[derive(Debug, Parser)]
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

async fn run(cli: Cli) -> anyhow::Result<()> {
    let opts = PlannerNodeOptions {
        mode: cli.decision.mode,
        decision: cli.decision.decision_options()?,
        order_timeout: timeout("order-timeout", cli.order_timeout)?,
        command_validity: timeout("command-validity", cli.command_validity)?,
        anytime: cli.anytime,
    };
    run_node(&cli.node, "/", ActionPlanner::new(opts)).await?;
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    cli.node.init_logging();
    v2x_graph::run::main_with(run(cli), "action_planner")
}
