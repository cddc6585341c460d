"""``robofish bench train``: wall time until TD3-CPG reaches a success rate on the target benchmark.

Ours: ``robofish train --task target --algo td3`` with its defaults, evaluated every
``eval_every`` episodes on the target benchmark itself (seed 0, 100 targets, no early stop);
the clock includes the evaluations. Reference: Stable-Baselines3's TD3 on the same environment
(``RoboFishEnv``, the same 8 fish as a ``DummyVecEnv``, early stop on), with our hyperparameters
taken from the same :class:`~robofish_ros.learning.config.TD3Config` that ``ours`` trains with
(two 128-unit layers, batch 256, gamma 0.99, tau 5e-3, lr 3e-4, learning starts 4000, 0.5
gradient updates per transition, ...) and evaluated by the same runner on the same benchmark, at
the same cadence as ours (every 50 finished episodes). Both run with one torch thread.
"""

from __future__ import annotations

import math
import tempfile
import time

import numpy as np
import torch

from ..core import config as _config
from ..evaluation import protocols, runner
from ..learning.config import TD3Config
from ..learning.train import TrainArgs, td3_config
from .output import Terminated, emit, json_safe, save_json

EVAL_EVERY = 50  # finished episodes between evaluations, both sides
EVAL_SEED = 0  # the benchmark draw both sides are evaluated on (the report's seed)
THREADS = 1  # torch threads, both sides


def settings() -> dict:
    """What both sides of the benchmark share by default (the report states these)."""
    return {"num_fish": TrainArgs.num_fish, "utd": TrainArgs.utd, "eval_every": EVAL_EVERY, "eval_seed": EVAL_SEED,
            "threads": THREADS}


def _args(out: str, minutes: float, target: float, seed: int, num_fish: int, utd: float, eval_every: int,
          progress: bool = False) -> TrainArgs:
    """The training run both sides share: ``robofish train --task target --algo td3`` with its defaults."""
    return TrainArgs(task="target", algo="td3", out=out, episodes=10**9, minutes=minutes, seed=seed, num_fish=num_fish,
                     utd=utd, eval_every=eval_every, eval_seed=EVAL_SEED, stop_score=target, threads=THREADS,
                     progress=progress)


def sb3_hyperparameters(c: TD3Config, num_fish: int) -> dict:
    """Stable-Baselines3 TD3 keyword arguments equal to our TD3Config (one optimiser learning rate in SB3)."""
    if c.actor_lr != c.critic_lr:
        raise ValueError(f"Stable-Baselines3 uses one learning rate; TD3Config has actor {c.actor_lr}, critic {c.critic_lr}")
    if not c.twin_critics:
        raise ValueError("the Stable-Baselines3 reference is TD3 (twin critics)")
    return dict(learning_rate=c.actor_lr, buffer_size=c.buffer_size, learning_starts=c.learning_starts,
                batch_size=c.batch_size, tau=c.tau, gamma=c.gamma, train_freq=1,
                gradient_steps=max(1, int(round(c.updates_per_step * num_fish))),
                policy_delay=c.policy_delay, target_policy_noise=c.policy_noise, target_noise_clip=c.noise_clip,
                policy_kwargs={"net_arch": [c.hidden, c.hidden]})


def ours(minutes: float, target: float, seed: int = 0, num_fish: int = TrainArgs.num_fish, utd: float = TrainArgs.utd,
         eval_every: int = EVAL_EVERY, progress: bool = False) -> dict:
    from .train import train
    with tempfile.TemporaryDirectory() as d:
        r = train(_args(d, minutes, target, seed, num_fish, utd, eval_every, progress))
    if r.get("interrupted"):  # Ctrl-C / SIGTERM stopped our side: no benchmark result, exit 130 / 143
        raise Terminated() if r["interrupted"] == "SIGTERM" else KeyboardInterrupt()
    t = r["first_time_to_score_s"]
    reached = [float(v) for k, v in t.items() if float(k) >= target]
    return {"impl": "robofish_ros TD3", "reached": bool(reached), "time_to_target_s": min(reached) if reached else None,
            "best_score": r["best_validation_score"], "wall_s": r["wall_s"], "episodes": r["episodes"],
            "updates": r["updates"]}


