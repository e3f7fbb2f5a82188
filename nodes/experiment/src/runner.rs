//! Running episodes through the real graph: one private ROS domain per parallel job,
//! every process supervised, the negotiation traffic observed, the bridge's summary
//! evaluated. A failed episode becomes a record with its reason, never a safe one.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use v2x_core::kinematics::Limits;

use crate::evaluate::evaluate;
use v2x_llm::transcript::write_jsonl;

use crate::graph::{transcript_path, EpisodeSpec, GraphConfig, ProcessSpec, ReasonerSetup};
use crate::observer::{observe, Observation};
use crate::record::{EpisodeRecord, LlmUse};
use crate::supervisor::Supervisor;

/// How to run episodes.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The composition of every episode's graph.
    pub graph: GraphConfig,
    /// Everything goes below this directory.
    pub out_dir: PathBuf,
    /// Wall-clock limit of one episode.
    pub episode_timeout: Duration,
    /// Job `j` runs on domain `domain_base + j`.
    pub domain_base: u16,
    /// Parallel episodes.
    pub jobs: usize,
    /// Further attempts at an episode that failed to run.
    pub retries: usize,
    /// Record each episode to a rosbag2 MCAP bag with this recorder executable.
    pub recorder: Option<PathBuf>,
    /// Episodes rendered to GIF by the bridge.
    pub gif: Vec<EpisodeSpec>,
    /// Free flow for the delay metric.
    pub limits: Limits,
}

/// The bag directory of an episode (inside its directory): `bag_<method>_n<N>_s<seed>`.
pub fn bag_name(e: &EpisodeSpec) -> String {
    format!("bag_{}", e.name())
}

/// The recorder's process and log name.
const RECORDER: &str = "recorder";

/// How long the recorder may take to finish the bag after SIGINT.
const RECORDER_GRACE: Duration = Duration::from_secs(20);

/// Runs one episode on `domain_id` and evaluates it.
///
/// An episode that fails to run (a node that never came up, a timeout: never a
/// collision, which is an outcome) is run again up to `opts.retries` times; the earlier
/// failures stay in the record (`earlier_failures`) and the report.
pub fn run_episode(opts: &RunOptions, episode: &EpisodeSpec, domain_id: u16) -> EpisodeRecord {
    let dir = opts.out_dir.join("episodes").join(episode.name());
    let mut earlier = Vec::new();
    loop {
        let started = Instant::now();
        let outcome = run_in(opts, episode, domain_id, &dir);
        let wall_s = started.elapsed().as_secs_f64();
        let mut record = match outcome {
            Ok(mut record) => {
                record.wall_s = wall_s;
                record
            }
            Err(reason) => EpisodeRecord::failed(
                episode.method.name(),
                episode.vehicles,
                episode.seed,
                reason,
                wall_s,
            ),
        };
        match record.failure.take() {
            Some(reason) if earlier.len() < opts.retries => earlier.push(reason),
            failure => {
                record.failure = failure;
                record.earlier_failures = earlier;
                return record;
            }
        }
    }
}

