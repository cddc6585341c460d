#!/usr/bin/env python3
"""The lockstep graph's real-time factor for one run: ``EPISODES`` target episodes, the recorder on,
every node in one process (``--composed``) or a process each. Prints one number.

    python scripts/graph_speed.py [--episodes 10] [--composed]

Only the API that every commit since the composed mode has kept (``apps.graph_runs.run_once``), so
``scripts/bisect_graph.sh`` can run this one file on older commits.
"""
import argparse
import shutil
import tempfile
from pathlib import Path

from robofish_ros.apps.graph_runs import run_once

ap = argparse.ArgumentParser()
ap.add_argument("--episodes", type=int, default=10)
ap.add_argument("--composed", action="store_true")
a = ap.parse_args()
work = Path(tempfile.mkdtemp(prefix="robofish-graph-speed-"))
try:
    print(f"{run_once('target', a.episodes, 0.0, True, work, composed=a.composed)['real_time_factor']:.3f}")
finally:
    shutil.rmtree(work, ignore_errors=True)
