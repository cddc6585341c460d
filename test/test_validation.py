"""The validator's lower confidence bounds (what ``robofish train --stop-aims`` judges)."""

import numpy as np

from robofish_ros.core import config, protocols
from robofish_ros.evaluation import runner
from robofish_ros.evaluation.validation import Validator


class _LinearPolicy:
    """A fixed random linear map of the observation (no shipped file: its episodes differ from one another)."""

    direct = frequency = False
    name, obs_dim = "linear", None

    def __init__(self, seed: int):
        self.seed, self.w = seed, None

    def reset(self, n):
        pass

    def act(self, obs, info):
        if self.w is None:
            self.w = np.random.default_rng(self.seed).normal(size=(obs.shape[1], 2))
        return np.tanh(obs @ self.w)


def test_the_station_validator_states_each_protocols_lower_bound_below_its_mean_and_others_none():
    cfg = config.default().override("protocols.station.episodes", 12)
    v = Validator("station", 2, cfg)
    assert v.lower_keys == {"constant": "constant_stay_ratio_lower", "gust": "gust_stay_ratio_lower"}
    assert v.fields[-2:] == ["constant_stay_ratio_lower", "gust_stay_ratio_lower"]  # eval.csv's columns, in order
    out = v(_LinearPolicy(2))
    for p in ("constant", "gust"):
        # the draw's own episodes, run here again: the bound is the 2.5th percentile of resampled means, so it lies
        # between the worst episode and the mean, and within four standard errors of the mean
        sr = np.array([e["stay_ratio"] for e in runner.run(_LinearPolicy(2), protocols.build(p, 2, cfg), cfg).episodes])
        low, mean = out[f"{p}_stay_ratio_lower"], out[f"{p}_stay_ratio_mean"]
        # each protocol's own column (not the other current's): the report's bootstrap interval of that draw
        summary = runner.summarize(runner.run(_LinearPolicy(2), protocols.build(p, 2, cfg), cfg), cfg)
        assert low == summary["stay_ratio_bootstrap_ci"][0]
        assert mean == sr.mean() and sr.std() > 0  # (this draw's episodes differ in both currents)
        assert sr.min() <= low < mean
        assert low >= mean - 4 * sr.std(ddof=1) / np.sqrt(len(sr)) - 1e-12
    assert Validator("obstacle", 2, cfg).lower_keys == {} and Validator("target", 2, cfg).lower_keys == {}
