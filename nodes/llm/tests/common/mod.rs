//! Shared by the tests that run the embedded model.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The model file, or `None` (with the reason on stderr) when the model tests cannot run
/// here: the file is absent, or this is an unoptimised build, where candle is far too slow
/// (run them with `cargo test --release`, or set `V2X_LLM_MODEL_TESTS=1` to force them).
pub fn model_for_tests() -> Option<PathBuf> {
    let path = v2x_llm::embedded::default_model_path();
    if !path.exists() {
        // In CI, setup.sh fetches the model: its absence is a failure, not a skip.
        assert!(
            std::env::var_os("CI").is_none(),
            "CI: model file {} is absent; setup.sh should have fetched it",
            path.display()
        );
        eprintln!(
            "SKIPPED: model file {} is absent; run launch_scripts/fetch_model.sh",
            path.display()
        );
        return None;
    }
    if cfg!(debug_assertions) && std::env::var_os("V2X_LLM_MODEL_TESTS").is_none() {
        eprintln!("SKIPPED: unoptimised build; run `cargo test --release -p v2x-llm` (or set V2X_LLM_MODEL_TESTS=1)");
        return None;
    }
    Some(path)
}

/// `v2x-llm-serve` as a child process, killed on drop.
#[allow(dead_code)] // not every test binary starts one
pub struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[allow(dead_code)]
/// Start `v2x-llm-serve` on a free port with the test model (`None`: skipped, see
/// [`model_for_tests`]); returns it and its base URL up to `/v1`.
pub async fn start_llm_serve() -> Option<(Server, String)> {
    let path = model_for_tests()?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let child = Command::new(env!("CARGO_BIN_EXE_v2x-llm-serve"))
        .args([
            "--addr",
            &format!("127.0.0.1:{port}"),
            "--threads",
            "1",
            "--model",
        ])
        .arg(&path)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut server = Server(child);
    let base = format!("http://127.0.0.1:{port}");
    // Ready when /health answers, which follows the model load: seconds when the machine
    // is idle, much longer when other builds share its cores. The bound only catches a
    // server that hangs; one that dies is reported at once.
    let start = Instant::now();
    while start.elapsed() < STARTUP_BOUND {
        if reqwest::get(format!("{base}/health"))
            .await
            .is_ok_and(|r| r.status().is_success())
        {
            return Some((server, format!("{base}/v1")));
        }
        if let Some(status) = server.0.try_wait().unwrap() {
            panic!("v2x-llm-serve exited before it was ready: {status}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    panic!("v2x-llm-serve did not answer /health on port {port} within {STARTUP_BOUND:?}");
}

/// Longest wait for `v2x-llm-serve` to load its model and answer.
#[allow(dead_code)]
const STARTUP_BOUND: Duration = Duration::from_secs(180);
