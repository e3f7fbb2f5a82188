//! `v2x graph`: the processes of one episode of the node graph, as JSON, from the one
//! composition ([`v2x_experiment::graph`]) that `v2x experiment` starts too. The Python
//! launchers (`launch_scripts/launch.py`, `launch_scripts/v2x_graph.launch.py`) start
//! what it prints.

use std::ffi::OsString;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use v2x_experiment::environment::{check_programs, RepoEnv};
use v2x_experiment::graph::{EpisodeSpec, GraphConfig, ReasonerSetup};
use v2x_experiment::timing::SyncMode;
use v2x_experiment::Method;
use v2x_graph::{DecisionArgs, ReasonerKind};

use crate::io::print_json;

/// How the graph of an episode is composed: options shared by `v2x graph` and
/// `v2x experiment`, checked once ([`GraphOptions::config`]).
#[derive(Args, Debug)]
pub struct GraphOptions {
    /// Directory of the node executables (default: beside this `v2x`).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// The bridge command.
    #[arg(long, default_value = "v2x-bridge")]
    pub bridge: PathBuf,
    /// Safety time gap between conflicting vehicles (s); default: the nodes'.
    #[arg(long)]
    pub dt_safe: Option<f64>,
    /// Reasoner of the negotiating nodes: rule (deterministic, default), embedded, openai
    /// (a server at --llm-url or the nodes' $V2X_LLM_BASE_URL), replay (`v2x experiment
    /// --replay-from`).
    #[arg(long, value_enum, default_value_t = ReasonerKind::Rule)]
    pub reasoner: ReasonerKind,
    /// openai: the server's base URL up to /v1 (default: the nodes' $V2X_LLM_BASE_URL).
    #[arg(long)]
    pub llm_url: Option<String>,
    /// openai: the model name (default: the nodes' $V2X_LLM_MODEL).
    #[arg(long)]
    pub llm_model: Option<String>,
    /// LLM reasoners: wall seconds one negotiation may take (viewpoint, group, RSU); the
    /// nodes' and the bridge's timeouts are nested above it.
    #[arg(long, default_value_t = 120.0)]
    pub llm_budget: f64,
    /// lockstep: the simulation waits for every command (reproducible); realtime:
    /// simulated time runs at wall rate, late commands are not waited for and a vehicle
    /// without a valid one performs its minimal-risk manoeuvre.
    #[arg(long, default_value_t = SyncMode::Lockstep)]
    pub sync: SyncMode,
    /// realtime: simulated seconds per wall second.
    #[arg(long, default_value_t = 1.0)]
    pub realtime_factor: f64,
    /// Extra argument for every Rust node (repeatable).
    #[arg(long = "node-arg", allow_hyphen_values = true)]
    pub node_args: Vec<String>,
    /// Extra argument for the bridge (repeatable).
    #[arg(long = "bridge-arg", allow_hyphen_values = true)]
    pub bridge_args: Vec<String>,
}

impl GraphOptions {
    /// Fails unless the LLM server options go with `--reasoner openai`.
    pub fn check_reasoner_options(&self) -> anyhow::Result<()> {
        for (option, given) in [
            ("--llm-url", self.llm_url.is_some()),
            ("--llm-model", self.llm_model.is_some()),
        ] {
            anyhow::ensure!(
                !given || self.reasoner == ReasonerKind::Openai,
                "{option} only applies to --reasoner openai"
            );
        }
        Ok(())
    }

    /// The composition with `reasoner` and `env` for every process, every option checked
    /// as the nodes check it.
    pub fn config(
        &self,
        reasoner: ReasonerSetup,
        env: Vec<(String, String)>,
    ) -> anyhow::Result<GraphConfig> {
        if let Some(dt_safe) = self.dt_safe {
            DecisionArgs {
                dt_safe,
                ..DecisionArgs::default()
            }
            .decision_options()?;
        }
        anyhow::ensure!(
            self.llm_budget.is_finite() && self.llm_budget > 0.0,
            "--llm-budget must be positive"
        );
        anyhow::ensure!(
            self.realtime_factor.is_finite() && self.realtime_factor > 0.0,
            "--realtime-factor must be positive"
        );
        let bin_dir = match &self.bin_dir {
            Some(d) => d.clone(),
            None => std::env::current_exe()?
                .parent()
                .context("v2x has no directory")?
                .to_path_buf(),
        };
        Ok(GraphConfig {
            bin_dir,
            bridge: self.bridge.clone(),
            reasoner,
            llm_budget_s: self.llm_budget,
            dt_safe: self.dt_safe,
            sync: self.sync,
            realtime_factor: self.realtime_factor,
            node_args: self.node_args.clone(),
            bridge_args: self.bridge_args.clone(),
            run_dir: None,
            env,
        })
    }
}

/// Arguments of `v2x graph`.
#[derive(Args, Debug)]
pub struct GraphArgs {
    /// Number of vehicles (cav0..cav{N-1}).
    #[arg(long)]
    pub vehicles: usize,
    /// Episode seed (the bridge's).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Decision mode of the nodes (ivd, ign, iign, fcfs, optimal), or idm (the bridge
    /// alone with stock IDM vehicles).
    #[arg(long, default_value = "iign")]
    pub mode: Method,
    /// ROS domain of the bridge.
    #[arg(long, default_value_t = 0)]
    pub domain_id: u16,
    /// Where the bridge writes the episode summary (default: nowhere).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub graph: GraphOptions,
}

/// Runs `v2x graph`: prints `[{"name", "program", "args", "env"}, ...]`, bridge last.
pub fn run(args: &GraphArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.vehicles >= 1, "--vehicles must be at least 1");
    let g = &args.graph;
    g.check_reasoner_options()?;
    let reasoner = match g.reasoner {
        ReasonerKind::Rule => ReasonerSetup::Rule,
        ReasonerKind::Embedded => ReasonerSetup::Embedded,
        ReasonerKind::Openai => ReasonerSetup::Server {
            url: g.llm_url.clone(),
            model: g.llm_model.clone(),
            ours: false,
        },
        other => anyhow::bail!("--reasoner {other:?}: use `v2x experiment --reasoner replay`"),
    };
    // The launchers start what is printed: each process carries what env.sh sets.
    let repo = RepoEnv::find()?;
    let path = repo
        .vars
        .iter()
        .find(|(k, _)| k == "PATH")
        .map(|(_, v)| OsString::from(v))
        .or_else(|| std::env::var_os("PATH"))
        .unwrap_or_default();
    let config = g.config(reasoner, repo.vars)?;
    let episode = EpisodeSpec {
        method: args.mode,
        vehicles: args.vehicles,
        seed: args.seed,
    };
    let processes = config.processes(&episode, args.domain_id, args.out.as_deref());
    check_programs(&processes, &path)?;
    print_json(&processes)
}
