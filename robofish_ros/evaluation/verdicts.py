"""The paper's claims about the CPG, judged across seeds: data first.

Each claim is a comparison the paper makes from one trained policy per learner. Here each is
measured on the seeds studies (``robofish seeds``: every seed's policy of every learner, on one
protocol) as rliable recommends: the learners' interquartile means with stratified-bootstrap 95 %
CIs, the probability that a seed of one learner improves on a seed of the other (P(X > Y), with its
CI), and for a time the difference of the IQMs with its CI. The verdict follows from the CI alone:

* **supported**: the CI of P(X > Y) lies above 1/2 in the direction the paper claims;
* **reversed**: it lies below 1/2 (the other learner is better, beyond chance);
* **not supported**: it contains 1/2 (no difference shown at 95 %).

A rate that every seed of both learners reaches (100 % against 100 %) is "not supported": the
protocol does not separate them. :func:`judge` returns plain data (saved as reports/verdicts.json);
report_text renders it.
"""

from __future__ import annotations

import math

import numpy as np

from . import paper, stats

SUPPORTED, REVERSED, NOT_SUPPORTED = "supported", "reversed", "not supported"

#: the CPG learner the paper champions and its baselines, as the seeds studies key them
CPG = "td3"
BASELINES = ("ddpg", "ppo", "td3-nocpg")
#: TD3-CPG whose target policy also sets the CPG's frequency (``robofish train --algo td3-kappa``)
KAPPA = "td3-kappa"
#: the same learners trained in currents (``robofish train --train-currents cross``) carry this suffix
CURRENT = "-current"


def verdict(lo: float, hi: float) -> str:
    """From the CI of P(claimed better > other): above 1/2 supported, below reversed, else not."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return NOT_SUPPORTED
    if lo > 0.5:
        return SUPPORTED
    if hi < 0.5:
        return REVERSED
    return NOT_SUPPORTED


def _per_seed(study: dict, learner: str, key: str) -> list[float]:
    vals = study["learners"][learner][key]["per_seed"]
    return [math.nan if v is None else float(v) for v in vals]


def iqm_difference(x, y, resamples: int, seed: int) -> tuple[float, float, float]:
    """IQM(x) - IQM(y) and its percentile 95 % CI, each learner's seeds resampled apart."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if len(x) == 0 or len(y) == 0:
        return math.nan, math.nan, math.nan
    rng = np.random.default_rng(seed)
    bx = x[rng.integers(0, len(x), (resamples, len(x)))]
    by = y[rng.integers(0, len(y), (resamples, len(y)))]
    d = stats.iqm_rows(bx) - stats.iqm_rows(by)
    lo, hi = np.quantile(d, [0.025, 0.975])
    return stats.iqm(x) - stats.iqm(y), float(lo), float(hi)


def compare(study: dict, a: str, b: str, key: str, higher_is_better: bool, resamples: int, seed: int) -> dict:
    """Learner a against learner b on one metric of one study: both IQMs with CIs, P(a improves on b)."""
    xa, xb = _per_seed(study, a, key), _per_seed(study, b, key)
    p, lo, hi = stats.probability_of_improvement(xa, xb, resamples, seed, higher_is_better=higher_is_better)
    La, Lb = study["learners"][a][key], study["learners"][b][key]
    return {"protocol": study["protocol"], "metric": key, "a": a, "b": b,
            "a_iqm": La["iqm"], "a_ci": La["ci"], "a_seeds": xa, "b_iqm": Lb["iqm"], "b_ci": Lb["ci"], "b_seeds": xb,
            "probability": p, "probability_ci": [lo, hi], "verdict": verdict(lo, hi)}


def judge(studies: dict, resamples: int = 2000, seed: int = 0) -> dict:
    """The claims measured on the seeds studies ``{protocol: study}`` (those present; a claim whose
    study or learners are missing is left out and listed under ``missing``)."""
    j = _Judge(studies, resamples, seed)
    claims = [c for c in (j.success(), j.faster(), j.joint_motion(), j.currents(), j.cost_of_transport(), j.kappa())
              if c is not None]
    missing = j.missing
    envelopes = sorted({s.get("servo_envelope") for s in studies.values()}, key=str)
    return {"claims": claims, "missing": missing, "resamples": resamples, "seed": seed,
            "studies": {p: {"protocol_seed": s["protocol_seed"], "episodes": s["episodes"],
                            "learners": {n: L["seeds"] for n, L in s["learners"].items()}} for p, s in studies.items()},
            "servo_envelope": envelopes}


