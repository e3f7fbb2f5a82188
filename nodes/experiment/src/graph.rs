//! The composition of the node graph for one episode: which processes, with which
//! arguments. The one place that knows it: `v2x experiment` starts these processes,
//! and `v2x graph` prints them as JSON for the Python launchers
//! (`launch_scripts/launch.py`, `launch_scripts/v2x_graph.launch.py`).

use std::path::{Path, PathBuf};

use v2x_core::modes::Mode;

use crate::grid::Method;
use crate::timing::SyncMode;

/// The reasoner of the negotiating nodes (vehicle agents and RSU) and how they reach it.
#[derive(Debug, Clone, PartialEq)]
pub enum ReasonerSetup {
    /// The deterministic rule reasoner.
    Rule,
    /// An OpenAI-compatible server.
    Server {
        /// Base URL up to `/v1`; `None`: the nodes' `V2X_LLM_BASE_URL`.
        url: Option<String>,
        /// Model name; `None`: the nodes' `V2X_LLM_MODEL`.
        model: Option<String>,
        /// It is `v2x llm-serve`, which understands the schema extensions (the run's own
        /// server for `--reasoner embedded`).
        ours: bool,
    },
    /// Every episode replays its transcript from an earlier run.
    Replay {
        /// The earlier run's directory: `<from>/episodes/<episode>/exchanges.jsonl`.
        from: PathBuf,
    },
    /// Every negotiating node loads the embedded model itself (`v2x graph`; the
    /// experiment serves one model to all of them instead, as a `Server`).
    Embedded,
}

impl ReasonerSetup {
    /// Whether an LLM (or its replay) answers: its calls are slow and transcribed.
    pub fn is_llm(&self) -> bool {
        !matches!(self, Self::Rule)
    }
}

/// Where the executables are and what every node is told.
#[derive(Debug, Clone)]
pub struct GraphConfig {
    /// Directory of the Rust node executables (`target/release`).
    pub bin_dir: PathBuf,
    /// The bridge command (`.venv/bin/v2x-bridge`).
    pub bridge: PathBuf,
    /// Reasoner of the negotiating nodes.
    pub reasoner: ReasonerSetup,
    /// LLM reasoners: wall seconds one negotiation (a vehicle's viewpoint, a group's or
    /// the RSU's negotiation) may take; the nodes' and the bridge's timeouts are nested
    /// above it, and the lock-step simulation waits meanwhile.
    pub llm_budget_s: f64,
    /// Safety time gap (s); `None` keeps the nodes' default.
    pub dt_safe: Option<f64>,
    /// How simulated time advances (the bridge's `--sync`).
    pub sync: SyncMode,
    /// Real time: simulated seconds per wall second.
    pub realtime_factor: f64,
    /// Extra arguments for every Rust node.
    pub node_args: Vec<String>,
    /// Extra arguments for the bridge.
    pub bridge_args: Vec<String>,
    /// The run's output directory (`v2x experiment --out`; `None` for `v2x graph`). With
    /// a `Server` reasoner every node of the run shares [`capabilities_path`] in it, so
    /// the server's structured-output form is negotiated once per run, not per node.
    pub run_dir: Option<PathBuf>,
    /// Environment every process gets beside the inherited one: what `env.sh` sets, for
    /// launchers that did not source it (`v2x graph`; `v2x experiment` sets it in its own
    /// process instead, [`crate::environment::RepoEnv::apply`]).
    pub env: Vec<(String, String)>,
}

/// One process to start.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ProcessSpec {
    /// Its name in logs (one log file per process).
    pub name: String,
    /// The executable.
    pub program: PathBuf,
    /// Its arguments.
    pub args: Vec<String>,
    /// Environment beside the inherited one: `[name, value]` pairs.
    pub env: Vec<(String, String)>,
}

/// One episode of the graph.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeSpec {
    /// Decision method (or the IDM baseline).
    pub method: Method,
    /// Vehicles the bridge spawns.
    pub vehicles: usize,
    /// Scenario seed, passed to the bridge (`--seed`).
    pub seed: u64,
}