fn run_in(
    opts: &RunOptions,
    episode: &EpisodeSpec,
    domain_id: u16,
    dir: &Path,
) -> Result<EpisodeRecord, String> {
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| format!("creating {}: {e}", logs.display()))?;
    let summary_path = dir.join("episode.json");
    let _ = std::fs::remove_file(&summary_path); // a stale summary must not pass for this run
    let mut processes = opts
        .graph
        .processes(episode, domain_id, Some(&summary_path));
    if opts.gif.contains(episode) {
        if let Some(bridge) = processes.last_mut() {
            bridge.args.extend([
                "--gif".to_owned(),
                dir.join("episode.gif").display().to_string(),
            ]);
        }
    }
    if let Some(recorder) = &opts.recorder {
        let bag = dir.join(bag_name(episode));
        let _ = std::fs::remove_dir_all(&bag); // the recorder refuses to overwrite
                                               // First, so that it is listening before the bridge's first step.
        let spec = ProcessSpec {
            name: RECORDER.into(),
            program: recorder.clone(),
            args: vec!["--output".into(), bag.display().to_string()],
            env: Vec::new(),
        };
        processes.insert(0, spec);
    }

    // The observer listens before anything else starts.
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let observer = std::thread::spawn(move || -> Result<Observation, String> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| e.to_string())?;
        rt.block_on(observe(domain_id, async {
            let _ = stop_rx.await; // a dropped sender also means stop
        }))
        .map_err(|e| format!("observer: {e}"))
    });

    if let ReasonerSetup::Replay { from } = &opts.graph.reasoner {
        let transcript = transcript_path(from, episode);
        if !transcript.is_file() {
            return Err(format!("nothing to replay: no {}", transcript.display()));
        }
    }
    let mut supervisor = Supervisor::new();
    let (mut bridge, mut recorder) = (None, None);
    for p in &processes {
        let mut env = vec![("ROS_DOMAIN_ID".to_owned(), domain_id.to_string())];
        env.extend(p.env.iter().cloned());
        let index = supervisor
            .spawn(&p.name, &p.program, &p.args, &env, &logs)
            .map_err(|e| e.to_string())?;
        match p.name.as_str() {
            "bridge" => bridge = Some(index),
            RECORDER => recorder = Some(index),
            _ => {}
        }
    }
    let bridge = bridge.ok_or("no bridge in the graph")?;
    let deadline = Instant::now() + opts.episode_timeout;
    let ended = loop {
        if let Some(status) = supervisor
            .process(bridge)
            .try_wait()
            .map_err(|e| e.to_string())?
        {
            break Ok(status);
        }
        if let Some((name, status)) = supervisor.first_exited(bridge).map_err(|e| e.to_string())? {
            break Err(format!(
                "{name} exited early ({status}); see {}",
                logs.join(format!("{name}.log")).display()
            ));
        }
        if Instant::now() > deadline {
            break Err(format!("timed out after {:?}", opts.episode_timeout));
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_millis(300)); // the last records in flight
    let _ = stop_tx.send(()); // the observer may already have failed; join tells
                              // The recorder last, with SIGINT, so that it has everything and finishes the bag.
    let recorded = recorder.map(|r| {
        supervisor.stop_all_but(r);
        supervisor.stop(r, libc::SIGINT, RECORDER_GRACE)
    });
    supervisor.stop_all();
    let observation = observer
        .join()
        .map_err(|_| "observer panicked".to_owned())?;
    let status = ended?;
    match recorded {
        Some(Ok(s)) if s.success() => {}
        Some(Ok(s)) => {
            return Err(format!(
                "recorder failed ({s}); see {}",
                logs.join(format!("{RECORDER}.log")).display()
            ))
        }
        Some(Err(e)) => return Err(format!("stopping the recorder: {e}")),
        None => {}
    }

    let text = std::fs::read_to_string(&summary_path).map_err(|e| {
        format!(
            "bridge ({status}) wrote no summary {}: {e}",
            summary_path.display()
        )
    })?;
    let metrics = evaluate(&text, &opts.limits).map_err(|e| e.to_string())?;
    if !status.success() {
        return Err(format!(
            "bridge aborted the episode: {} ({status})",
            metrics.end_reason
        ));
    }
    let observation = observation?;
    if let Some(first) = observation.errors.first() {
        // The rounds and reasoner counts would be incomplete.
        return Err(format!(
            "observer: {} message(s) could not be read, the first {first}",
            observation.errors.len()
        ));
    }
    let rounds = observation.rounds();
    let llm = if opts.graph.reasoner.is_llm() {
        let transcript = observation.transcript().map_err(|e| e.to_string())?;
        let path = transcript_path(&opts.out_dir, episode);
        write_jsonl(&path, &transcript).map_err(|e| format!("writing {}: {e}", path.display()))?;
        Some(LlmUse::of(&transcript))
    } else {
        None
    };
    Ok(EpisodeRecord {
        method: episode.method.name().to_owned(),
        vehicles: episode.vehicles,
        seed: episode.seed,
        failure: None,
        earlier_failures: Vec::new(),
        collision: metrics.collision,
        crashed_vehicles: metrics.crashed,
        cleared_vehicles: metrics.cleared,
        min_pet: metrics.min_pet,
        pets: metrics.pets,
        mean_speed: metrics.mean_speed,
        mean_delay: metrics.mean_delay,
        fallbacks: rounds.iter().filter(|r| r.fallback).count() as u32,
        reasoner_calls: observation.reasoner_calls(),
        llm,
        rounds,
        sync: opts.graph.sync,
        steps: metrics.steps,
        timing: metrics.timing,
        sim_s: metrics.sim_s,
        wall_s: 0.0,
    })
}

