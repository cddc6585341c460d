"""Validation during training: a policy's score on its task's protocols, each run as one batch.

``robofish train`` hands :class:`Validator` to the trainer (``learning.train.train(...,
make_validator=Validator)``), so the learning layer never imports evaluation and this module
never imports learning: the trainer passes in a control-layer policy (the numpy actor of its agent).
"""

from __future__ import annotations

import math

import numpy as np

from ..core import protocols
from . import runner

VALIDATION_PROTOCOLS = {"target": ("target",), "obstacle": ("circle", "rect"), "station": ("constant", "gust")}
#: what a run trained with currents (``--train-currents``) is validated on besides: the target task's
#: benchmark in cross-currents, so the kept checkpoint is the one good in still and moving water
CURRENT_VALIDATION_PROTOCOLS = {"target": ("target-current",), "obstacle": (), "station": ()}


#: the tasks whose validation states, per protocol, the lower end of its figure's 95 % confidence interval
#: (:func:`lower_key`): station, the stay ratio's percentile bootstrap over the draw's episodes
LOWER_BOUND_TASKS = ("station",)


def lower_key(protocol: str) -> str:
    """The result column of a protocol's stay ratio's lower 95 % bootstrap bound (draws of 100 episodes put one
    policy's mean up to a point apart, so an aim is judged on this bound: ``--stop-aims``)."""
    return f"{protocol}_stay_ratio_lower"


class Validator:
    """Validation protocols for one task under one seed; ``validator(policy)`` -> scores."""

    def __init__(self, task: str, seed: int, cfg, currents: bool = False):
        names = VALIDATION_PROTOCOLS[task] + (CURRENT_VALIDATION_PROTOCOLS[task] if currents else ())
        self.protocols = [protocols.build(p, seed, cfg) for p in names]
        self.task, self.cfg = task, cfg
        key = self._key()
        #: the result columns besides ``score`` and ``tiebreak``, in the order of ``eval.csv``
        self.fields = [f"{p}_{key}" for p in names] + ([f"{p}_collision_rate" for p in names] if task == "obstacle" else [])
        #: protocol -> the result column of its figure's lower confidence bound (what ``--stop-aims`` judges:
        #: learning.train._StopRule); empty for a task whose validation states none
        self.lower_keys = {p: lower_key(p) for p in names} if task in LOWER_BOUND_TASKS else {}
        self.fields += list(self.lower_keys.values())

    def _key(self) -> str:
        return "stay_ratio_mean" if self.task == "station" else "success_rate"

    def __call__(self, policy) -> dict:
        out = {}
        scores, ties = [], []
        key = self._key()
        for pr in self.protocols:
            s = runner.summarize(runner.run(policy, pr, self.cfg, measure_joints=False), self.cfg)
            out[f"{pr.name}_{key}"] = s[key]
            if self.task == "obstacle":
                out[f"{pr.name}_collision_rate"] = s["collision_rate"]
            if pr.name in self.lower_keys:
                out[self.lower_keys[pr.name]] = s["stay_ratio_bootstrap_ci"][0]
            scores.append(s[key])
            ties.append(s["distance_mean_m"] if self.task == "station" else s["arrival_time_mean_s"])
        out["score"] = float(np.mean(scores))
        # between equal scores prefer the faster (target, obstacle) or closer (station) policy
        out["tiebreak"] = float(np.nanmean(ties)) if np.isfinite(ties).any() else math.inf
        return out
