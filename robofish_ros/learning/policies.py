"""Policies behind one interface, and where to find them (``builtin:NAME`` or a file path).

A policy maps a batch of observations (and the task's info dict, which the PID baseline reads
for its heading error) to a batch of actions in [-1, 1]::

    policy.reset(n); actions = policy.act(obs, info)

Shipped files live in ``robofish_ros/policies/`` as ``NAME.pt`` + ``NAME.pt.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core import config as _config

POLICY_DIR = Path(__file__).resolve().parents[1] / "policies"
BUILTINS = ("td3-target", "td3-obstacle", "td3-station", "ddpg-target", "ppo-target", "td3nocpg-target", "pid")


class NetPolicy:
    """A trained actor (TD3, DDPG, PPO), acting deterministically.

    The actor runs as a float32 numpy MLP, one fish at a time: a batched matmul rounds
    differently for different batch sizes (1 ulp, then chaos over 300 steps), and an episode must
    get the same actions whether it runs alone, in a batch of 100, or in the ROS policy node.
    """

    def __init__(self, agent, name: str = ""):
        self.agent = agent
        self.name = name or agent.meta.get("name", "net")
        self.task = agent.meta.get("task")
        self.direct = bool(agent.meta.get("direct", False))
        self.act_dim = agent.act_dim
        self.obs_dim = agent.obs_dim
        self.layers = [(m.weight.detach().cpu().numpy().astype(np.float32),
                        m.bias.detach().cpu().numpy().astype(np.float32))
                       for m in agent.actor if hasattr(m, "weight")]
        self.squash = type(list(agent.actor)[-1]).__name__ == "Tanh"

    def reset(self, n: int) -> None:
        pass

    def forward_one(self, o: np.ndarray) -> np.ndarray:
        h = np.asarray(o, np.float32)
        for k, (W, b) in enumerate(self.layers):
            h = W @ h + b
            if k < len(self.layers) - 1:
                h = np.maximum(h, 0.0)
        return np.clip(np.tanh(h) if self.squash else h, -1.0, 1.0)

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        obs = np.asarray(obs, np.float32).reshape(-1, self.obs_dim)
        return np.stack([self.forward_one(o) for o in obs]).astype(np.float64)


class PIDCPGPolicy:
    """PID-CPG baseline (paper 3.1): heading error -> lambda, for target reaching."""

    task = "target"
    direct = False
    act_dim = 1
    obs_dim = None

    def __init__(self, cfg: _config.Config | None = None, pid_cfg=None, name: str = "pid"):
        from .pid import PIDConfig
        c = cfg if cfg is not None else _config.default()
        self.lam_max = c.num("tasks.modulation.lambda_max_target", lo=1e-9)
        self.dt = c.num("tasks.control.period", lo=1e-9)
        self.pid_cfg = pid_cfg or PIDConfig()
        self.name = name
        self.reset(1)

    def reset(self, n: int) -> None:
        from .pid import PIDPolicy
        self.pid = PIDPolicy(self.lam_max, self.dt, self.pid_cfg, n)

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        return self.pid.act(np.asarray(info["heading_error"]), np.asarray(info["r"]))


def resolve_path(spec: str) -> Path:
    if spec.startswith("builtin:"):
        name = spec.split(":", 1)[1]
        if name not in BUILTINS:
            raise ValueError(f"unknown builtin policy {name!r}; choose one of {', '.join(BUILTINS)}")
        path = POLICY_DIR / f"{name}.pt"
        if not path.is_file():
            raise FileNotFoundError(f"builtin policy {name!r} is not shipped in this install ({path} missing)")
        return path
    return Path(spec)


def load(spec: str, task: str | None = None, cfg: _config.Config | None = None):
    """A policy from ``builtin:NAME``, ``pid``, or a saved file (its JSON sidecar says which algorithm)."""
    if spec in ("builtin:pid", "pid"):
        pol = PIDCPGPolicy(cfg)
    else:
        path = resolve_path(spec)
        side = Path(str(path) + ".json")
        if not path.is_file():
            raise FileNotFoundError(f"policy file {path} not found")
        if not side.is_file():
            raise FileNotFoundError(f"policy file {path} has no sidecar {side.name} (it says which algorithm and task)")
        try:
            algo = json.loads(side.read_text()).get("algo")
        except json.JSONDecodeError as e:
            raise ValueError(f"{side}: not valid JSON ({e})") from None
        if algo in ("td3", "ddpg"):
            from .td3 import TD3 as cls
        elif algo == "ppo":
            from .ppo import PPO as cls
        else:
            raise ValueError(f"{side}: unknown algo {algo!r} (expected td3, ddpg or ppo)")
        pol = NetPolicy(cls.load(path), name=spec.split(":", 1)[-1] if spec.startswith("builtin:") else path.stem)
    if task is not None and pol.task not in (None, task):
        raise ValueError(f"policy {spec} was trained for task {pol.task!r}, not {task!r}")
    return pol
