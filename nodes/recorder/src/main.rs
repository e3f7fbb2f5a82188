//! `recorder`: records the v2x graph into a rosbag2 bag directory (MCAP storage).
//!
//! `recorder --output runs/bag` records every topic of the graph (the v2x topics,
//! `/clock`, `/rosout`); `--topic NAME` (repeatable) records a subset. SIGINT/SIGTERM
//! finish the bag cleanly. The domain is `ROS_DOMAIN_ID`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Context as _};
use clap::Parser;
use v2x_recorder::record::{graph_topics, record, RecordTopic};
use v2x_recorder::{ChunkCompression, WriterOptions};

/// Records v2x topics into a rosbag2-compatible MCAP bag.
#[derive(Debug, Parser)]
#[command(name = "recorder")]
struct Args {
    /// The bag directory to create (it must not exist): DIR/metadata.yaml + DIR/DIR_0.mcap.
    #[arg(long, short)]
    output: PathBuf,
    /// Record only this topic (repeatable); default: every topic of the graph.
    #[arg(long = "topic", value_name = "NAME")]
    topics: Vec<String>,
    /// Leave this topic out (repeatable).
    #[arg(long = "exclude", value_name = "NAME")]
    exclude: Vec<String>,
    /// Chunk compression.
    #[arg(long, value_enum, default_value_t = ChunkCompression::Zstd)]
    compression: ChunkCompression,
    /// Uncompressed chunk size at which a chunk is closed, bytes.
    #[arg(long, default_value_t = 1024 * 1024)]
    chunk_size: u64,
    /// Close the open chunk at least this often, seconds (0: only when full): what a
    /// crash can lose.
    #[arg(long, default_value_t = 1.0)]
    flush_interval: f64,
    /// Print the topics that would be recorded (JSON lines: name, type, QoS) and exit.
    #[arg(long)]
    list: bool,
}

fn select(args: &Args) -> anyhow::Result<Vec<RecordTopic>> {
    let all = graph_topics();
    for name in args.topics.iter().chain(&args.exclude) {
        if !all.iter().any(|t| &t.name == name) {
            let known: Vec<&str> = all.iter().map(|t| t.name.as_str()).collect();
            bail!(
                "unknown topic {name:?}; the graph's topics are: {}",
                known.join(", ")
            );
        }
    }
    let chosen: Vec<RecordTopic> = all
        .into_iter()
        .filter(|t| args.topics.is_empty() || args.topics.contains(&t.name))
        .filter(|t| !args.exclude.contains(&t.name))
        .collect();
    if chosen.is_empty() {
        bail!("no topic left to record");
    }
    Ok(chosen)
}

fn run(args: Args) -> anyhow::Result<()> {
    let topics = select(&args)?;
    if args.list {
        for t in &topics {
            let qos = v2x_recorder::OfferedQos::from(&t.qos);
            let depth = match qos.history {
                v2x_recorder::HistoryPolicy::KeepLast(d) => Some(d),
                _ => None,
            };
            let line = serde_json::json!({
                "name": t.name,
                "type": t.message_type.type_name,
                "reliable": qos.reliable,
                "transient_local": qos.transient_local,
                "depth": depth,
            });
            println!("{line}");
        }
        return Ok(());
    }
    if !(args.flush_interval.is_finite() && args.flush_interval >= 0.0) {
        bail!(
            "--flush-interval must be a number of seconds >= 0, not {}",
            args.flush_interval
        );
    }
    let flush = (args.flush_interval > 0.0).then(|| Duration::from_secs_f64(args.flush_interval));
    let options = WriterOptions::new()
        .compression(args.compression)
        .chunk_size(args.chunk_size)
        .flush_interval(flush);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(async move {
        let shutdown = v2x_ros::Shutdown::on_signals()?;
        let context = v2x_ros::context_from_env()?;
        let stop = async move {
            let reason = shutdown.wait().await;
            log::info!("recorder: {reason:?}, finishing the bag");
        };
        let summary = record(&context, args.output.clone(), topics, options, stop).await?;
        if summary.receive_errors > 0 {
            log::warn!(
                "recorder: {} samples could not be received",
                summary.receive_errors
            );
        }
        Ok(())
    })
}

fn main() -> ExitCode {
    v2x_ros::init_stderr_logging();
    let args = Args::parse();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("recorder: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
