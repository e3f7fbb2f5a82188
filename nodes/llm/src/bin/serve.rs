//! `v2x-llm-serve`: an OpenAI-compatible server over the embedded model, the same as
//! `v2x llm-serve` (see `docs/LLM.md`).

use std::process::ExitCode;

use clap::Parser;
use v2x_llm::server::ServeArgs;

/// Serve the embedded GGUF model on /v1/chat/completions and /v1/models.
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    serve: ServeArgs,
}

fn main() -> ExitCode {
    match Cli::parse().serve.run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("v2x-llm-serve: {e}");
            ExitCode::FAILURE
        }
    }
}
