//! `v2x-llm-compat`: the compatibility suite ([`v2x_llm::compat`]) against one
//! OpenAI-compatible server: the reasoner's four request kinds on `--scenes` random
//! scenes, as `--reasoner openai` sends them (same `V2X_LLM_*` settings, and the same
//! per-call limit: `timeout x (retries + 1) + 10 s`, so a call fails here exactly when it
//! would fail in a node). Reports per kind
//! (calls, valid / invalid / failed replies, rule-breaking ones, latency, tokens) and the
//! structured-output form the backend negotiated. JSON on stdout (and in `--out`), one
//! summary line on stderr. `launch_scripts/llm_compat.sh` runs it against each server that
//! can run here; the results are in docs/LLM.md.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use serde_json::{json, Value};
use v2x_llm::compat::{kinds_report, run_suite};
use v2x_llm::http::JsonMode;
use v2x_llm::{HttpBackend, HttpConfig, LlmReasoner, Validation};

/// Send the four request kinds of the LLM reasoner to an OpenAI-compatible server.
#[derive(Parser)]
struct Args {
    /// Base URL up to and including /v1 (else $V2X_LLM_BASE_URL).
    #[arg(long)]
    url: Option<String>,
    /// Model name sent in requests (else $V2X_LLM_MODEL).
    #[arg(long)]
    model: Option<String>,
    /// Random scenes to negotiate.
    #[arg(long, default_value_t = 5)]
    scenes: usize,
    /// Limit of one HTTP attempt, seconds (else $V2X_LLM_TIMEOUT_S, else 60).
    #[arg(long)]
    timeout_s: Option<f64>,
    /// Extra attempts on timeouts and 5xx (else $V2X_LLM_RETRIES, else 2).
    #[arg(long)]
    retries: Option<u32>,
    /// Seed of the scenes.
    #[arg(long, default_value_t = 17)]
    seed: u64,
    /// Also write the report (JSON) here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write the transcript (JSON Lines) here.
    #[arg(long)]
    transcript: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("v2x-llm-compat: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    let lookup = |key: &str| match key {
        "V2X_LLM_BASE_URL" if args.url.is_some() => args.url.clone(),
        "V2X_LLM_MODEL" if args.model.is_some() => args.model.clone(),
        "V2X_LLM_TIMEOUT_S" if args.timeout_s.is_some() => args.timeout_s.map(|t| t.to_string()),
        "V2X_LLM_RETRIES" if args.retries.is_some() => args.retries.map(|r| r.to_string()),
        _ => std::env::var(key).ok().filter(|v| !v.is_empty()),
    };
    let config = HttpConfig::from_lookup(lookup)?;
    // Built as `--reasoner openai` builds it (templates, per-call limit); `http` talks to
    // the same server, so it shares the process-wide capability and tells the form.
    let reasoner = LlmReasoner::openai_with(config.clone())?;
    let http = HttpBackend::new(config.clone())?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let started = Instant::now();
    let suite = runtime.block_on(run_suite(&reasoner, args.scenes, args.seed))?;
    let wall = started.elapsed().as_secs_f64();
    let exchanges = reasoner.transcript().exchanges();
    if let Some(path) = &args.transcript {
        v2x_llm::transcript::write_jsonl(path, &exchanges)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let kinds = kinds_report(&exchanges, &suite);
    let total = |key: &str| -> u64 { kinds.values().map(|k| k[key].as_u64().unwrap_or(0)).sum() };
    let (calls, valid, failed) = (total("calls"), total("valid"), total("failed"));
    let invalid_examples: Vec<Value> = exchanges
        .iter()
        .filter_map(|e| match &e.validation {
            Validation::Invalid { reason } => {
                Some(json!({"decision": e.decision.as_str(), "reason": reason, "reply": e.reply}))
            }
            _ => None,
        })
        .take(5)
        .collect();
    let report = json!({
        "base_url": config.base_url,
        "model": config.model,
        "server_model": exchanges.iter().find_map(|e| (!e.model.is_empty()).then(|| e.model.clone())),
        "json_mode": match config.json_mode {
            JsonMode::Auto => "auto",
            JsonMode::Fixed(f) => f.name(),
        },
        "schema_form": http.schema_form().map(|f| f.name()),
        "timeout_s": config.timeout.as_secs_f64(),
        "retries": config.max_retries,
        "call_limit_s": config.call_limit().as_secs_f64(),
        "scenes": suite.scenes,
        "seed": args.seed,
        "calls": calls,
        "valid": valid,
        "failed": failed,
        "valid_rate": if calls > 0 { valid as f64 / calls as f64 } else { 0.0 },
        "wall_s": wall,
        "kinds": kinds,
        "invalid_examples": invalid_examples,
    });
    let text = serde_json::to_string_pretty(&report)?;
    println!("{text}");
    if let Some(path) = &args.out {
        std::fs::write(path, format!("{text}\n"))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    eprintln!(
        "v2x-llm-compat: {} ({}): form {}, {calls} calls, {valid} valid, {failed} failed, rule-breaking {:?}, {wall:.1} s",
        config.base_url,
        config.model,
        http.schema_form().map_or("undecided", |f| f.name()),
        suite.rule_breaking,
    );
    Ok(())
}
