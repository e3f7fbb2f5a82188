#!/usr/bin/env bash
# Interim setup: builds the Rust workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --workspace
