//! `v2x experiment`: the paper's evaluation through the real node graph.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use v2x_core::kinematics::Limits;
use v2x_experiment::environment::{check_programs, RepoEnv};
use v2x_experiment::graph::{capabilities_path, EpisodeSpec, GraphConfig, ReasonerSetup};
use v2x_experiment::llm_server::LlmServer;
use v2x_experiment::report::{append_jsonl, write_report};
use v2x_experiment::runner::{run_all, RunOptions};
use v2x_experiment::Grid;
use v2x_graph::ReasonerKind;

use crate::graph::GraphOptions;

#[derive(Args, Debug)]
pub struct ExperimentArgs {
    /// Methods: ivd, ign, iign, fcfs, idm, optimal.
    #[arg(long, default_value = "ivd,ign,iign")]
    pub methods: String,
    /// Vehicle counts, e.g. 2,4,8.
    #[arg(long, default_value = "2,4,8")]
    pub vehicles: String,
    /// Seeds, e.g. 0-9.
    #[arg(long, default_value = "0-9")]
    pub seeds: String,
    /// replay: the output directory of the run to replay (its episodes' exchanges.jsonl).
    #[arg(long)]
    pub replay_from: Option<PathBuf>,
    /// embedded: inference threads of the model server.
    #[arg(long, default_value_t = 2)]
    pub llm_threads: usize,
    /// Output directory.
    #[arg(long, default_value = "runs/experiment")]
    pub out: PathBuf,
    /// Parallel episodes, each on its own ROS domain.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Further attempts at an episode that fails to run (a node that never came up, a
    /// timeout; a collision is an outcome, never retried). Earlier failures are reported.
    #[arg(long, default_value_t = 1)]
    pub retries: usize,
    /// First ROS domain id; job j uses domain_base + j.
    #[arg(long, default_value_t = 100)]
    pub domain_base: u16,
    /// Wall-clock limit of one episode (s); default 180, or 3600 with an LLM reasoner.
    #[arg(long)]
    pub episode_timeout: Option<f64>,
    /// Record every episode to a rosbag2 MCAP bag in its directory:
    /// `episodes/<method>_n<N>_s<seed>/bag_<method>_n<N>_s<seed>/`.
    #[arg(long)]
    pub record: bool,
    /// Render these episodes to GIF: `method:vehicles:seed`, comma separated.
    #[arg(long, default_value = "")]
    pub gif: String,
    #[command(flatten)]
    pub graph: GraphOptions,
}

fn parse_gif(spec: &str) -> anyhow::Result<Vec<EpisodeSpec>> {
    spec.split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            let parts: Vec<&str> = s.trim().split(':').collect();
            let [m, n, seed] = parts[..] else {
                anyhow::bail!("--gif wants method:vehicles:seed, got {s:?}")
            };
            Ok(EpisodeSpec {
                method: m.parse()?,
                vehicles: n.parse().context("--gif vehicles")?,
                seed: seed.parse().context("--gif seed")?,
            })
        })
        .collect()
}

/// The nodes' reasoner, and the model server this run keeps alive for them (embedded).
fn reasoner_setup(args: &ExperimentArgs) -> anyhow::Result<(ReasonerSetup, Option<LlmServer>)> {
    let g = &args.graph;
    g.check_reasoner_options()?;
    let only = |given: bool, option: &str, kind: ReasonerKind, name: &str| {
        anyhow::ensure!(
            !given || g.reasoner == kind,
            "{option} only applies to --reasoner {name}"
        );
        Ok(())
    };
    only(
        args.replay_from.is_some(),
        "--replay-from",
        ReasonerKind::Replay,
        "replay",
    )?;
    Ok(match g.reasoner {
        ReasonerKind::Rule => (ReasonerSetup::Rule, None),
        ReasonerKind::Openai => (
            ReasonerSetup::Server {
                url: g.llm_url.clone(),
                model: g.llm_model.clone(),
                ours: false,
            },
            None,
        ),
        ReasonerKind::Embedded => {
            let exe = std::env::current_exe()?;
            let server = LlmServer::start(&exe, args.llm_threads, &args.out)?;
            eprintln!(
                "embedded model served at {} (log: {})",
                server.url(),
                server.log().display()
            );
            (
                ReasonerSetup::Server {
                    url: Some(server.url()),
                    model: None,
                    ours: true,
                },
                Some(server),
            )
        }
        ReasonerKind::Replay => {
            let from = args
                .replay_from
                .clone()
                .context("--reasoner replay needs --replay-from DIR (an earlier run's --out)")?;
            anyhow::ensure!(
                from.join("episodes").is_dir(),
                "--replay-from {}: no episodes/ directory",
                from.display()
            );
            let same = from.canonicalize()? == args.out.canonicalize()?;
            anyhow::ensure!(
                !same,
                "--replay-from must differ from --out (the replay writes its own transcripts)"
            );
            (ReasonerSetup::Replay { from }, None)
        }
        other => anyhow::bail!("--reasoner {other:?} is not supported by the experiment"),
    })
}