class _SB3Policy:
    direct = False
    obs_dim = 12
    act_dim = 1

    def __init__(self, model):
        self.model, self.name = model, "sb3-td3"

    def reset(self, n):
        pass

    def act(self, obs, info):
        a, _ = self.model.predict(obs, deterministic=True)
        return a


def sb3(minutes: float, target: float, seed: int = 0, num_fish: int = TrainArgs.num_fish, utd: float = TrainArgs.utd,
        eval_every: int = EVAL_EVERY) -> dict:
    try:
        from stable_baselines3 import TD3 as SB3TD3
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.noise import NormalActionNoise
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError as e:
        raise RuntimeError("bench train --sb3 needs stable-baselines3 (pip install -e '.[dev]')") from e
    from ..envs import RoboFishEnv
    torch.set_num_threads(THREADS)
    cfg = _config.default()
    bench = protocols.build("target", 0, cfg)
    venv = DummyVecEnv([lambda: RoboFishEnv("target", early_stop=True) for _ in range(num_fish)])
    venv.seed(seed)
    c = td3_config(_args("", minutes, target, seed, num_fish, utd, eval_every))
    model = SB3TD3("MlpPolicy", venv, **sb3_hyperparameters(c, num_fish),
                   action_noise=NormalActionNoise(np.zeros(1), c.exploration_noise * np.ones(1)),
                   seed=seed, device="cpu", verbose=0)
    log = {"best": -math.inf, "reached": None, "evals": 0, "episodes": None}
    t0 = time.time()

    class Cb(BaseCallback):
        """Evaluates on the same cadence as ours: every ``eval_every`` finished episodes."""

        def __init__(self):
            super().__init__()
            self.episodes, self.next = 0, eval_every

        def _on_step(self):
            self.episodes += int(np.sum(self.locals["dones"]))
            if self.episodes >= self.next:
                self.next += eval_every
                s = runner.summarize(runner.run(_SB3Policy(self.model), bench, cfg), cfg)["success_rate"]
                log["evals"] += 1
                log["best"] = max(log["best"], s)
                if s >= target and log["reached"] is None:
                    log["reached"] = time.time() - t0
                    log["episodes"] = self.episodes
                    return False
            return time.time() - t0 < 60.0 * minutes

    model.learn(total_timesteps=10**9, callback=Cb())
    return {"impl": "stable-baselines3 TD3", "reached": log["reached"] is not None,
            "time_to_target_s": log["reached"], "best_score": log["best"], "wall_s": round(time.time() - t0, 1),
            "updates": int(model._n_updates), "transitions": int(model.num_timesteps), "episodes": log["episodes"]}


def command(a) -> int:
    res = {"minutes_budget": a.minutes, "target_success": a.target, "seed": a.seed}
    if not a.sb3_only:
        res["ours"] = ours(a.minutes, a.target, a.seed, progress=not a.no_progress)
    o = res.get("ours")

    def line(r):
        got = f"{r['time_to_target_s']:.0f} s to {100 * a.target:.0f} %" if r["reached"] else \
            f"did not reach {100 * a.target:.0f} % in {a.minutes:g} min (best {100 * r['best_score']:.0f} %)"
        return f"  {r['impl']:<24} {got}"
    lines = [f"bench train: TD3-CPG on the target benchmark (seed 0), budget {a.minutes:g} min"]
    if o is not None:
        lines.append(line(o))
    if a.sb3 or a.sb3_only:
        res["sb3"] = s = sb3(a.minutes, a.target, a.seed)
        lines.append(line(s))
        t_s = s["time_to_target_s"] if s["reached"] else 60.0 * a.minutes
        if o is not None and o["reached"]:
            res["speedup_vs_sb3"] = t_s / o["time_to_target_s"]
            lines.append(f"  speed-up vs SB3 {'' if s['reached'] else '>= '}{res['speedup_vs_sb3']:.2f}x")
    save_json(a.save, json_safe(res), lines)
    emit(json_safe(res), a.json, lines)
    return 0
