#!/usr/bin/env bash
# LLM server compatibility suite: the reasoner's four request kinds (v2x-llm-compat) and one
# I&IGN episode (v2x experiment --reasoner openai) against each OpenAI-compatible server that
# can run here, on the embedded GGUF (SmolLM2-135M-Instruct):
#   - llama-cpp-python's server (`python -m llama_cpp.server`), from PyPI;
#   - `v2x llm-serve` (this repository).
# Results go to OUT (default runs/llm_compat): one JSON report per server and request suite,
# the experiments' outputs, the servers' logs, and summary.md (the table of docs/LLM.md).
#
# Not in CI: llama-cpp-python builds llama.cpp from source at install (~10 min on 2 cores).
# Install it once, outside the repository's .venv, e.g.
#   python3.12 -m venv /opt/llamacpp-venv
#   CMAKE_ARGS="-DGGML_NATIVE=OFF -DGGML_AVX2=ON -DGGML_FMA=ON -DGGML_F16C=ON" \
#     /opt/llamacpp-venv/bin/pip install "llama-cpp-python[server]==0.3.36"
# and point LLAMA_CPP_PYTHON at that interpreter. Run setup.sh first (release binaries,
# the model). The episodes start DDS participants: run this script in a network namespace
# of its own if other DDS users share the machine (the servers listen on 127.0.0.1).
#
# Usage: launch_scripts/llm_compat.sh [--only llama-cpp-python|llm-serve] [--scenes N]
#                                      [--seed N] [--no-episode] [--out DIR]
#   --seed  the episode's seed (default 0); the request suite's scenes use seed 17
# Environment: LLAMA_CPP_PYTHON (interpreter with llama_cpp[server]; default
# /work/tools/llamacpp-venv/bin/python), V2X_COMPAT_PORT (first port, default 18555),
# V2X_LLM_MODEL_PATH (the GGUF), V2X_LLM_TIMEOUT_S / V2X_LLM_RETRIES (per attempt and
# retries, for the suite and the episode's nodes alike).
# Requests refused for their structured-output form are counted twice where possible: in
# the server's access log (chat requests answered 4xx/5xx; llama-cpp-python logs each
# request, v2x llm-serve none) and, for the episode, in the nodes' logs (each refusal is
# one "refused `FORM`" warning of the node that sent it).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
only=""
scenes=5
seed=0
episode=1
out="$ROOT/runs/llm_compat"
while [[ $# -gt 0 ]]; do
  case "$1" in
    --only) only="$2"; shift 2 ;;
    --scenes) scenes="$2"; shift 2 ;;
    --seed) seed="$2"; shift 2 ;;
    --no-episode) episode=0; shift ;;
    --out) out="$2"; shift 2 ;;
    -h | --help) sed -n '2,29p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "llm_compat.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done

# shellcheck source=launch_scripts/env.sh
source "$ROOT/launch_scripts/env.sh"
bin="$ROOT/target/release"
model="${V2X_LLM_MODEL_PATH:-$ROOT/.cache/models/SmolLM2-135M-Instruct.Q4_1.gguf}"
py_llama="${LLAMA_CPP_PYTHON:-/work/tools/llamacpp-venv/bin/python}"
port="${V2X_COMPAT_PORT:-18555}"
for f in "$bin/v2x" "$bin/v2x-llm-compat" "$bin/v2x-llm-serve" "$model"; do
  [[ -e "$f" ]] || { echo "llm_compat.sh: $f is missing; run launch_scripts/setup.sh" >&2; exit 1; }
done
mkdir -p "$out"

server_pid=""
stop_server() {
  if [[ -n "$server_pid" ]]; then
    kill "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
    server_pid=""
  fi
}
trap stop_server EXIT

# wait_for URL LOG: until URL answers (60 s), else fail with the log's tail.
wait_for() {
  for _ in $(seq 1 600); do
    if curl -sf "$1" >/dev/null; then return 0; fi
    if ! kill -0 "$server_pid" 2>/dev/null; then break; fi
    sleep 0.1
  done
  echo "llm_compat.sh: server did not come up at $1; log:" >&2
  tail -20 "$2" >&2
  exit 1
}

# refused LOG FROM: chat requests the access log LOG shows answered 4xx/5xx after line FROM.
refused() {
  tail -n +"$(($2 + 1))" "$1" | grep -cE 'POST /v1/chat/completions[^"]*" [45][0-9][0-9]' || true
}

