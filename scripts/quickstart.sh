#!/usr/bin/env bash
# The README's main job: set up .venv/ and run the embedded default.
# For now (until the ROS node graph lands): a 20 s open-loop swim that prints its figures and
# writes out/swim.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
mkdir -p out
.venv/bin/robofish swim --duration 20 --bias 0 --freq-gain 1 --plot out/swim.png "$@"
