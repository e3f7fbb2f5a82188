#!/usr/bin/env bash
# The main job. Until the experiment lands: group division of the example scene.
set -euo pipefail
cd "$(dirname "$0")/.."
./target/release/v2x group --input examples/scene_8.json
