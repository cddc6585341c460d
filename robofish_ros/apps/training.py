"""Training as the commands run it: :func:`train`, the trainer of :mod:`robofish_ros.learning.train` validated
by the evaluation layer, and what the training benchmark runs each side with (:func:`settings`, which the
report states). A library of the commands (train, sweep, bench train, report), never a command itself.
"""

from __future__ import annotations

import os

from ..core import config as _config
from ..evaluation.validation import Validator
from ..learning.config import TRAIN_THREADS, TD3Config
from ..learning.train import TrainArgs, td3_config
from ..learning.train import train as _train

EVAL_EVERY = 50  # finished episodes between evaluations, both sides
EVAL_SEED = 0  # the benchmark draw both sides are evaluated on (the report's seed)
THREADS = TRAIN_THREADS  # torch threads, both sides
#: the Stable-Baselines3 reference's fish and updates per transition (see bench_train's module doc)
SB3_NUM_FISH, SB3_UTD = 8, 0.5
#: torch threads of the K-seed batched run: the whole machine (one process trains every seed; its
#: batched matmuls split across cores, where one seed's small ones do not gain from a second thread)
THREADS_BATCHED = max(1, os.cpu_count() or 1)


def train(a: TrainArgs, cfg: _config.Config | None = None) -> dict:
    """Train with periodic validation on the task's protocols (:class:`~robofish_ros.evaluation.validation.Validator`)."""
    return _train(a, cfg, make_validator=Validator)


def settings(recipe: dict | None = None) -> dict:
    """What each side of the training benchmark runs with (the report states these); ``recipe``: our side's
    overrides."""
    a = TrainArgs(**(recipe or {}))
    c = td3_config(a)
    return {"num_fish": a.num_fish, "utd": a.utd, "lr": c.actor_lr, "n_step": c.n_step, "deploy": c.deploy,
            "changed": dict(recipe or {}),
            "eval_every": EVAL_EVERY, "eval_seed": EVAL_SEED, "threads": THREADS,
            "sb3": {"num_fish": SB3_NUM_FISH, "utd": SB3_UTD, "lr": TD3Config.actor_lr, "n_step": TD3Config.n_step,
                    "deploy": "online"}}