# suite NAME URL MODEL VERSION LOG: the request suite and (unless --no-episode) one episode.
suite() {
  local name="$1" url="$2" model_name="$3" version="$4" log="$5" mark
  echo "[compat] $name ($version): $scenes scenes of the four request kinds"
  # The suite's own capability file; the episode gets its run's (v2x experiment sets it).
  export V2X_LLM_CAPABILITIES="$out/$name.capabilities.json"
  rm -f "$V2X_LLM_CAPABILITIES"
  mark=$(wc -l < "$log")
  "$bin/v2x-llm-compat" --url "$url" --model "$model_name" --scenes "$scenes" \
    --out "$out/$name.requests.json" --transcript "$out/$name.requests.jsonl" > /dev/null
  refused "$log" "$mark" > "$out/$name.requests.refused"
  if [[ $episode -eq 1 ]]; then
    echo "[compat] $name: one I&IGN episode, 4 vehicles, seed $seed"
    rm -rf "$out/$name.episode"
    mark=$(wc -l < "$log")
    "$bin/v2x" experiment --reasoner openai --llm-url "$url" --llm-model "$model_name" \
      --methods iign --vehicles 4 --seeds "$seed" --jobs 1 --out "$out/$name.episode" \
      > "$out/$name.episode.log" 2>&1 || { tail -20 "$out/$name.episode.log" >&2; exit 1; }
    refused "$log" "$mark" > "$out/$name.episode.refused"
    cat "$out/$name.episode"/episodes/*/logs/*.log | grep -c 'refused `' \
      > "$out/$name.episode.node-refusals" || true
  fi
  python3 - "$out" "$name" "$version" <<'EOF' >> "$out/summary.rows"
import json, sys, pathlib
out, name, version = pathlib.Path(sys.argv[1]), sys.argv[2], sys.argv[3]
r = json.loads((out / f"{name}.requests.json").read_text())
def learnt(path):
    return json.loads(path.read_text()) if path.exists() else {}
def refused_forms(path):
    return sorted({f for v in learnt(path).values() for f in v.get("rejected", [])})
def count(path):
    return int(path.read_text().strip() or 0) if path.exists() else 0
refused = refused_forms(out / f"{name}.capabilities.json")
k = r["kinds"]
lat = " / ".join(f"{k[d]['latency_mean_s']:.2f}" for d in ("viewpoint", "classify", "resolve", "global_order"))
tok = " / ".join(f"{k[d]['prompt_tokens_mean']:.0f}+{k[d]['completion_tokens_mean']:.0f}" for d in ("viewpoint", "classify", "resolve", "global_order"))
rules = sum(v["rule_breaking"] for v in k.values())
row = [name, version, f"`{r['schema_form']}`" + (f" (refused: {', '.join(refused)})" if refused else "")
       + f"; requests refused (server log): suite {count(out / f'{name}.requests.refused')}",
       f"{r['calls']}", f"{r['failed']}", f"{r['valid']}/{r['calls']} = {100 * r['valid_rate']:.1f}%",
       f"{rules}", lat, tok]
ep = out / f"{name}.episode" / "episodes.jsonl"
if ep.exists():
    row[2] += (f", episode {count(out / f'{name}.episode.refused')}"
               f" (nodes' logs: {count(out / f'{name}.episode.node-refusals')})")
    ep_caps = learnt(out / f"{name}.episode" / "llm-capabilities.json")
    row[2] += " (run file: " + ", ".join(f"{v.get('accepted')}" for v in ep_caps.values()) + ")"
    e = json.loads(ep.read_text().splitlines()[-1])
    llm = e.get("llm") or {}
    pet = e.get("min_pet")
    row += [f"{llm.get('calls', 0)} calls, {llm.get('valid', 0)} valid, {llm.get('invalid', 0)} invalid, {llm.get('failed', 0)} failed",
            ("FAILED: " + e["failure"]) if e.get("failure") else
            f"collision {'yes' if e['collision'] else 'no'}, min PET {'-' if pet is None else f'{pet:.2f} s'}, fallbacks {e['fallbacks']}"]
else:
    row += ["-", "-"]
print("| " + " | ".join(str(c) for c in row) + " |")
EOF
}

rm -f "$out/summary.rows"
if [[ -z "$only" || "$only" == "llama-cpp-python" ]]; then
  [[ -x "$py_llama" ]] || { echo "llm_compat.sh: $py_llama not found; set LLAMA_CPP_PYTHON (see the header)" >&2; exit 1; }
  version="llama-cpp-python $("$py_llama" -c 'import llama_cpp; print(llama_cpp.__version__)')"
  "$py_llama" -m llama_cpp.server --model "$model" --model_alias smollm2 \
    --host 127.0.0.1 --port "$port" --n_ctx 4096 --n_threads 1 --n_threads_batch 1 \
    > "$out/llama-cpp-python.log" 2>&1 &
  server_pid=$!
  wait_for "http://127.0.0.1:$port/v1/models" "$out/llama-cpp-python.log"
  suite llama-cpp-python "http://127.0.0.1:$port/v1" smollm2 "$version" "$out/llama-cpp-python.log"
  stop_server
fi
if [[ -z "$only" || "$only" == "llm-serve" ]]; then
  p=$((port + 1))
  version="v2x llm-serve $("$bin/v2x" --version | awk '{print $2}')"
  "$bin/v2x-llm-serve" --addr "127.0.0.1:$p" --threads 1 --model "$model" \
    > "$out/llm-serve.log" 2>&1 &
  server_pid=$!
  wait_for "http://127.0.0.1:$p/health" "$out/llm-serve.log"
  suite llm-serve "http://127.0.0.1:$p/v1" smollm2-135m-instruct "$version" "$out/llm-serve.log"
  stop_server
fi

{
  echo "| server | version | negotiated form | calls | failed | valid | rule-breaking | latency s (vp / cls / res / glob) | tokens prompt+gen (vp / cls / res / glob) | I&IGN episode LLM | episode safety |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|"
  cat "$out/summary.rows"
} > "$out/summary.md"
cat "$out/summary.md"
