"""Many seeds per learner, summarised as rliable recommends (Agarwal et al., NeurIPS 2021).

One shipped policy per learner is one draw from its training distribution; this module evaluates
every seed's policy of a learner on a protocol and reports, per learner and metric, the
interquartile mean (IQM) across seeds and a 95 % stratified-bootstrap CI
(:func:`~robofish_ros.evaluation.stats.iqm`, :func:`~robofish_ros.evaluation.stats.stratified_bootstrap`),
next to every seed's own value. Per seed the metrics are the protocol's summary (success rate,
mean arrival time and path stretch over the successful episodes); the performance profile is over
episodes: the fraction of a seed's episodes that reach the target within tau seconds (a failure
never does), averaged over seeds, with the bootstrap band over seeds.
"""

from __future__ import annotations

import math

import numpy as np

from ..core import protocols
from . import runner, stats

#: the report's names of the learners (``robofish train --algo``)
LEARNER_NAMES = {"td3": "TD3-CPG", "ddpg": "DDPG-CPG", "ppo": "PPO-CPG", "td3-nocpg": "TD3 (no CPG)",
                 "td3-current": "TD3-CPG (trained in currents)", "ddpg-current": "DDPG-CPG (trained in currents)",
                 "ppo-current": "PPO-CPG (trained in currents)",
                 "td3-nocpg-current": "TD3 (no CPG, trained in currents)",
                 "td3-kappa": "TD3-CPG (kappa modulated)",
                 "td3-last": "TD3-CPG (last checkpoint)", "ddpg-last": "DDPG-CPG (last checkpoint)"}
#: per-seed summary keys -> label
METRICS = {"success_rate": "success rate", "arrival_time_mean_s": "arrival time (s)", "path_stretch_mean": "path stretch",
           "cost_of_transport_jpm_mean": "cost of transport (J/m)", "biomimetic_rate": "biomimetic rate"}
#: the metrics compared between learners by the probability of improvement, and whether higher is better
COMPARED = {"success_rate": True, "arrival_time_mean_s": False, "cost_of_transport_jpm_mean": False}


def seed_result(policy, protocol: protocols.Protocol, cfg) -> dict:
    """One seed's policy on one protocol: its summary figures and every episode's arrival time."""
    res = runner.run(policy, protocol, cfg)
    s = runner.summarize(res, cfg)
    # biomimetic_rate: the joint-motion test of direct drive only (None under the CPG)
    return {**{k: s.get(k) for k in METRICS}, "episodes": s["episodes"],
            "arrival_times_s": [e["arrival_time_s"] if e["success"] else None for e in res.episodes]}


def _arrivals(seed_rows: list[dict]) -> np.ndarray:
    """(seeds, episodes) arrival times, +inf for a failure."""
    return np.array([[math.inf if a is None else float(a) for a in r["arrival_times_s"]] for r in seed_rows])


def profile_taus(time_limit: float, n: int = 121) -> np.ndarray:
    return np.linspace(0.0, time_limit, n)


def summarize_learner(seed_rows: list[dict], resamples: int, seed: int, time_limit: float) -> dict:
    """IQM and stratified-bootstrap CI across seeds of every metric, and the arrival-time profile."""
    out = {"seeds": len(seed_rows)}
    for k in METRICS:
        vals = np.array([np.nan if r.get(k) is None else r[k] for r in seed_rows], float)
        if not np.isfinite(vals).any():  # a metric this learner has not (biomimetic_rate under the CPG)
            out[k] = {"iqm": None, "ci": [None, None], "per_seed": [None] * len(vals)}
            continue
        m, lo, hi = stats.stratified_bootstrap(vals[:, None], stats.iqm, resamples, seed)
        out[k] = {"iqm": m, "ci": [lo, hi], "per_seed": [None if not np.isfinite(v) else float(v) for v in vals]}
    arr = _arrivals(seed_rows)
    taus = profile_taus(time_limit)
    per_seed = np.stack([stats.performance_profile(a, taus, higher_is_better=False) for a in arr])  # (seeds, taus)
    rng = np.random.default_rng(seed)
    boot = per_seed[rng.integers(0, len(per_seed), (min(resamples, 2000), len(per_seed)))].mean(axis=1)
    out["profile"] = {"tau_s": taus.tolist(), "fraction": per_seed.mean(axis=0).tolist(),
                      "lo": np.quantile(boot, 0.025, axis=0).tolist(), "hi": np.quantile(boot, 0.975, axis=0).tolist()}
    return out


def compare_learners(learners: dict, resamples: int, seed: int) -> dict:
    """For every ordered pair of learners (A, B) and every metric of ``COMPARED``: rliable's probability
    that a seed of A improves on a seed of B, with its 95 % stratified-bootstrap CI."""
    out = {}
    for a, la in learners.items():
        for b, lb in learners.items():
            if a == b:
                continue
            out[f"{a} vs {b}"] = {}
            for k, higher in COMPARED.items():
                p, lo, hi = stats.probability_of_improvement(
                    [np.nan if v is None else v for v in la[k]["per_seed"]],
                    [np.nan if v is None else v for v in lb[k]["per_seed"]], resamples, seed, higher_is_better=higher)
                out[f"{a} vs {b}"][k] = {"probability": p, "ci": [lo, hi]}
    return out
