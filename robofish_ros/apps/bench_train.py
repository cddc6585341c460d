"""``robofish bench train``: wall time until TD3-CPG reaches a success rate on the target benchmark.

Ours: ``robofish train --task target --algo td3`` with its defaults, evaluated every
``eval_every`` episodes on the target benchmark itself (seed 0, 100 targets, no early stop);
the clock includes the evaluations. Reference: Stable-Baselines3's TD3 on the same environment
(``RoboFishEnv``, the same 8 fish as a ``DummyVecEnv``, early stop on), with our hyperparameters
(two 128-unit layers, batch 256, gamma 0.99, tau 5e-3, lr 3e-4, learning starts 4000, 0.5
gradient updates per transition) and evaluated by the same runner on the same benchmark, at the
same cadence as ours (every 50 finished episodes). Both run with one torch thread.
"""

from __future__ import annotations

import math
import tempfile
import time

import numpy as np
import torch

from ..core import config as _config
from ..evaluation import protocols, runner

def ours(minutes: float, target: float, seed: int = 0, num_fish: int = 8, utd: float = 0.5,
         eval_every: int = 50, progress: bool = False) -> dict:
    from .train import TrainArgs, train
    with tempfile.TemporaryDirectory() as d:
        r = train(TrainArgs(task="target", algo="td3", out=d, episodes=10**9, minutes=minutes, seed=seed,
                            num_fish=num_fish, utd=utd, eval_every=eval_every, eval_seed=0, stop_score=target,
                            progress=progress))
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


def sb3(minutes: float, target: float, seed: int = 0, num_fish: int = 8, utd: float = 0.5,
        eval_every: int = 50) -> dict:
    try:
        from stable_baselines3 import TD3 as SB3TD3
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.noise import NormalActionNoise
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError as e:
        raise RuntimeError("bench train --sb3 needs stable-baselines3 (pip install -e '.[dev]')") from e
    from ..envs import RoboFishEnv
    torch.set_num_threads(1)
    cfg = _config.default()
    bench = protocols.build("target", 0, cfg)
    venv = DummyVecEnv([lambda: RoboFishEnv("target", early_stop=True) for _ in range(num_fish)])
    venv.seed(seed)
    model = SB3TD3("MlpPolicy", venv, learning_rate=3e-4, buffer_size=1_000_000, learning_starts=4000,
                   batch_size=256, tau=5e-3, gamma=0.99, train_freq=1, gradient_steps=max(1, int(round(utd * num_fish))),
                   action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)), policy_delay=2,
                   target_policy_noise=0.2, target_noise_clip=0.5, policy_kwargs={"net_arch": [128, 128]},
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
