//! `vehicle_agent`: one connected vehicle's part in the negotiation (V2V).

use std::process::ExitCode;

use v2x_graph::agent::{AgentOptions, VehicleAgent};
use v2x_graph::options::timeout;
use v2x_graph::run::{parse_args, run_node, NodeArgs, NodeCli};
use v2x_graph::{make_reasoner, DecisionArgs, ReasonerArgs};

/// One vehicle's agent: its viewpoint in its group's negotiation, the group's
/// consensus when it coordinates the group (IGN, I&IGN), or its own pass-order belief
/// (IVD).
#[derive(Debug, clap::Parser)]
#[command(version)]
struct Cli {
    /// The vehicle (VehicleState.id), e.g. cav3.
    #[arg(long)]
    vehicle_id: String,
    /// Wall seconds a coordinator waits for its members' viewpoints; a missing one
    /// abstains.
    #[arg(long, default_value_t = AgentOptions::default().viewpoint_timeout.as_secs_f64())]
    viewpoint_timeout: f64,
    /// Wall seconds a coordinator's negotiation may take once the viewpoints are in;
    /// reasoner calls after that fail and the fallback decides.
    #[arg(long, default_value_t = AgentOptions::default().negotiation_deadline.as_secs_f64())]
    negotiation_deadline: f64,
    #[command(flatten)]
    decision: DecisionArgs,
    #[command(flatten)]
    reasoner: ReasonerArgs,
    /// Default namespace: /<vehicle-id>.
    #[command(flatten)]
    node: NodeArgs,
}

impl NodeCli for Cli {
    fn node(&self) -> &NodeArgs {
        &self.node
    }

    fn default_namespace(&self) -> String {
        format!("/{}", self.vehicle_id)
    }
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    if cli.vehicle_id.is_empty() {
        anyhow::bail!("--vehicle-id must not be empty");
    }
    let decision = cli.decision.decision_options()?;
    let reasoner = make_reasoner(&cli.reasoner, &decision.planner)?;
    let opts = AgentOptions {
        mode: cli.decision.mode,
        decision,
        viewpoint_timeout: timeout("viewpoint-timeout", cli.viewpoint_timeout)?,
        negotiation_deadline: timeout("negotiation-deadline", cli.negotiation_deadline)?,
    };
    let agent = VehicleAgent::new(cli.vehicle_id.clone(), opts, reasoner);
    run_node(&cli.node, &cli.default_namespace(), agent).await?;
    Ok(())
}

fn main() -> ExitCode {
    let cli = parse_args::<Cli, VehicleAgent>().cli;
    cli.node.init_logging();
    v2x_graph::run::main_with(run(cli), "vehicle_agent")
}

#[cfg(test)]
mod tests {
    use super::*;
    use v2x_graph::params::{check_defaults, DEFAULTS_FILE};
    use v2x_graph::Logic;

    #[test]
    fn the_launch_defaults_are_the_nodes_defaults() {
        check_defaults(
            VehicleAgent::NAME,
            &["--vehicle-id", "cav0"],
            DEFAULTS_FILE,
            Cli::fully_qualified::<VehicleAgent>,
        )
        .unwrap();
    }
}
