#!/usr/bin/env bash
# Runs the project's tests: `cargo fmt --check`, `cargo clippy -D warnings`, `cargo test
# --workspace`, then the pytest suite in tests/
# (Python under .venv, ROS 2 on a private ROS_DOMAIN_ID chosen by tests/conftest.py).
# Run launch_scripts/setup.sh first; README's test command is
#   launch_scripts/setup.sh && launch_scripts/test.sh
#
# Usage: launch_scripts/test.sh [--rust-only | --python-only] [PYTEST_ARGS...]
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
run_rust=1
run_python=1
pytest_args=()
for arg in "$@"; do
  case "$arg" in
    --rust-only) run_python=0 ;;
    --python-only) run_rust=0 ;;
    -h | --help)
      sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'
      exit 0
      ;;
    *) pytest_args+=("$arg") ;;
  esac
done

# shellcheck source=launch_scripts/env.sh
source "$ROOT/launch_scripts/env.sh"
cd "$ROOT"
jobs="${CARGO_BUILD_JOBS:-2}"

if [[ $run_rust -eq 1 ]]; then
  echo "[test] cargo fmt --all --check"
  cargo fmt --all --check
  echo "[test] cargo clippy --workspace --all-targets --release -- -D warnings"
  cargo clippy --workspace --all-targets --release -j "$jobs" -- -D warnings
  # Release: shares every artifact with setup.sh's release build (one build, not two).
  echo "[test] cargo test --release --workspace"
  cargo test --release --workspace -j "$jobs"
fi

if [[ $run_python -eq 1 ]]; then
  # The pytest suite drives the release executables (a no-op after setup.sh).
  echo "[test] cargo build --release --workspace --bins"
  cargo build --release --workspace --bins -j "$jobs"
  echo "[test] pytest tests/"
  V2X_BIN_DIR="$ROOT/target/release" python -m pytest tests -q -p no:cacheprovider --durations=15 ${pytest_args[@]+"${pytest_args[@]}"}
fi
