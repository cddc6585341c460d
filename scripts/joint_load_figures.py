"""The joint figures of issue 18 (peak / RMS joint speed, peak torque, mean power) for each target
controller on the target benchmark, under the configuration in effect ($ROBOFISH_CONFIG or config/):

    PYTHONPATH=. python scripts/joint_load_figures.py --out /tmp/joints-on.json
    cp -r config /tmp/cfg-envelope-off   # and set fish.yaml joint_actuator.envelope to 0
    ROBOFISH_CONFIG=/tmp/cfg-envelope-off PYTHONPATH=. python scripts/joint_load_figures.py --out /tmp/joints-off.json

The same runs as ``robofish evaluate --protocol target --seed 0 --policy P`` (one process, so numba
compiles once), plus the retuned PID of reports/results.json and an open-loop straight swim.
"""

import argparse
import json
import math
from pathlib import Path

import numpy as np

from robofish_ros.control.pid import PIDCPGPolicy, PIDConfig
from robofish_ros.core import config as _config
from robofish_ros.core import layout as L
from robofish_ros.core.joint_meter import JOINT_STATS_DIM
from robofish_ros.core.sim import FishModel
from robofish_ros.evaluation import metrics, protocols, runner
from robofish_ros.evaluation.evaluate import evaluate

CONTROLLERS = [("TD3-CPG", "builtin:td3-target"), ("DDPG-CPG", "builtin:ddpg-target"), ("PPO-CPG", "builtin:ppo-target"),
               ("PID-CPG", "pid"), ("TD3 (no CPG)", "builtin:td3nocpg-target")]


def straight_swim(cfg, seconds=20.0, settle=10.0):
    """Open loop, lambda = 0, kappa = 1 (the calibration swim): joint figures over the last
    ``seconds - settle`` s, the largest servo lag and the beat frequency."""
    model = FishModel.from_config(cfg)
    S, T = model.initial_state(1), np.zeros(1)
    INP, CP = model.inputs(1), np.zeros((1, L.CURRENT_DIM))
    model.advance(S, T, INP, CP, int(round(settle / model.dt)))
    J = np.zeros((1, JOINT_STATS_DIM))
    lag = 0.0
    for _ in range(int(round((seconds - settle) / 0.1))):
        model.advance_measured(S, T, INP, CP, int(round(0.1 / model.dt)), J)
        lag = max(lag, float(np.abs(S[0, [L.SERVO1, L.SERVO2]]).max()))
    out = metrics.joint_figures(J[0])
    out.update(max_servo_lag_deg=math.degrees(lag), f_hat_hz=float(model.beat_frequency(S)[0]),
               speed_mps=float(math.hypot(S[0, L.U], S[0, L.V])))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--episodes", type=int, default=None)
    a = ap.parse_args()
    cfg = _config.default()
    res = {"config": str(_config.config_dir()), "envelope": cfg["fish.joint_actuator.envelope"],
           "straight_swim": straight_swim(cfg), "target_seed0": {}}
    for name, spec in CONTROLLERS:
        _, s = evaluate("target", spec, a.episodes, 0, cfg=cfg)
        res["target_seed0"][name] = s
        print(name, json.dumps({k: s[k] for k in ("success_rate", "arrival_time_mean_s")}), flush=True)
    tuned = json.loads(Path("reports/results.json").read_text())["tuned_pid"]
    pol = PIDCPGPolicy(cfg, PIDConfig(kp=tuned["kp"], ki=tuned["ki"], kd=tuned["kd"]), name="PID-CPG retuned")
    pr = protocols.build("target", 0, cfg)
    if a.episodes:
        pr = pr.head(a.episodes)
    res["target_seed0"]["PID-CPG (retuned)"] = runner.summarize(runner.run(pol, pr, cfg), cfg)
    Path(a.out).write_text(json.dumps(res, indent=1, default=float))
    print("wrote", a.out)


if __name__ == "__main__":
    main()
