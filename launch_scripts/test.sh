#!/usr/bin/env bash
# Interim test command: every Rust test.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace
