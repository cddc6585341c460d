"""``robofish train``: the trainer of :mod:`robofish_ros.learning.train`, validated by the evaluation layer."""

from __future__ import annotations

from ..core import config as _config
from ..evaluation.validation import Validator
from ..learning.train import TrainArgs, train as _train
from .output import emit, json_safe

__all__ = ["TrainArgs", "command", "train"]


def train(a: TrainArgs, cfg: _config.Config | None = None) -> dict:
    """Train with periodic validation on the task's protocols (:class:`~robofish_ros.evaluation.validation.Validator`)."""
    return _train(a, cfg, make_validator=Validator)


def command(a) -> int:
    ta = TrainArgs(task=a.task, algo=a.algo, out=a.out, episodes=a.episodes, minutes=a.minutes, seed=a.seed,
                   num_fish=a.num_fish, utd=a.utd, learning_starts=a.learning_starts, eval_every=a.eval_every,
                   eval_seed=a.eval_seed, stop_score=a.stop_score, early_stop=not a.no_early_stop,
                   device=a.device, threads=a.threads, resume=a.resume, force=a.force,
                   progress=not a.no_progress)
    r = train(ta)
    lines = [f"train {r['algo']} on {r['task']}: {r['episodes']} episodes, {r['env_steps']:,} transitions, "
             f"{r['updates']:,} updates in {r['wall_s']:.0f} s ({r['stop_reason']})",
             f"  best validation score {r['best_validation_score']:.3f}; policy {r['policy']}"]
    emit(json_safe(r), a.json, lines)
    return 0
