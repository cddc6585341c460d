"""Hyperparameters of the agents, and the training algorithms -- plain dataclasses, importable without torch
(the command line and the Stable-Baselines3 reference read them from here)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

#: td3-kappa: TD3 with the CPG, whose target/obstacle policy also sets the frequency kappa (eq. 28; the
#: paper fixes kappa = 1 there): beyond the paper, to ask whether the CPG's speed deficit is the fixed frequency
ALGOS = ("td3", "ddpg", "ppo", "td3-nocpg", "td3-kappa")
# ``robofish train``'s defaults for what the paper leaves open, and its learning rate and return horizon
# (ours, not the paper's 3e-4 and one-step TD targets, which stay TD3Config's defaults and the
# Stable-Baselines3 reference's). Measured with ``robofish bench train --seeds 0-4`` (README, "Training
# speed"): 32 fish at 1 gradient update per 8 transitions reach 95 % on the target benchmark in about as
# many updates as 8 fish at 1 per 2, with 4x the data, so in less wall time; lr 1e-3 then cut the
# updates needed by about a fifth; 3-step returns (on the recalibrated model) cut them by more than half
# again (median 12.1 k -> 3.4 k updates over seeds 0-4; 1/4 updates per transition or 5-step returns did
# worse, 1/16 no better).
TRAIN_NUM_FISH = 32  # fish per seed
TRAIN_UTD = 0.125  # gradient updates per transition
TRAIN_LR = 1e-3  # TD3/DDPG actor and critic learning rate
MAX_N_STEP = 64  # --n-step's upper bound (a return over 6.4 s of 0.1 s control steps)
TRAIN_N_STEP = 3  # TD3/DDPG n-step returns (TD3Config.n_step; the paper's TD3 is one-step)
#: torch threads: two (a TD3 update of one seed: 6.1 ms on one thread, 4.8 ms on two, `bench train --profile` here);
#: more do not help 128-unit nets. OMP_NUM_THREADS, where set, caps it (the usual knob: two jobs side by
#: side on two cores, as the test suite's two workers, each get one -- torch's spinning threads slow
#: down many-fold when oversubscribed)
def _omp_threads() -> int:
    """OMP_NUM_THREADS as a whole number >= 1, or 2 where it is unset or not one (OpenMP's own business)."""
    text = os.environ.get("OMP_NUM_THREADS", "").strip()
    return int(text) if text.isdigit() and int(text) >= 1 else 2


TRAIN_THREADS = min(2, os.cpu_count() or 1, _omp_threads())
DEPLOY = ("target", "online")
#: the largest seed any command takes (numpy, torch and the environments all accept it)
MAX_SEED = 2**31 - 1
MAX_EPISODES = 10_000_000


def _g(x) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


@dataclass(frozen=True)
class Range:
    """The allowed values of one setting, declared once: the command line parses its flag with
    :meth:`parse` (an argparse ``type``) and :meth:`check` checks a value given in code
    (``TrainArgs`` in :func:`robofish_ros.learning.train.validate`), so both refuse the same values with
    the same message: the flag, the range and what was given."""

    flag: str
    cast: type  # int (a whole number) or float
    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False  # (lo, hi] instead of [lo, hi]
    unit: str = ""

    def allowed(self) -> str:
        lo_s = "-inf" if self.lo is None else _g(self.lo)
        hi_s = "inf" if self.hi is None else _g(self.hi)
        return (f"{'(' if self.open_lo else '['}{lo_s}, {hi_s}{']' if self.hi is not None else ')'}"
                + (f" {self.unit}" if self.unit else ""))

    def _kind(self) -> str:
        return "a whole number" if self.cast is int else "a number"

    def _in_range(self, v, shown) -> None:
        if self.cast is float and not math.isfinite(v):
            raise ValueError(f"{self.flag} must be finite, {self._kind()} in {self.allowed()}; got {shown!r}")
        lo, hi = self.lo, self.hi
        if (lo is not None and (v < lo or (self.open_lo and v == lo))) or (hi is not None and v > hi):
            raise ValueError(f"{self.flag} must be in {self.allowed()}, got {shown!r}")

    def parse(self, text: str):
        """The value of the flag's text, or a ValueError naming the flag, the range and the text."""
        try:
            v = self.cast(text)
        except ValueError:
            raise ValueError(f"{self.flag} must be {self._kind()} in {self.allowed()}, got {text!r}") from None
        self._in_range(v, text)
        return v

    def check(self, value):
        """``value`` itself if it is allowed, else the ValueError :meth:`parse` raises for its text."""
        whole = isinstance(value, int) and not isinstance(value, bool)
        if not (whole or (self.cast is float and isinstance(value, float))):
            raise ValueError(f"{self.flag} must be {self._kind()} in {self.allowed()}, got {value!r}")
        self._in_range(value, value)
        return value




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
    #: n-step returns (1: TD3's one-step target, the paper's); n > 1 sums n discounted rewards before
    #: bootstrapping with gamma^n (td3.NStep)
    n_step: int = 1
    updates_per_step: float = 1.0  # gradient updates per environment step (all fish together count n)
    #: the actor that is validated and shipped: "target", the Polyak average of the online actor
    #: (tau above; the paper leaves this open) -- its validation score swings less between
    #: evaluations, so a run reaches a score sooner and keeps what it reached -- or "online", the
    #: actor the last gradient step left. Exploration always uses the online actor.
    deploy: str = "target"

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


#: the ranges of ``robofish train``'s settings (TrainArgs' fields); sweep and bench train take the same
RANGES = {
    "episodes": Range("--episodes", int, 1, MAX_EPISODES),
    "minutes": Range("--minutes", float, 0.0, 7 * 24 * 60.0, open_lo=True),
    "seed": Range("--seed", int, 0, MAX_SEED),
    "num_fish": Range("--num-fish", int, 1, 4096),
    "utd": Range("--utd", float, 0.0, 64.0, open_lo=True),
    "lr": Range("--lr", float, 0.0, 1.0, open_lo=True),
    "n_step": Range("--n-step", int, 1, MAX_N_STEP),
    "learning_starts": Range("--learning-starts", int, 0, TD3Config.buffer_size),
    "eval_every": Range("--eval-every", int, 1, MAX_EPISODES),
    "eval_seed": Range("--eval-seed", int, 0, MAX_SEED),
    "stop_score": Range("--stop-score", float, 0.0, 1.0),
}
