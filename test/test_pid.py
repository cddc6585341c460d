"""PID-CPG baseline on the target task (paper gains Kp 1.65, Ki 0.07, Kd 0.25)."""

import math

import numpy as np

from robofish_ros.core.scenarios import Scenario
from robofish_ros.core.tasks import BatchTask
from robofish_ros.control.pid import PIDPolicy


def fly(targets):
    task = BatchTask("target", len(targets))
    for i, (x, y) in enumerate(targets):
        task.reset_one(i, seed=i, scenario=Scenario(start=(0, 0, 0), target=(x, y)))
    pid = PIDPolicy(task.lam_max, task.control_period, n=len(targets))
    obs, _ = task.observe()
    done = np.zeros(len(targets), bool)
    success = np.zeros(len(targets), bool)
    first_lambda = None
    for _ in range(task.max_steps):
        a = pid.act(np.arctan2(obs[:, 6], obs[:, 5]), obs[:, 2] * task.scales.yaw_rate)
        obs, r, term, trunc, info = task.step(np.where(done[:, None], 0.0, a))
        if first_lambda is None:
            first_lambda = info["lambda"].copy()
        success |= info["success"] & ~done
        done |= term | trunc
        if done.all():
            break
    return success, first_lambda


def test_pid_turns_toward_and_reaches_targets():
    targets = [(5.0 * math.cos(a), 5.0 * math.sin(a)) for a in np.radians([0.0, 40.0, -40.0, 120.0, -120.0])]
    success, lam0 = fly(targets)
    assert success[:3].all()  # front targets; rear ones are often near misses (see the issue notes)
    assert lam0[1] > 0 and lam0[2] < 0 and lam0[3] > 0 and lam0[4] < 0  # left target -> lambda > 0