/// Runs every episode on `opts.jobs` parallel workers; `on_done` sees each record as it
/// completes. Returns the records in the order of `episodes`.
pub fn run_all(
    opts: &RunOptions,
    episodes: &[EpisodeSpec],
    mut on_done: impl FnMut(&EpisodeRecord),
) -> Vec<EpisodeRecord> {
    let queue: Arc<Mutex<VecDeque<(usize, EpisodeSpec)>>> =
        Arc::new(Mutex::new(episodes.iter().copied().enumerate().collect()));
    let (tx, rx) = mpsc::channel::<(usize, EpisodeRecord)>();
    let jobs = opts.jobs.clamp(1, episodes.len().max(1));
    let mut results: Vec<Option<EpisodeRecord>> = vec![None; episodes.len()];
    std::thread::scope(|scope| {
        for job in 0..jobs {
            let (queue, tx) = (Arc::clone(&queue), tx.clone());
            let domain = opts.domain_base + job as u16;
            scope.spawn(move || loop {
                let next = queue.lock().map(|mut q| q.pop_front()).unwrap_or(None);
                let Some((index, episode)) = next else { break };
                if tx
                    .send((index, run_episode(opts, &episode, domain)))
                    .is_err()
                {
                    break;
                }
            });
        }
        drop(tx);
        for (index, record) in rx {
            on_done(&record);
            results[index] = Some(record);
        }
    });
    results.into_iter().flatten().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::ReasonerSetup;
    use crate::grid::Method;
    use crate::timing::SyncMode;

    #[test]
    fn an_episode_that_fails_to_run_is_retried_and_reported_with_every_reason() {
        let out_dir = std::env::temp_dir().join(format!("v2x-runner-{}", std::process::id()));
        let opts = RunOptions {
            graph: GraphConfig {
                bin_dir: "/nonexistent".into(),
                bridge: "/bin/false".into(), // exits 1 at once, writes no summary
                reasoner: ReasonerSetup::Rule,
                llm_budget_s: 60.0,
                dt_safe: None,
                sync: SyncMode::Lockstep,
                realtime_factor: 1.0,
                node_args: Vec::new(),
                bridge_args: Vec::new(),
                run_dir: Some(out_dir.clone()),
                env: Vec::new(),
            },
            out_dir: out_dir.clone(),
            episode_timeout: Duration::from_secs(20),
            domain_base: 230,
            jobs: 1,
            retries: 2,
            recorder: None,
            gif: Vec::new(),
            limits: Limits::default(),
        };
        let episode = EpisodeSpec {
            method: Method::Idm,
            vehicles: 2,
            seed: 0,
        };
        let r = run_episode(&opts, &episode, 230);
        let failure = r.failure.as_deref().expect("it never ran");
        assert!(failure.contains("wrote no summary"), "{failure}");
        assert_eq!(r.earlier_failures.len(), 2, "{:?}", r.earlier_failures);
        assert!(!r.safe());
        std::fs::remove_dir_all(&out_dir).unwrap();
    }
}
