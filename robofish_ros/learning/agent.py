"""What every learner offers the training loop, and the one place an algorithm name becomes a class.

TD3 (and DDPG, and TD3 without the CPG: the same class with another config or environment) and
PPO share :class:`Agent`: the loop in :mod:`.train`, validation (:func:`.policies.from_agent`) and
policy files see one interface, with the same signatures. ``k`` is a seed's position in
``agent.seeds``; a one-seed agent (PPO always) has only ``k = 0``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Protocol

import numpy as np

from .config import ALGOS

#: ``callback(agent, steps, reward, terminated, truncated, info)`` after every vector step; False stops
StepCallback = Callable[..., "bool | None"]


class Agent(Protocol):
    seeds: list[int]  # the seeds it trains, one per fish group of the environment
    meta: dict  # what its files' sidecars carry besides the algorithm's own fields (task, validation, ...)
    n_updates: int  # gradient updates so far

    def learn(self, env, total_steps: int, callback: StepCallback | None = None,
              env_seed: int | list[int] | None = None) -> "Agent":
        """Interact with ``env`` and learn for up to ``total_steps`` transitions per seed (or until ``callback``
        returns False)."""

    def predict(self, obs: np.ndarray, noise: float = 0.0) -> np.ndarray:
        """Actions in [-1, 1] for a batch of observations (exploration noise of std ``noise`` where it has one)."""

    def deploy_actor(self, k: int = 0):
        """Seed k's actor that is validated and shipped (a torch ``nn.Sequential``)."""

    def sidecar(self, k: int = 0) -> dict:
        """Seed k's policy-file sidecar: algorithm, sizes, seed, config and :attr:`meta`."""

    def policy_state(self, k: int = 0) -> dict:
        """What seed k's policy file holds, as state dicts of tensors (views: copy them to keep them)."""

    def save(self, path: str | Path, k: int = 0, meta: dict | None = None) -> Path:
        """Seed k's policy file (safetensors + sidecar, ``meta`` added to the sidecar)."""

    def save_checkpoint(self, path: str | Path, extra: dict | None = None) -> Path:
        """Everything :meth:`load` with ``checkpoint=True`` needs to continue exactly (``extra`` in the sidecar)."""

    @classmethod
    def load(cls, path: str | Path, obs_dim: int | None = None, act_dim: int | None = None,
             task: str | None = None, checkpoint: bool = False) -> "Agent":
        """An agent from a policy file, or (``checkpoint``) from a checkpoint; the sizes and task are checked."""


def agent_class(algo: str) -> type:
    """The class that trains ``algo`` (one of learning.config.ALGOS, or a sidecar's ``td3`` / ``ddpg`` / ``ppo``)."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r} (expected one of {', '.join(ALGOS)})")
    if algo == "ppo":
        from .ppo import PPO
        return PPO
    from .td3 import TD3
    return TD3