impl EpisodeSpec {
    /// The directory name of the episode: method, vehicle count and seed.
    pub fn name(&self) -> String {
        format!("{}_n{}_s{}", self.method, self.vehicles, self.seed)
    }
}

/// Where an episode's LLM exchanges go below an experiment's output directory.
pub fn transcript_path(out_dir: &Path, episode: &EpisodeSpec) -> PathBuf {
    out_dir
        .join("episodes")
        .join(episode.name())
        .join("exchanges.jsonl")
}

/// The file through which the nodes of a run share what they learnt of the LLM server
/// (`V2X_LLM_CAPABILITIES`, see `v2x_llm::capability`).
pub fn capabilities_path(out_dir: &Path) -> PathBuf {
    out_dir.join("llm-capabilities.json")
}

fn strings<const N: usize>(items: [&str; N]) -> Vec<String> {
    items.iter().map(|s| (*s).to_owned()).collect()
}

/// Vehicle ids as the bridge names them.
pub fn vehicle_id(index: usize) -> String {
    format!("cav{index}")
}

impl GraphConfig {
    /// A Rust node; a deciding one (`mode`) gets the decision options, the divider
    /// (`None`) none.
    fn node(&self, name: &str, binary: &str, mode: Option<Mode>, extra: &[String]) -> ProcessSpec {
        let mut args = Vec::new();
        if let Some(mode) = mode {
            args.extend(["--mode".to_owned(), mode.name().to_owned()]);
            if let Some(dt) = self.dt_safe {
                args.extend(["--dt-safe".to_owned(), dt.to_string()]);
            }
        }
        args.extend(extra.iter().cloned());
        args.extend(self.llm_timeouts(binary));
        args.extend(self.node_args.iter().cloned());
        ProcessSpec {
            name: name.to_owned(),
            program: self.bin_dir.join(binary),
            args,
            env: [self.env.clone(), self.llm_env()].concat(),
        }
    }

    /// What a node is told of the LLM server beside its arguments: `v2x llm-serve` takes
    /// the schema extensions, and the run's nodes share one capability file.
    fn llm_env(&self) -> Vec<(String, String)> {
        let ReasonerSetup::Server { ours, .. } = &self.reasoner else {
            return Vec::new();
        };
        let mut env = Vec::new();
        if *ours {
            env.push(("V2X_LLM_SCHEMA_EXTENSIONS".to_owned(), "1".to_owned()));
        }
        if let Some(dir) = &self.run_dir {
            let file = capabilities_path(dir).display().to_string();
            env.push(("V2X_LLM_CAPABILITIES".to_owned(), file));
        }
        env
    }

    /// The reasoner options of a negotiating node in `episode`.
    fn reasoner_args(&self, episode: &EpisodeSpec) -> Vec<String> {
        match &self.reasoner {
            ReasonerSetup::Rule => strings(["--reasoner", "rule"]),
            ReasonerSetup::Server { url, model, .. } => {
                let mut args = strings(["--reasoner", "openai"]);
                if let Some(u) = url {
                    args.extend(strings(["--llm-url", u]));
                }
                if let Some(m) = model {
                    args.extend(strings(["--llm-model", m]));
                }
                args
            }
            ReasonerSetup::Replay { from } => {
                let transcript = transcript_path(from, episode).display().to_string();
                strings(["--reasoner", "replay", "--transcript", &transcript])
            }
            ReasonerSetup::Embedded => strings(["--reasoner", "embedded"]),
        }
    }

