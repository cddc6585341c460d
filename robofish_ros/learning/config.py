"""Hyperparameters of the agents, and the training algorithms -- plain dataclasses, importable without torch
(the command line and the Stable-Baselines3 reference read them from here)."""

from __future__ import annotations

from dataclasses import dataclass

ALGOS = ("td3", "ddpg", "ppo", "td3-nocpg")


@dataclass
class TD3Config:
    hidden: int = 128  # paper 3: two hidden layers of 128 ReLU units
    batch_size: int = 256
    gamma: float = 0.99
    tau: float = 5e-3
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    exploration_noise: float = 0.1  # Gaussian, in action units ([-1, 1])
    policy_noise: float = 0.2  # target-policy smoothing
    noise_clip: float = 0.5
    policy_delay: int = 2  # delayed actor updates
    twin_critics: bool = True
    buffer_size: int = 1_000_000
    learning_starts: int = 4_000  # transitions of uniform-random actions first (the one default: train, bench)
    updates_per_step: float = 1.0  # gradient updates per environment step (all fish together count n)

    @classmethod
    def ddpg(cls, **kw) -> "TD3Config":
        """TD3 minus its three changes: one critic, no target smoothing, actor updated every step."""
        return cls(twin_critics=False, policy_noise=0.0, noise_clip=0.0, policy_delay=1, **kw)


@dataclass
class PPOConfig:
    hidden: int = 128
    lr: float = 3e-4
    n_steps: int = 256  # rollout length per fish
    gamma: float = 0.99
    gae_lambda: float = 0.95
    epochs: int = 10
    minibatch_size: int = 256
    clip: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    init_log_std: float = -0.5  # exploration std ~0.6 in action units at the start
    norm_adv: bool = True
