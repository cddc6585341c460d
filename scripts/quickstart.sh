#!/usr/bin/env bash
# The README's main job: set up .venv/ and run the embedded default.
# Until the ROS node graph lands: the shipped TD3-CPG policy on the first 10 episodes of the
# target benchmark (Table 1), one line per episode, the summary, and out/target.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
mkdir -p out
.venv/bin/robofish evaluate --protocol target --policy builtin:td3-target --episodes 10 --list \
  --plot out/target.png --out out/target "$@"