    /// Timeouts for `binary` nested above the LLM budget `b`: a member's viewpoint and
    /// a group's negotiation take up to `b` each, the RSU waits for both and then
    /// negotiates for up to `b`, the planner waits for the RSU, the bridge for the
    /// planner. Nothing for the rule reasoner (the nodes' defaults).
    fn llm_timeouts(&self, binary: &str) -> Vec<String> {
        if !self.reasoner.is_llm() {
            return Vec::new();
        }
        let b = self.llm_budget_s;
        let secs = |x: f64| format!("{x}");
        match binary {
            "vehicle_agent" => strings([
                "--viewpoint-timeout",
                &secs(b),
                "--negotiation-deadline",
                &secs(b),
            ]),
            "rsu_negotiator" => strings([
                "--order-timeout",
                &secs(2.0 * b + 10.0),
                "--negotiation-deadline",
                &secs(b),
            ]),
            "action_planner" => strings(["--order-timeout", &secs(3.0 * b + 20.0)]),
            "bridge" => strings(["--step-timeout", &secs(3.0 * b + 40.0)]),
            _ => Vec::new(),
        }
    }

    /// The processes of one episode; the bridge is last, so it starts when the nodes
    /// are already discovering each other. `summary` is where the bridge writes the
    /// episode summary (none: it writes none).
    pub fn processes(
        &self,
        episode: &EpisodeSpec,
        domain_id: u16,
        summary: Option<&Path>,
    ) -> Vec<ProcessSpec> {
        let reasoner = self.reasoner_args(episode);
        let mut out = Vec::new();
        let planned = episode.method.mode();
        if let Some(mode) = planned {
            out.push(self.node("group_divider", "group_divider", None, &[]));
            if mode.vehicles_decide() {
                for i in 0..episode.vehicles {
                    let id = vehicle_id(i);
                    let args = [
                        vec!["--vehicle-id".to_owned(), id.clone()],
                        reasoner.clone(),
                    ]
                    .concat();
                    out.push(self.node(
                        &format!("vehicle_agent_{id}"),
                        "vehicle_agent",
                        Some(mode),
                        &args,
                    ));
                }
            }
            out.push(self.node("rsu_negotiator", "rsu_negotiator", Some(mode), &reasoner));
            // Real time: the planner never waits for a negotiation (anytime orders).
            let anytime = match self.sync {
                SyncMode::Lockstep => Vec::new(),
                SyncMode::Realtime => strings(["--anytime"]),
            };
            out.push(self.node("action_planner", "action_planner", Some(mode), &anytime));
            // Draws what the others decided (/v2x/markers); decides nothing.
            out.push(self.node("graph_visualizer", "graph_visualizer", None, &[]));
        }
        // Every node subscribes to the states: the bridge starts once all of them have
        // matched, so a node that never came up fails the episode at once.
        let nodes = out.len().max(1);
        let mut bridge_args: Vec<String> = vec![
            "--expect-subscribers".into(),
            nodes.to_string(),
            "--vehicles".into(),
            episode.vehicles.to_string(),
            "--seed".into(),
            episode.seed.to_string(),
            "--mode".into(),
            if planned.is_some() { "cav" } else { "idm" }.into(),
            "--domain-id".into(),
            domain_id.to_string(),
        ];
        if let Some(summary) = summary {
            bridge_args.extend(["--out".into(), summary.display().to_string()]);
        }
        bridge_args.extend(self.llm_timeouts("bridge"));
        bridge_args.extend(self.sync.bridge_args(self.realtime_factor));
        bridge_args.extend(self.bridge_args.iter().cloned());
        out.push(ProcessSpec {
            name: "bridge".into(),
            program: self.bridge.clone(),
            args: bridge_args,
            env: self.env.clone(),
        });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> GraphConfig {
        GraphConfig {
            bin_dir: "/bin".into(),
            bridge: "/venv/bin/v2x-bridge".into(),
            reasoner: ReasonerSetup::Rule,
            llm_budget_s: 60.0,
            dt_safe: Some(2.0),
            sync: SyncMode::Lockstep,
            realtime_factor: 1.0,
            node_args: vec![],
            bridge_args: vec![],
            run_dir: None,
            env: vec![],
        }
    }

    #[test]
    fn iign_has_every_node_and_the_bridge_last() {
        let p = config().processes(
            &EpisodeSpec {
                method: Method::Mode(Mode::Iign),
                vehicles: 3,
                seed: 7,
            },
            42,
            Some(Path::new("/tmp/e.json")),
        );
        let names: Vec<&str> = p.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "group_divider",
                "vehicle_agent_cav0",
                "vehicle_agent_cav1",
                "vehicle_agent_cav2",
                "rsu_negotiator",
                "action_planner",
                "graph_visualizer",
                "bridge"
            ]
        );
        assert!(p[1].args.windows(2).any(|w| w == ["--vehicle-id", "cav0"]));
        assert!(p[1].args.windows(2).any(|w| w == ["--dt-safe", "2"]));
        assert!(
            p[0].args.is_empty(),
            "the divider takes no decision options"
        );
        assert!(p[6].args.is_empty(), "the visualizer takes no options");
        assert!(p[7].args.windows(2).any(|w| w == ["--domain-id", "42"]));
        assert!(p[7]
            .args
            .windows(2)
            .any(|w| w == ["--expect-subscribers", "7"]));
    }

    #[test]
    fn idm_is_the_bridge_alone_and_fcfs_has_no_agents() {
        let idm = config().processes(
            &EpisodeSpec {
                method: Method::Idm,
                vehicles: 4,
                seed: 0,
            },
            1,
            Some(Path::new("e.json")),
        );
        assert_eq!(idm.len(), 1);
        assert!(idm[0].args.windows(2).any(|w| w == ["--mode", "idm"]));
        let fcfs = config().processes(
            &EpisodeSpec {
                method: Method::Mode(Mode::Fcfs),
                vehicles: 4,
                seed: 0,
            },
            1,
            Some(Path::new("e.json")),
        );
        assert!(fcfs.iter().all(|p| !p.name.starts_with("vehicle_agent")));
    }

    #[test]
    fn real_time_changes_the_bridge_and_the_planner_only() {
        let episode = EpisodeSpec {
            method: Method::Mode(Mode::Iign),
            vehicles: 2,
            seed: 0,
        };
        let lockstep = config().processes(&episode, 0, None);
        let realtime = GraphConfig {
            sync: SyncMode::Realtime,
            realtime_factor: 0.5,
            ..config()
        }
        .processes(&episode, 0, None);
        let (bridge, rest) = realtime.split_last().unwrap();
        for (lock, real) in lockstep.iter().zip(rest) {
            // Only the planner changes below the bridge: it stops waiting for orders.
            let anytime = real.name == "action_planner";
            assert_eq!(real.args.contains(&"--anytime".to_owned()), anytime);
            assert_eq!(lock.args.len() + usize::from(anytime), real.args.len());
        }
        let tail = &bridge.args[bridge.args.len() - 4..];
        assert_eq!(tail, ["--sync", "realtime", "--realtime-factor", "0.5"]);
        let lockstep_bridge = lockstep.last().unwrap();
        assert!(!lockstep_bridge.args.contains(&"--sync".to_owned()));
    }

    #[test]
    fn the_nodes_of_a_served_run_share_one_capability_file() {
        let ep = EpisodeSpec {
            method: Method::Mode(Mode::Iign),
            vehicles: 3,
            seed: 0,
        };
        let env_of = |reasoner: ReasonerSetup, run_dir: Option<&str>| {
            let c = GraphConfig {
                reasoner,
                run_dir: run_dir.map(PathBuf::from),
                ..config()
            };
            c.processes(&ep, 1, None)
                .into_iter()
                .map(|p| (p.name, p.env))
                .collect::<Vec<_>>()
        };
        let openai = || ReasonerSetup::Server {
            url: Some("http://127.0.0.1:18555/v1".into()),
            model: Some("smollm2".into()),
            ours: false,
        };
        let want = (
            "V2X_LLM_CAPABILITIES".to_owned(),
            "/runs/x/llm-capabilities.json".to_owned(),
        );
        let served = env_of(openai(), Some("/runs/x"));
        let negotiating: Vec<_> = served
            .iter()
            .filter(|(n, _)| n.starts_with("vehicle_agent") || n == "rsu_negotiator")
            .collect();
        assert_eq!(negotiating.len(), 4);
        for (name, env) in &negotiating {
            assert_eq!(env, &vec![want.clone()], "{name}: one file, no extensions");
        }
        let (_, bridge_env) = served.last().unwrap();
        assert!(bridge_env.is_empty(), "the bridge asks no LLM");
        // `v2x llm-serve` also gets the extensions; the file is the same.
        let ours = env_of(
            ReasonerSetup::Server {
                url: None,
                model: None,
                ours: true,
            },
            Some("/runs/x"),
        );
        let agent = &ours
            .iter()
            .find(|(n, _)| n == "vehicle_agent_cav0")
            .unwrap()
            .1;
        assert!(agent.contains(&want));
        assert!(agent.contains(&("V2X_LLM_SCHEMA_EXTENSIONS".into(), "1".into())));
        // No run directory (`v2x graph`), or no server: no file.
        assert!(env_of(openai(), None).iter().all(|(_, e)| e.is_empty()));
        for reasoner in [
            ReasonerSetup::Rule,
            ReasonerSetup::Embedded,
            ReasonerSetup::Replay {
                from: "/runs/a".into(),
            },
        ] {
            assert!(env_of(reasoner, Some("/runs/x"))
                .iter()
                .all(|(_, e)| e.is_empty()));
        }
    }

    #[test]
    fn llm_reasoners_get_nested_timeouts_and_replay_its_own_episode() {
        let served = GraphConfig {
            reasoner: ReasonerSetup::Server {
                url: Some("http://127.0.0.1:9/v1".into()),
                model: None,
                ours: true,
            },
            ..config()
        };
        let ep = EpisodeSpec {
            method: Method::Mode(Mode::Iign),
            vehicles: 2,
            seed: 3,
        };
        let p = served.processes(&ep, 1, Some(Path::new("e.json")));
        let arg = |p: &ProcessSpec, flag: &str| -> f64 {
            let i = p
                .args
                .iter()
                .position(|a| a == flag)
                .unwrap_or_else(|| panic!("{} has no {flag}", p.name));
            p.args[i + 1].parse().unwrap()
        };
        let by_name = |n: &str| p.iter().find(|p| p.name == n).unwrap();
        let agent = by_name("vehicle_agent_cav0");
        assert!(agent.args.windows(2).any(|w| w == ["--reasoner", "openai"]));
        assert!(agent
            .env
            .contains(&("V2X_LLM_SCHEMA_EXTENSIONS".into(), "1".into())));
        let viewpoint = arg(agent, "--viewpoint-timeout");
        let rsu_wait = arg(by_name("rsu_negotiator"), "--order-timeout");
        let planner_wait = arg(by_name("action_planner"), "--order-timeout");
        let step = arg(by_name("bridge"), "--step-timeout");
        assert!(viewpoint + arg(agent, "--negotiation-deadline") < rsu_wait);
        assert!(rsu_wait + arg(by_name("rsu_negotiator"), "--negotiation-deadline") < planner_wait);
        assert!(planner_wait < step);

        let replay = GraphConfig {
            reasoner: ReasonerSetup::Replay {
                from: "/runs/a".into(),
            },
            ..config()
        };
        let p = replay.processes(&ep, 1, Some(Path::new("e.json")));
        let want = "/runs/a/episodes/iign_n2_s3/exchanges.jsonl";
        assert!(
            p[1].args.windows(2).any(|w| w == ["--transcript", want]),
            "{:?}",
            p[1].args
        );
        assert!(config()
            .processes(&ep, 1, Some(Path::new("e.json")))
            .iter()
            .all(|p| !p.args.iter().any(|a| a.contains("timeout"))));
    }
}