pub fn run(args: &ExperimentArgs) -> anyhow::Result<()> {
    let grid = Grid::parse(&args.methods, &args.vehicles, &args.seeds)?;
    // Every child inherits what env.sh sets; no thread runs yet.
    RepoEnv::find()?.apply();
    let episode_timeout =
        args.episode_timeout
            .unwrap_or(if args.graph.reasoner == ReasonerKind::Rule {
                180.0
            } else {
                3600.0
            });
    anyhow::ensure!(
        episode_timeout.is_finite() && episode_timeout > 0.0,
        "--episode-timeout must be positive"
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let (reasoner, _server) = reasoner_setup(args)?;
    let graph = GraphConfig {
        run_dir: Some(args.out.clone()),
        ..args.graph.config(reasoner, Vec::new())?
    };
    let path = std::env::var_os("PATH").unwrap_or_default();
    for method in &grid.methods {
        let episode = EpisodeSpec {
            method: *method,
            vehicles: 1,
            seed: 0,
        };
        check_programs(&graph.processes(&episode, 0, None), &path)?;
    }
    // What an earlier run in this directory learnt of a server may no longer hold.
    let capabilities = capabilities_path(&args.out);
    if capabilities.exists() {
        std::fs::remove_file(&capabilities)
            .with_context(|| format!("removing {}", capabilities.display()))?;
    }
    let recorder = graph.bin_dir.join("recorder");
    if args.record {
        anyhow::ensure!(
            recorder.is_file(),
            "--record: no recorder executable at {}",
            recorder.display()
        );
    }
    let opts = RunOptions {
        graph,
        out_dir: args.out.clone(),
        episode_timeout: Duration::from_secs_f64(episode_timeout),
        domain_base: args.domain_base,
        jobs: args.jobs,
        retries: args.retries,
        recorder: args.record.then_some(recorder),
        gif: parse_gif(&args.gif)?,
        limits: Limits::default(),
    };
    let episodes: Vec<EpisodeSpec> = grid
        .episodes()
        .into_iter()
        .map(|(method, vehicles, seed)| EpisodeSpec {
            method,
            vehicles,
            seed,
        })
        .collect();
    let bar = ProgressBar::new(episodes.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} episodes, {msg}, {eta} left",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_message("0 failed");
    let live = args.out.join("episodes.jsonl");
    let mut live_file =
        std::fs::File::create(&live).with_context(|| format!("creating {}", live.display()))?;
    let mut failed = 0;
    let records = run_all(&opts, &episodes, |r| {
        if let Some(reason) = &r.failure {
            failed += 1;
            bar.println(format!(
                "failed: {} {} vehicles seed {}: {reason}",
                r.method, r.vehicles, r.seed
            ));
        }
        if bar.is_hidden() {
            eprintln!(
                "[{}/{}] {} n={} seed={} collision={} wall={:.1}s",
                bar.position() + 1,
                episodes.len(),
                r.method,
                r.vehicles,
                r.seed,
                r.collision,
                r.wall_s
            );
        }
        if let Err(e) = append_jsonl(&mut live_file, r) {
            bar.println(format!("warning: writing {}: {e}", live.display()));
        }
        bar.set_message(format!("{failed} failed"));
        bar.inc(1);
    });
    bar.finish();
    let files = write_report(&args.out, &grid.methods, &records)?;
    println!("{} episodes, {failed} failed. Report:", records.len());
    for f in files {
        println!("  {}", f.display());
    }
    anyhow::ensure!(
        records.is_empty() || failed < records.len(),
        "no episode could run (see the failures above and the logs in {})",
        args.out.join("episodes").display()
    );
    Ok(())
}
