"""The policy interface, and the trained actor as a float32 numpy MLP.

A policy maps a batch of observations (and the task's info dict, which the PID baseline reads
for its heading error) to a batch of actions in [-1, 1]::

    policy.reset(n)                       # n fish, fresh controller state
    actions = policy.act(obs, info)       # obs (n, obs_dim) float32 -> (n, act_dim) float64

Attributes: ``name``, ``task`` (the task it was trained for, or None: any), ``direct`` (joint
commands instead of CPG modulation), ``frequency`` (a target or obstacle policy that also sets the
CPG's kappa, eq. 28: the ``td3-kappa`` learner), ``act_dim``, ``obs_dim`` (None: reads only ``info``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numba import njit


@runtime_checkable
class Policy(Protocol):
    name: str
    task: str | None
    direct: bool
    frequency: bool
    act_dim: int
    obs_dim: int | None

    def reset(self, n: int) -> None: ...

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray: ...


@njit(cache=True)
def _forward_rows(X, WTs, bs, squash):
    """The MLP on each row of X alone: float32, a fixed order of operations, no BLAS.

    ``WTs[k]`` is layer k's weight transposed, (in, out), so the inner loop runs over the output
    units: each unit sums its inputs in input order, and the loop vectorises across units without
    reassociating any sum (no fast-math, no fused multiply-add), so a row's result does not depend
    on the batch size, the SIMD width or the CPU.
    """
    n, last = X.shape[0], len(WTs) - 1
    out = np.empty((n, WTs[last].shape[1]), np.float64)
    for r in range(n):
        h = X[r].copy()
        for k in range(last + 1):
            WT = WTs[k]
            acc = bs[k].copy()
            for i in range(WT.shape[0]):
                hi = h[i]
                for j in range(WT.shape[1]):
                    acc[j] += WT[i, j] * hi
            if k < last:
                for j in range(acc.shape[0]):
                    if acc[j] < 0.0:
                        acc[j] = 0.0
            h = acc
        for j in range(out.shape[1]):  # out's own width: a wrong layer count cannot write past it
            v = np.tanh(h[j]) if squash else h[j]
            out[r, j] = min(max(v, np.float32(-1.0)), np.float32(1.0))
    return out


class NetPolicy:
    """A trained actor (TD3, DDPG, PPO), acting deterministically.

    The actor runs as a float32 MLP computed for one fish at a time (:func:`_forward_rows`): a
    BLAS matmul rounds differently for different batch sizes and CPUs (1 ulp, then chaos over 300
    steps), and an episode must get the same actions whether it runs alone, in a batch of 100, or
    in the ROS policy node.

    ``layers``: the (W, b) pairs of the actor's Linear layers, W of shape (out, in), ReLU between
    them; ``squash``: tanh on the output (TD3, DDPG) or not (PPO); the output is clipped to [-1, 1].
    """

    def __init__(self, layers, squash: bool, name: str = "net", task: str | None = None, direct: bool = False,
                 meta: dict | None = None, frequency: bool = False):
        self.layers = [(np.ascontiguousarray(W, np.float32), np.ascontiguousarray(b, np.float32)) for W, b in layers]
        if not self.layers:
            raise ValueError("NetPolicy needs at least one layer")
        for k, (W, b) in enumerate(self.layers):
            if W.ndim != 2 or b.shape != (W.shape[0],) or (k and W.shape[1] != self.layers[k - 1][0].shape[0]):
                raise ValueError(f"NetPolicy layer {k}: weight {W.shape} and bias {b.shape} do not chain")
        self._WTs = tuple(np.ascontiguousarray(W.T) for W, _ in self.layers)
        self._bs = tuple(b for _, b in self.layers)
        self.squash = bool(squash)
        self.name, self.task, self.direct, self.frequency = name, task, bool(direct), bool(frequency)
        self.obs_dim = int(self.layers[0][0].shape[1])
        self.act_dim = int(self.layers[-1][0].shape[0])
        self.meta = dict(meta or {})

    def reset(self, n: int) -> None:
        pass

    def forward_one(self, o: np.ndarray) -> np.ndarray:
        return self.act(np.asarray(o)[None], {})[0]

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        obs = np.ascontiguousarray(np.asarray(obs, np.float32).reshape(-1, self.obs_dim))
        return _forward_rows(obs, self._WTs, self._bs, self.squash)
