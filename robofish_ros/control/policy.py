"""The policy interface, and the trained actor as a float32 numpy MLP.

A policy maps a batch of observations (and the task's info dict, which the PID baseline reads
for its heading error) to a batch of actions in [-1, 1]::

    policy.reset(n)                       # n fish, fresh controller state
    actions = policy.act(obs, info)       # obs (n, obs_dim) float32 -> (n, act_dim) float64

Attributes: ``name``, ``task`` (the task it was trained for, or None: any), ``direct`` (joint
commands instead of CPG modulation), ``act_dim``, ``obs_dim`` (None: reads only ``info``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    name: str
    task: str | None
    direct: bool
    act_dim: int
    obs_dim: int | None

    def reset(self, n: int) -> None: ...

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray: ...


class NetPolicy:
    """A trained actor (TD3, DDPG, PPO), acting deterministically.

    The actor runs as a float32 numpy MLP, one fish at a time: a batched matmul rounds
    differently for different batch sizes (1 ulp, then chaos over 300 steps), and an episode must
    get the same actions whether it runs alone, in a batch of 100, or in the ROS policy node.

    ``layers``: the (W, b) pairs of the actor's Linear layers, W of shape (out, in), ReLU between
    them; ``squash``: tanh on the output (TD3, DDPG) or not (PPO); the output is clipped to [-1, 1].
    """

    def __init__(self, layers, squash: bool, name: str = "net", task: str | None = None, direct: bool = False,
                 meta: dict | None = None):
        self.layers = [(np.ascontiguousarray(W, np.float32), np.ascontiguousarray(b, np.float32)) for W, b in layers]
        if not self.layers:
            raise ValueError("NetPolicy needs at least one layer")
        self.squash = bool(squash)
        self.name, self.task, self.direct = name, task, bool(direct)
        self.obs_dim = int(self.layers[0][0].shape[1])
        self.act_dim = int(self.layers[-1][0].shape[0])
        self.meta = dict(meta or {})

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