class _Judge:
    """Each claim of the paper's (and two beyond it) measured on the studies: a claim with its rows, or None
    (what is missing for it is listed in ``missing``)."""

    def __init__(self, studies: dict, resamples: int, seed: int):
        self.studies, self.resamples, self.seed = studies, resamples, seed
        self.missing: list[str] = []

    def have(self, protocol, *learners) -> bool:
        s = self.studies.get(protocol)
        ok = s is not None and all(n in s["learners"] for n in learners)
        if not ok:
            self.missing.append(f"{protocol}: {', '.join(learners)}")
        return ok

    def compare(self, protocol, a, b, metric, higher_better):
        return compare(self.studies[protocol], a, b, metric, higher_better, self.resamples, self.seed)

    def sooner(self, protocol, a, b) -> dict:
        """compare() on the mean arrival time, with the IQM difference (s) and its CI."""
        s = self.studies[protocol]
        row = self.compare(protocol, a, b, "arrival_time_mean_s", False)
        d, lo, hi = iqm_difference(_per_seed(s, a, "arrival_time_mean_s"), _per_seed(s, b, "arrival_time_mean_s"),
                                   self.resamples, self.seed)
        return {**row, "difference_s": d, "difference_ci": [lo, hi]}

    def success(self):
        """Success against the baselines (paper Table 2), on every protocol studied, for the learners trained in
        still water and, where studied, for those trained in currents."""
        studied_in_currents = any(CPG + CURRENT in s["learners"] for s in self.studies.values())
        rows = [self.compare(protocol, CPG + suffix, b + suffix, "success_rate", True)
                for suffix in ("", CURRENT) if not suffix or studied_in_currents
                for protocol in ("target", "target-hard", "target-current")
                for b in BASELINES if self.have(protocol, CPG + suffix, b + suffix)]
        if not studied_in_currents:
            self.missing.append(f"every protocol: the learners trained in currents ({CPG}{CURRENT}, ...)")
        if not rows:
            return None
        return {"id": "success", "claim": "TD3-CPG succeeds more often than DDPG-CPG, PPO-CPG and TD3 without "
                "CPG (paper Table 2)", "rows": rows}

    def faster(self):
        """Faster than direct drive on the common targets (paper Table 4: -2.113 s)."""
        if not self.have("target", CPG, "td3-nocpg"):
            return None
        sooner = -paper.TABLE4["TD3 (no CPG)"][1]["arrival_time_s"][0]
        return {"id": "faster", "claim": "TD3-CPG reaches the targets sooner than TD3 without CPG "
                f"(paper Table 4: {sooner:.3f} s sooner on the common targets)",
                "rows": [self.sooner("target", CPG, "td3-nocpg")]}

    def joint_motion(self):
        """Direct drive's joint motion is not sinusoidal (the biomimetic test: both joints' sine-fit R²)."""
        if not self.have("target", "td3-nocpg"):
            return None
        L = self.studies["target"]["learners"]["td3-nocpg"]["biomimetic_rate"]
        lo, hi = L["ci"]
        v = (SUPPORTED if hi is not None and hi < 0.5 else REVERSED if lo is not None and lo > 0.5
             else NOT_SUPPORTED)
        return {"id": "joint_motion", "claim": "TD3 without CPG uses saturated, non-sinusoidal joint motion",
                "rows": [{"protocol": "target", "metric": "biomimetic_rate", "a": "td3-nocpg", "a_iqm": L["iqm"],
                          "a_ci": L["ci"], "a_seeds": L["per_seed"], "verdict": v}]}

    def currents(self):
        """Robustness to currents: trained in still water, the CPG fish against direct drive in a current."""
        s = self.studies.get("target-current")
        rows = [self.compare("target-current", CPG + suffix, "td3-nocpg" + suffix, "success_rate", True)
                for suffix in ("", CURRENT)
                if s is not None and {CPG + suffix, "td3-nocpg" + suffix} <= set(s["learners"])]
        if not rows:
            self.missing.append(f"target-current: {CPG}, td3-nocpg")
            return None
        return {"id": "currents", "claim": "The CPG makes the fish robust to water currents (trained in still "
                "water; and trained in currents, where studied)", "rows": rows}

    def cost_of_transport(self):
        """Beyond the paper: the joints' positive work per metre."""
        if not self.have("target", CPG, "td3-nocpg"):
            return None
        return {"id": "cost_of_transport", "claim": "Beyond the paper: TD3-CPG swims at a lower cost of "
                "transport than TD3 without CPG",
                "rows": [self.compare("target", CPG, "td3-nocpg", "cost_of_transport_jpm_mean", False)]}

    def kappa(self):
        """Beyond the paper: the CPG's frequency modulated on the target task too (the td3-kappa learner); is
        the speed deficit against direct drive the fixed kappa = 1?"""
        if not self.have("target", KAPPA, "td3-nocpg", CPG):
            return None
        rows = [self.sooner("target", KAPPA, other) for other in ("td3-nocpg", CPG)]
        rows += [self.compare(p, KAPPA, other, "success_rate", True)
                 for p in ("target-hard", "target-current") for other in ("td3-nocpg", CPG)
                 if p in self.studies and {KAPPA, other} <= set(self.studies[p]["learners"])]
        return {"id": "kappa", "claim": "Beyond the paper: TD3-CPG that also sets the CPG's frequency (kappa, "
                "eq. 28) on the target task arrives as soon as TD3 without CPG, and generalises as well",
                "rows": rows}
