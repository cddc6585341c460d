"""Gymnasium environments over the batched core: one fish (``RoboFishEnv``) or many (``RoboFishVectorEnv``).

Both wrap :class:`robofish_ros.core.tasks.BatchTask`, so the single and the vector form run the
same code. ``reset(seed=s)`` reseeds the episode's generator; ``reset(options={"scenario": sc})``
plays an exact :class:`~robofish_ros.core.scenarios.Scenario` (evaluation protocols, ROS nodes).

Action: tasks 1-2 one value a in [-1, 1] (eq. 24); station keeping (a_lambda, a_f) (eq. 25);
with ``direct=True`` two joint-angle commands in [-1, 1] x joint limit (TD3 without CPG); with
``frequency=True`` (tasks 1-2) (a_lambda, a_f): the bias by eq. 26 and kappa by eq. 28 (``td3-kappa``).
Episodes end on success or collision (terminated), at 30 s (truncated), or, only with
``early_stop=True`` (a training aid), on no progress (truncated).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..core import config as _config
from ..core.scenarios import Scenario
from ..core.tasks import BatchTask


def _spaces(task: BatchTask):
    obs = spaces.Box(-np.inf, np.inf, shape=(task.obs_dim,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(task.act_dim,), dtype=np.float32)
    return obs, act


def _scenario_option(options: dict | None) -> Scenario | None:
    if not options:
        return None
    sc = options.get("scenario")
    if sc is not None and not isinstance(sc, Scenario):
        raise TypeError(f"options['scenario'] must be a robofish_ros.core.scenarios.Scenario, got {type(sc).__name__}")
    return sc


class RoboFishEnv(gym.Env):
    metadata = {"render_modes": [], "render_fps": 10}

    def __init__(self, task: str = "target", direct: bool = False, early_stop: bool = False,
                 cfg: _config.Config | None = None, render_mode: str | None = None, frequency: bool = False):
        self.core = BatchTask(task, 1, cfg=cfg, direct=direct, early_stop=early_stop, frequency=frequency)
        self.observation_space, self.action_space = _spaces(self.core)
        self.render_mode = render_mode
        self._needs_reset = True
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            # first reset without a seed: draw one; later unseeded resets continue the episode stream
            seed = int(self.np_random.integers(2**31))
        self._seeded = True
        self.core.reset_one(0, seed=seed, scenario=_scenario_option(options))
        obs, info = self.core.reset_obs(np.array([0]))
        self._needs_reset = False
        return obs[0], _unbatch(info)

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ends)")
        obs, rew, term, trunc, info = self.core.step(np.asarray(action, dtype=np.float64).reshape(1, -1))
        if term[0] or trunc[0]:
            self._needs_reset = True
        return obs[0], float(rew[0]), bool(term[0]), bool(trunc[0]), _unbatch(info)

    @property
    def scenario(self) -> Scenario:
        return self.core.scenario_of(0)


def _unbatch(info: dict) -> dict[str, Any]:
    out = {}
    for k, v in info.items():
        v = np.asarray(v)[0]
        out[k] = v.item() if v.ndim == 0 else v.copy()
    return out


class RoboFishVectorEnv(VectorEnv):
    """N fish in one batched simulation, same-step autoreset.

    When episode i ends, ``infos['final_obs'][i]`` holds its last observation and
    ``infos['final_info']`` its metrics, and the returned observation already starts the next
    episode (seeded from the env's generator, so the whole stream is reproducible).

    ``groups=K`` splits the fish into K contiguous groups of N / K, each with its own episode
    stream: ``reset(seed=[s_0, ..., s_K-1])`` seeds group k with s_k, and group k then draws exactly
    the episodes that a one-group env of N / K fish draws after ``reset(seed=s_k)`` (the fish are
    independent in the batched simulation, so given the same actions its states are the same too).
    One batched simulation serves K seeds of a learner this way.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, task: str = "target", num_envs: int = 16, direct: bool = False, early_stop: bool = False,
                 cfg: _config.Config | None = None, groups: int = 1, train_currents: str | None = None,
                 frequency: bool = False):
        if groups < 1 or num_envs % groups:
            raise ValueError(f"groups must be >= 1 and divide num_envs ({num_envs}), got {groups}")
        self.core = BatchTask(task, num_envs, cfg=cfg, direct=direct, early_stop=early_stop,
                              train_currents=train_currents, frequency=frequency)
        self.num_envs, self.groups, self.group_size = num_envs, groups, num_envs // groups
        self.single_observation_space, self.single_action_space = _spaces(self.core)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._seed_rngs = [np.random.default_rng() for _ in range(groups)]

    def _next_seed(self, i: int) -> int:
        return int(self._seed_rngs[i // self.group_size].integers(2**63))

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is not None:
            seeds = [seed] if np.ndim(seed) == 0 else list(seed)
            if len(seeds) != self.groups:
                raise ValueError(f"reset(seed=...): {len(seeds)} seed(s) for {self.groups} group(s) of fish")
            self._seed_rngs = [np.random.default_rng(s) for s in seeds]
        scen = (options or {}).get("scenarios")
        for i in range(self.num_envs):
            self.core.reset_one(i, seed=self._next_seed(i), scenario=None if scen is None else scen[i])
        return self.core.reset_obs(np.arange(self.num_envs))

    def step(self, actions):
        obs, rew, term, trunc, info = self.core.step(np.asarray(actions, dtype=np.float64))
        done = term | trunc
        if done.any():
            ids = np.flatnonzero(done)
            info["final_obs"] = obs.copy()
            info["final_info"] = {k: np.asarray(v).copy() for k, v in info.items() if k != "final_obs"}
            info["_final_obs"] = done.copy()
            for i in ids:
                self.core.reset_one(int(i), seed=self._next_seed(int(i)))
            new_obs, _ = self.core.observe(ids)
            obs[ids] = new_obs
        return obs, rew, term, trunc, info


class TargetReachingEnv(RoboFishEnv):
    def __init__(self, **kw):
        super().__init__(task="target", **kw)


class ObstacleAvoidanceEnv(RoboFishEnv):
    def __init__(self, **kw):
        super().__init__(task="obstacle", **kw)


class StationKeepingEnv(RoboFishEnv):
    def __init__(self, **kw):
        super().__init__(task="station", **kw)
