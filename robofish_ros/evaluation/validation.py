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


class Validator:
    """Validation protocols for one task under one seed; ``validator(policy)`` -> scores."""

    def __init__(self, task: str, seed: int, cfg, currents: bool = False):
        names = VALIDATION_PROTOCOLS[task] + (CURRENT_VALIDATION_PROTOCOLS[task] if currents else ())
        self.protocols = [protocols.build(p, seed, cfg) for p in names]
        self.task, self.cfg = task, cfg
        key = self._key()
        #: the result columns besides ``score`` and ``tiebreak``, in the order of ``eval.csv``
        self.fields = [f"{p}_{key}" for p in names] + ([f"{p}_collision_rate" for p in names] if task == "obstacle" else [])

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
            scores.append(s[key])
            ties.append(s["distance_mean_m"] if self.task == "station" else s["arrival_time_mean_s"])
        out["score"] = float(np.mean(scores))
        # between equal scores prefer the faster (target, obstacle) or closer (station) policy
        out["tiebreak"] = float(np.nanmean(ties)) if np.isfinite(ties).any() else math.inf
        return out
