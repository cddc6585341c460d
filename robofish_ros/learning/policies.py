"""Trained torch agents as control-layer policies, and old ``.pt`` policy files.

The policy interface, the numpy actor and ``builtin:NAME`` resolution live in
:mod:`robofish_ros.control` (no torch). This module adds what needs torch: the policy of an agent
in memory (validation during training) and reading a torch ``.pt`` policy file saved before the
safetensors format (``torch.load(weights_only=True)``; ``robofish convert-policy`` converts one).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..control import NetPolicy, load_policy
from ..control import policy_file as pf
from ..core import config as _config
from .agent import Agent, agent_class


def from_agent(agent: Agent, name: str = "", k: int = 0) -> NetPolicy:
    """The deterministic actor of a TD3/DDPG/PPO agent (of its k-th seed, for a K-seed TD3: the actor it
    deploys, see ``TD3Config.deploy``) as a float32 numpy :class:`~robofish_ros.control.NetPolicy`."""
    actor = agent.deploy_actor(k)
    layers = [(m.weight.detach().cpu().numpy().astype(np.float32), m.bias.detach().cpu().numpy().astype(np.float32))
              for m in actor if hasattr(m, "weight")]
    squash = type(list(actor)[-1]).__name__ == "Tanh"
    meta = agent.sidecar(k)
    return NetPolicy(layers, squash, name=name or agent.meta.get("name", "net"), task=agent.meta.get("task"),
                     direct=bool(agent.meta.get("direct", False)), frequency=bool(agent.meta.get("frequency", False)),
                     meta=meta)


def load_agent(path: str | Path, **required):
    """A TD3/DDPG/PPO agent from a policy file, safetensors or old torch ``.pt`` (its sidecar names the algorithm)."""
    path = Path(path)
    side = pf.sidecar_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {path} not found")
    if not side.is_file():
        raise FileNotFoundError(f"policy file {path} has no sidecar {side.name} (it says which algorithm and task)")
    try:
        algo = json.loads(side.read_text()).get("algo")
    except json.JSONDecodeError as e:
        raise ValueError(f"{side}: not valid JSON ({e})") from None
    if algo not in ("td3", "ddpg", "ppo"):  # what a policy file's sidecar says (td3-nocpg and td3-kappa are td3s)
        raise ValueError(f"{side}: unknown algo {algo!r} (expected td3, ddpg or ppo)")
    return agent_class(algo).load(path, **required)


def load(spec: str, task: str | None = None, cfg: _config.Config | None = None):
    """:func:`robofish_ros.control.load_policy`, plus old torch ``.pt`` policy files (read with ``weights_only=True``)."""
    path = Path(spec)
    if spec.startswith("builtin:") or spec == "pid" or not path.is_file() or pf.sniff(path) == "safetensors":
        return load_policy(spec, task=task, cfg=cfg)
    pol = from_agent(load_agent(path), name=path.stem)
    if task is not None and pol.task not in (None, task):
        raise ValueError(f"policy {spec} was trained for task {pol.task!r}, not {task!r}")
    return pol
