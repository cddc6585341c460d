"""PID-CPG baseline: a heading-error PID driving the turning bias lambda (paper 3.1).

lambda_cmd = Kp e + Ki integral(e) dt + Kd de/dt, e = heading error (rad), de/dt = -r (the target
bearing changes slowly next to the body's yaw rate, and -r avoids differentiating the wrapped
error); the action handed to the environment is lambda_cmd / lambda_max (eq. 26 then clips and
rate-limits it). Batched: one controller state per fish.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core import config as _config


@dataclass
class PIDConfig:
    kp: float = 1.65  # paper 3.1, grid search
    ki: float = 0.07
    kd: float = 0.25
    integral_limit: float = 3.0  # rad s, anti-windup clamp


#: ``robofish tune-pid``'s grid; the paper's gains (PIDConfig's defaults) are on it, so their rank shows
DEFAULT_GRID = {"kp": (0.5, 1.0, 1.65, 2.5, 4.0), "ki": (0.0, 0.07, 0.2), "kd": (0.0, 0.25, 0.5, 1.0, 2.0)}


@dataclass
class PIDPolicy:
    lam_max: float
    dt: float
    cfg: PIDConfig = field(default_factory=PIDConfig)
    n: int = 1

    def __post_init__(self):
        self.integral = np.zeros(self.n)

    def reset(self, idx=None):
        if idx is None:
            self.integral[:] = 0.0
        else:
            self.integral[idx] = 0.0

    def act(self, heading_error: np.ndarray, yaw_rate: np.ndarray) -> np.ndarray:
        c = self.cfg
        self.integral = np.clip(self.integral + heading_error * self.dt, -c.integral_limit, c.integral_limit)
        lam = c.kp * heading_error + c.ki * self.integral - c.kd * yaw_rate
        return np.clip(lam / self.lam_max, -1.0, 1.0)[:, None]


class PIDCPGPolicy:
    """PID-CPG baseline (paper 3.1) behind the policy interface: heading error -> lambda, for target reaching.

    Reads ``info["heading_error"]`` (rad) and ``info["r"]`` (yaw rate, rad/s), not the observation,
    so ``obs_dim`` is None.
    """

    task = "target"
    direct = False
    frequency = False
    act_dim = 1
    obs_dim = None

    def __init__(self, cfg: _config.Config | None = None, pid_cfg: PIDConfig | None = None, name: str = "pid"):
        c = cfg if cfg is not None else _config.default()
        self.lam_max = c.num("tasks.modulation.lambda_max_target")
        self.dt = c.num("tasks.control.period")
        self.pid_cfg = pid_cfg or PIDConfig()
        self.name = name
        self.reset(1)

    def reset(self, n: int) -> None:
        self.pid = PIDPolicy(self.lam_max, self.dt, self.pid_cfg, n)

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        return self.pid.act(np.asarray(info["heading_error"]), np.asarray(info["r"]))
