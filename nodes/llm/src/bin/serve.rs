//! `v2x-llm-serve`: an OpenAI-compatible server over the embedded model (see `docs/LLM.md`).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;
use clap::Parser;
use v2x_llm::embedded::{default_model_path, EmbeddedBackend};
use v2x_llm::server::{self, DEFAULT_ADDR};

/// Serve the embedded GGUF model on /v1/chat/completions and /v1/models.
#[derive(Parser)]
struct Args {
    /// Address to listen on.
    #[arg(long, default_value = DEFAULT_ADDR)]
    addr: SocketAddr,
    /// GGUF model file (default: $V2X_LLM_MODEL_PATH or .cache/models/).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Inference threads (default: $CANDLE_NUM_THREADS, else 1).
    #[arg(long)]
    threads: Option<usize>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    v2x_llm::embedded::set_threads_before_start(args.threads);
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("v2x-llm-serve: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(run(args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("v2x-llm-serve: {e:#}");
            ExitCode::FAILURE
        }
    }
}

async fn run(args: Args) -> anyhow::Result<()> {
    let path = args.model.unwrap_or_else(default_model_path);
    let backend = EmbeddedBackend::load(&path).with_context(|| format!("loading {}", path.display()))?;
    eprintln!("v2x-llm-serve: {} loaded from {}; listening on http://{}/v1", v2x_llm::ChatBackend::model(&backend), path.display(), args.addr);
    server::serve(args.addr, Arc::new(backend)).await?;
    Ok(())
}
