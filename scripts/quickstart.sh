#!/usr/bin/env bash
# The README's main job: set up .venv/ and run the embedded default through the ROS 2 node graph:
# the shipped TD3-CPG policy on the first 10 episodes of the target benchmark (Table 1), every node
# in its own process (lockstep, a fresh ROS_DOMAIN_ID, localhost discovery), recorded to rosbag2;
# one line per episode, the summary measured from the bag, a trajectory PNG. Flags go to
# scripts/run_stack.py (--help).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
exec .venv/bin/python scripts/run_stack.py "$@"
