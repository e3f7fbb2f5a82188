#!/usr/bin/env bash
# The main job: the paper's evaluation (IVD, IGN, I&IGN x 2/4/8 vehicles x seeds 0-9) over
# the real node graph on the deterministic reasoner. Run launch_scripts/setup.sh first.
# Arguments are passed to `v2x experiment` (e.g. --methods iign,idm --jobs 2 --record).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=launch_scripts/env.sh
source "$ROOT/launch_scripts/env.sh"
cd "$ROOT"
out="runs/experiment"
"$ROOT/target/release/v2x" experiment --out "$out" "$@"
echo "Report: $out/summary.md (tables), $out/fig4_safety_efficiency.png, $out/fig5_rounds.png;"
echo "per episode: $out/episodes.jsonl and $out/episodes/<method>_n<N>_s<seed>/ (logs, episode.json)."
