#!/usr/bin/env python3
"""Fish-steps per CPU second of ``FishModel.advance``: one numba thread, CPU time, so that another
process on the machine moves the figure less than it moves a wall-clock one.

    NUMBA_NUM_THREADS=1 python scripts/sim_speed.py [--envs 1024] [--kappa K] [--envelope E] [--calls 30]

Only the model's API that every commit since the actuator's work has kept (``FishModel.from_config``,
``initial_state``, ``inputs``, ``advance``), so ``scripts/bisect_sim.sh`` can run this one file on
older commits. Prints one number.
"""
import argparse
import time

import numpy as np

from robofish_ros.core import config, layout
from robofish_ros.core.sim import FishModel

ap = argparse.ArgumentParser()
ap.add_argument("--envs", type=int, default=1024)
ap.add_argument("--kappa", type=float, default=None, help="every fish's CPG frequency factor (default: drawn in 0.6-1.4)")
ap.add_argument("--envelope", type=int, default=None, help="fish.joint_actuator.envelope (default: the config's)")
ap.add_argument("--calls", type=int, default=30, help="advance calls of 10 steps, after one to compile")
a = ap.parse_args()
cfg = config.default() if a.envelope is None else config.default().override("fish.joint_actuator.envelope", a.envelope)
m = FishModel.from_config(cfg)
rng = np.random.default_rng(0)
S = m.initial_state(a.envs, psi=0.0)
T = np.zeros(a.envs)
lam = rng.uniform(-3, 3, a.envs)
kap = rng.uniform(0.6, 1.4, a.envs) if a.kappa is None else np.full(a.envs, a.kappa)
INP = m.inputs(a.envs, lam=lam, kappa=kap)
CP = np.zeros((a.envs, layout.CURRENT_DIM))
m.advance(S, T, INP, CP, 10)
t0 = time.process_time()
for _ in range(a.calls):
    m.advance(S, T, INP, CP, 10)
print(f"{a.envs * 10 * a.calls / (time.process_time() - t0):.0f}")
