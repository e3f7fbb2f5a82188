//! The composition of the node graph for one episode: which processes, with which
//! arguments. The one place that knows it; `v2x launch` and `v2x experiment` both use it.

use std::path::{Path, PathBuf};

use crate::grid::Method;

/// Where the executables are and what every node is told.
#[derive(Debug, Clone)]
pub struct GraphConfig {
    /// Directory of the Rust node executables (`target/release`).
    pub bin_dir: PathBuf,
    /// The bridge command (`.venv/bin/v2x-bridge`).
    pub bridge: PathBuf,
    /// Reasoner of the negotiating nodes (`rule`, ...).
    pub reasoner: String,
    /// Safety time gap (s); `None` keeps the nodes' default.
    pub dt_safe: Option<f64>,
    /// Extra arguments for every Rust node.
    pub node_args: Vec<String>,
    /// Extra arguments for the bridge.
    pub bridge_args: Vec<String>,
}

/// One process to start.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessSpec {
    pub name: String,
    pub program: PathBuf,
    pub args: Vec<String>,
}

/// One episode of the graph.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeSpec {
    pub method: Method,
    pub vehicles: usize,
    pub seed: u64,
}

/// Vehicle ids as the bridge names them.
pub fn vehicle_id(index: usize) -> String {
    format!("cav{index}")
}

impl GraphConfig {
    fn node(&self, name: &str, binary: &str, method: Method, extra: &[String]) -> ProcessSpec {
        let mut args = vec!["--mode".to_owned(), method.name().to_owned()];
        if let Some(dt) = self.dt_safe {
            args.extend(["--dt-safe".to_owned(), dt.to_string()]);
        }
        args.extend(extra.iter().cloned());
        args.extend(self.node_args.iter().cloned());
        ProcessSpec { name: name.to_owned(), program: self.bin_dir.join(binary), args }
    }

    /// The processes of one episode; the bridge is last, so it starts when the nodes
    /// are already discovering each other. `summary` is where the bridge writes the
    /// episode summary.
    pub fn processes(&self, episode: &EpisodeSpec, domain_id: u16, summary: &Path) -> Vec<ProcessSpec> {
        let reasoner = vec!["--reasoner".to_owned(), self.reasoner.clone()];
        let mut out = Vec::new();
        let planned = episode.method != Method::Idm;
        if planned {
            out.push(self.node("group_divider", "group_divider", episode.method, &[]));
            if matches!(episode.method, Method::Ivd | Method::Ign | Method::Iign) {
                for i in 0..episode.vehicles {
                    let id = vehicle_id(i);
                    let args = [vec!["--vehicle-id".to_owned(), id.clone()], reasoner.clone()].concat();
                    out.push(self.node(&format!("vehicle_agent_{id}"), "vehicle_agent", episode.method, &args));
                }
            }
            out.push(self.node("rsu_negotiator", "rsu_negotiator", episode.method, &reasoner));
            out.push(self.node("action_planner", "action_planner", episode.method, &[]));
        }
        let mut bridge_args: Vec<String> = vec![
            "--vehicles".into(),
            episode.vehicles.to_string(),
            "--seed".into(),
            episode.seed.to_string(),
            "--mode".into(),
            if planned { "cav" } else { "idm" }.into(),
            "--domain-id".into(),
            domain_id.to_string(),
            "--out".into(),
            summary.display().to_string(),
        ];
        bridge_args.extend(self.bridge_args.iter().cloned());
        out.push(ProcessSpec { name: "bridge".into(), program: self.bridge.clone(), args: bridge_args });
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
            reasoner: "rule".into(),
            dt_safe: Some(2.0),
            node_args: vec![],
            bridge_args: vec![],
        }
    }

    #[test]
    fn iign_has_every_node_and_the_bridge_last() {
        let p = config().processes(&EpisodeSpec { method: Method::Iign, vehicles: 3, seed: 7 }, 42, Path::new("/tmp/e.json"));
        let names: Vec<&str> = p.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            ["group_divider", "vehicle_agent_cav0", "vehicle_agent_cav1", "vehicle_agent_cav2", "rsu_negotiator", "action_planner", "bridge"]
        );
        assert!(p[1].args.windows(2).any(|w| w == ["--vehicle-id", "cav0"]));
        assert!(p[0].args.windows(2).any(|w| w == ["--dt-safe", "2"]));
        assert!(p[6].args.windows(2).any(|w| w == ["--domain-id", "42"]));
    }

    #[test]
    fn idm_is_the_bridge_alone_and_fcfs_has_no_agents() {
        let idm = config().processes(&EpisodeSpec { method: Method::Idm, vehicles: 4, seed: 0 }, 1, Path::new("e.json"));
        assert_eq!(idm.len(), 1);
        assert!(idm[0].args.windows(2).any(|w| w == ["--mode", "idm"]));
        let fcfs = config().processes(&EpisodeSpec { method: Method::Fcfs, vehicles: 4, seed: 0 }, 1, Path::new("e.json"));
        assert!(fcfs.iter().all(|p| !p.name.starts_with("vehicle_agent")));
    }
}
