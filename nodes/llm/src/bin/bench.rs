//! `v2x-llm-bench`: speed of the embedded model on this machine, per decision.
//!
//! For each scenario (free text, and schema-constrained decisions of 2, 4 and 8
//! vehicles), runs the decision `--runs` times and prints prompt/prefill/decode figures.
//! The first run of a scenario is cold (its system prompt is not cached yet).
//! Results go to docs/BENCHMARKS.md ("Embedded LLM") with the command used.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use serde_json::{json, Value};
use v2x_llm::embedded::{default_model_path, EmbeddedModel, Generation, DEFAULT_MODEL_NAME};
use v2x_llm::{ChatMessage, ChatRequest, Grammar};

/// Measure tokens/s and latency per decision of the embedded model.
#[derive(Parser)]
struct Args {
    /// GGUF model file (default: $V2X_LLM_MODEL_PATH or .cache/models/).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Inference threads (default: $CANDLE_NUM_THREADS, else 1).
    #[arg(long)]
    threads: Option<usize>,
    /// Runs per scenario (the first is cold).
    #[arg(long, default_value_t = 3)]
    runs: usize,
}

struct Scenario {
    name: String,
    request: ChatRequest,
}

fn ids(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("veh{i}")).collect()
}

const SYSTEM: &str = "You are the roadside unit of a signal-free intersection. Vehicles approach from the \
south, west, north and east on one lane each and go straight, left or right. Decide the order in \
which vehicles pass the conflict area: earlier arrival passes first, leaders before their \
followers, and no vehicle may be left out. Reply with JSON only.";

fn order_request(n: usize) -> ChatRequest {
    let entries = ["south", "west", "north", "east"];
    let turns = ["straight", "left", "right"];
    let mut lines = String::new();
    for (i, id) in ids(n).iter().enumerate() {
        lines.push_str(&format!(
            "- {id}: from {} going {}, speed {:.1} m/s, {:.1} m to its first conflict point\n",
            entries[i % 4],
            turns[i % 3],
            6.0 + i as f64 * 0.7,
            18.0 + i as f64 * 6.5
        ));
    }
    let user = format!("Vehicles:\n{lines}Give the global pass order of all {n} vehicles.");
    let schema = json!({
        "type": "object",
        "properties": {"order": {"type": "array", "items": {"enum": ids(n)}, "minItems": n, "maxItems": n, "uniqueItems": true}},
        "required": ["order"],
        "additionalProperties": false
    });
    ChatRequest::new(vec![ChatMessage::system(SYSTEM), ChatMessage::user(user)])
        .with_schema("global_order", schema)
        .max_tokens(16 * n as u32 + 16)
}

fn viewpoint_request(n: usize) -> ChatRequest {
    let all = ids(n);
    let mut props = serde_json::Map::new();
    let mut pairs = String::new();
    for i in 0..n {
        for j in i + 1..n {
            let key = format!("{}|{}", all[i], all[j]);
            pairs.push_str(&format!("- {key}: paths cross {:.0} m ahead\n", 10.0 + (i + j) as f64 * 3.0));
            props.insert(key, json!({"enum": [all[i], all[j]]}));
        }
    }
    let keys: Vec<Value> = props.keys().cloned().map(Value::from).collect();
    let schema = json!({"type": "object", "properties": props, "required": keys, "additionalProperties": false});
    let user = format!("You are veh1. Conflicting pairs:\n{pairs}For each pair, name the vehicle that should pass first.");
    ChatRequest::new(vec![ChatMessage::system(SYSTEM), ChatMessage::user(user)])
        .with_schema("viewpoint", schema)
        .max_tokens(24 * (n * (n - 1) / 2) as u32 + 16)
}

fn scenarios() -> Vec<Scenario> {
    let free = ChatRequest::new(vec![ChatMessage::user("Describe a four-way intersection in two sentences.")]).max_tokens(64);
    let mut s = vec![Scenario { name: "free text, 64 tokens".into(), request: free }];
    for n in [2, 4, 8] {
        s.push(Scenario { name: format!("global order, {n} vehicles"), request: order_request(n) });
    }
    for n in [2, 4] {
        s.push(Scenario { name: format!("viewpoint, {n} vehicles"), request: viewpoint_request(n) });
    }
    s
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() -> ExitCode {
    let args = Args::parse();
    v2x_llm::embedded::set_threads_before_start(args.threads);
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("v2x-llm-bench: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    let path = args.model.unwrap_or_else(default_model_path);
    let t0 = Instant::now();
    let model = EmbeddedModel::load(&path, DEFAULT_MODEL_NAME).with_context(|| format!("loading {}", path.display()))?;
    let threads = std::env::var(v2x_llm::embedded::THREADS_ENV).unwrap_or_default();
    println!("model {} loaded in {:.2} s; {threads} inference thread(s)", path.display(), t0.elapsed().as_secs_f64());
    println!(
        "| scenario | run | prompt tok (cached) | prefill ms | prefill tok/s | gen tok | decode ms | decode tok/s | mask ms/tok | total ms | valid |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for sc in scenarios() {
        let grammar = sc.request.json_schema.as_ref().map(Grammar::from_schema).transpose()?;
        for run in 0..args.runs {
            let t = Instant::now();
            let g: Generation = model.generate_with(&sc.request, grammar.as_ref())?;
            let total = t.elapsed();
            let fresh = g.prompt_tokens - g.cached_tokens;
            let valid = match &grammar {
                Some(gr) => serde_json::from_str::<Value>(&g.text).map_err(|e| e.to_string()).and_then(|v| gr.validate(&v)).is_ok(),
                None => true,
            };
            let steps = g.completion_tokens.max(1) as f64;
            println!(
                "| {} | {} | {} ({}) | {:.0} | {:.0} | {} | {:.0} | {:.1} | {:.2} | {:.0} | {} |",
                sc.name,
                run + 1,
                g.prompt_tokens,
                g.cached_tokens,
                ms(g.prefill),
                fresh as f64 / g.prefill.as_secs_f64(),
                g.completion_tokens,
                ms(g.decode),
                g.completion_tokens as f64 / g.decode.as_secs_f64(),
                ms(g.masking) / steps,
                ms(total),
                if valid { "yes" } else { "NO" }
            );
            if run == 0 {
                eprintln!("  {}: {}", sc.name, g.text.replace('\n', " "));
            }
        }
    }
    Ok(())
}
