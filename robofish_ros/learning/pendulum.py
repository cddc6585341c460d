"""A check against a benchmark nobody here wrote: Gymnasium's ``Pendulum-v1``.

Our TD3 and PPO train on it through the same ``learn`` loop they use on the fish (a Gymnasium
vector env with same-step autoreset, actions rescaled to [-1, 1]) and are then scored over 10
deterministic episodes; "solved" is a mean return >= -250. Budgets and hyperparameters that
differ from the fish defaults are listed in ``SETTINGS`` (Pendulum's usual ones: gamma 0.98/0.9).
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode

SOLVED = -250.0
SETTINGS = {
    "td3": {"steps": 15_000, "num_envs": 1, "config": {"learning_starts": 1000, "updates_per_step": 1.0, "gamma": 0.98}},
    "ppo": {"steps": 200_000, "num_envs": 8,
            "config": {"n_steps": 256, "gamma": 0.9, "lr": 1e-3, "minibatch_size": 256, "epochs": 10,
                       "init_log_std": 0.0}},
}


def _vec(n):
    return gym.make_vec("Pendulum-v1", num_envs=n, vectorization_mode="sync",
                       vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
                       wrappers=[lambda e: gym.wrappers.RescaleAction(e, -1.0, 1.0)])


def evaluate(agent, episodes: int = 10, seed: int = 10_000) -> list[float]:
    env = gym.wrappers.RescaleAction(gym.make("Pendulum-v1"), -1.0, 1.0)
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(agent.predict(obs)[0])
            total += float(r)
            done = term or trunc
        out.append(total)
    return out


def solve(algo: str = "td3", steps: int | None = None, seed: int = 0, threads: int = 1) -> dict:
    if algo not in SETTINGS:
        raise ValueError(f"pendulum check supports {', '.join(SETTINGS)}, got {algo!r}")
    torch.set_num_threads(threads)
    s = SETTINGS[algo]
    steps = steps or s["steps"]
    env = _vec(s["num_envs"])  # seeded by learn() through env.reset(seed=agent seed)
    if algo == "td3":
        from .td3 import TD3, TD3Config
        agent = TD3(3, 1, TD3Config(**s["config"]), seed=seed)
    else:
        from .ppo import PPO, PPOConfig
        agent = PPO(3, 1, PPOConfig(**s["config"]), seed=seed)
    t0 = time.time()
    agent.learn(env, steps)
    wall = time.time() - t0
    rets = evaluate(agent)
    return {"env": "Pendulum-v1", "algo": algo, "train_steps": steps, "seed": seed, "wall_s": round(wall, 1),
            "mean_return": float(np.mean(rets)), "std_return": float(np.std(rets)), "episodes": len(rets),
            "solved": bool(np.mean(rets) >= SOLVED), "threshold": SOLVED, "settings": s["config"]}
