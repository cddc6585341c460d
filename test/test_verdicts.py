"""The paper's claims judged across seeds (evaluation/verdicts.py) on studies built here by hand: the
verdict follows the CI of the probability of improvement, the difference of IQMs is right, a claim
without its study is listed as missing, and the report renders every row with its verdict."""

import math

import pytest

from robofish_ros.evaluation import verdicts
from robofish_ros.evaluation.report_sections.claims import claims_section
from robofish_ros.evaluation.stats import iqm


def _learner(**metrics):
    return {"seeds": len(next(iter(metrics.values()))),
            **{k: {"iqm": iqm([v for v in vals if v is not None]) if any(v is not None for v in vals) else None,
                   "ci": [min((v for v in vals if v is not None), default=None),
                          max((v for v in vals if v is not None), default=None)],
                   "per_seed": vals} for k, vals in metrics.items()}}


def _study(protocol, **learners):
    return {"protocol": protocol, "protocol_seed": 0, "episodes": 100, "servo_envelope": 2, "learners": learners}


CPG = dict(success_rate=[1.0] * 5, arrival_time_mean_s=[14.5, 14.6, 14.4, 14.7, 14.5],
           cost_of_transport_jpm_mean=[1.42, 1.43, 1.41, 1.45, 1.44], biomimetic_rate=[None] * 5)
DIRECT = dict(success_rate=[1.0] * 5, arrival_time_mean_s=[8.8, 9.1, 8.6, 9.4, 8.9],
              cost_of_transport_jpm_mean=[4.3, 4.1, 4.5, 4.2, 4.4], biomimetic_rate=[0.09, 0.0, 0.12, 0.05, 0.2])


@pytest.mark.parametrize("lo,hi,want", [(0.6, 0.9, "supported"), (0.1, 0.4, "reversed"), (0.3, 0.7, "not supported"),
                                        (0.5, 0.5, "not supported"), (math.nan, 0.4, "not supported")])
def test_verdict_from_the_interval(lo, hi, want):
    assert verdicts.verdict(lo, hi) == want


def test_claims_on_hand_built_studies():
    current = _study("target-current", td3=_learner(success_rate=[0.62, 0.55, 0.7, 0.6, 0.58]),
                     **{"td3-nocpg": _learner(success_rate=[1.0, 1.0, 0.99, 1.0, 1.0])})
    hard = _study("target-hard", td3=_learner(success_rate=[0.3, 0.4, 0.35, 0.5, 0.45]),
                  ddpg=_learner(success_rate=[0.1, 0.2, 0.15, 0.05, 0.2]))
    V = verdicts.judge({"target": _study("target", td3=_learner(**CPG), **{"td3-nocpg": _learner(**DIRECT)}),
                        "target-hard": hard, "target-current": current}, resamples=2000)
    by = {c["id"]: c for c in V["claims"]}
    # success on target: every seed of both at 100 %: the protocol separates nothing
    success = {(r["protocol"], r["b"]): r for r in by["success"]["rows"]}
    assert success[("target", "td3-nocpg")]["verdict"] == "not supported"
    assert success[("target", "td3-nocpg")]["probability"] == 0.5
    # target-hard: every TD3 seed beats every DDPG seed
    assert success[("target-hard", "ddpg")]["probability"] == 1.0 and success[("target-hard", "ddpg")]["verdict"] == "supported"
    # arrival: direct drive is faster in every seed pair, by the IQMs' difference
    fast = by["faster"]["rows"][0]
    assert fast["verdict"] == "reversed" and fast["probability"] == 0.0
    assert fast["difference_s"] == pytest.approx(iqm(CPG["arrival_time_mean_s"]) - iqm(DIRECT["arrival_time_mean_s"]))
    assert fast["difference_ci"][0] <= fast["difference_s"] <= fast["difference_ci"][1]
    assert by["joint_motion"]["rows"][0]["verdict"] == "supported"  # direct drive's biomimetic rate well below a half
    assert by["currents"]["rows"][0]["verdict"] == "reversed"
    assert by["cost_of_transport"]["rows"][0]["verdict"] == "supported"  # lower is better: the CPG's
    # the learners not studied are named, not judged
    assert "target: td3, ddpg" in V["missing"] and "target-current: td3, ppo" in V["missing"]
    md = "\n".join(claims_section({"verdicts": V}))
    # reversed: arrival, currents, and success on target-current against direct drive (the same row twice)
    assert md.count("**reversed**") == 3 and "**supported**" in md and "2.113 s" in md
    assert "Not judged for want of a seeds study" in md
    assert "(14.50, 14.60, 14.40, 14.70, 14.50)" in md  # every seed's value in the cell


def test_no_study_no_section():
    assert verdicts.judge({})["claims"] == []
    assert claims_section({"verdicts": None}) == [] and claims_section({}) == []


def test_learners_trained_in_currents_are_judged_against_their_own_kind():
    sr = lambda *v: _learner(success_rate=list(v))
    current = _study("target-current", td3=sr(0.6, 0.7, 0.5), **{"td3-nocpg": sr(1.0, 1.0, 1.0),
                                                                   "td3-current": sr(0.99, 1.0, 0.98),
                                                                   "td3-nocpg-current": sr(0.9, 0.8, 0.85)})
    V = verdicts.judge({"target-current": current}, resamples=1000)
    by = {c["id"]: c for c in V["claims"]}
    pairs = [(r["a"], r["b"], r["verdict"]) for r in by["currents"]["rows"]]
    assert pairs == [("td3", "td3-nocpg", "reversed"), ("td3-current", "td3-nocpg-current", "supported")]
    assert ("td3-current", "td3-nocpg-current") in {(r["a"], r["b"]) for r in by["success"]["rows"]}
    assert not any("trained in currents" in m for m in V["missing"])  # they are studied here
    assert any("trained in currents" in m for m in verdicts.judge({"target-current": _study(
        "target-current", td3=sr(0.6), **{"td3-nocpg": sr(1.0)})})["missing"])


def test_the_kappa_variant_is_judged_against_direct_drive_and_its_own_fixed_kappa():
    """td3-kappa (kappa modulated on the target task): its arrival against TD3 without CPG and against TD3-CPG
    (lower is better, with the IQMs' difference), its success on the other protocols studied."""
    kappa = dict(CPG, arrival_time_mean_s=[12.6, 12.4, 12.9, 12.7, 12.5], success_rate=[1.0] * 5)
    target = _study("target", td3=_learner(**CPG), **{"td3-nocpg": _learner(**DIRECT), "td3-kappa": _learner(**kappa)})
    hard = _study("target-hard", td3=_learner(success_rate=[0.3, 0.4, 0.35, 0.5, 0.45]),
                  **{"td3-kappa": _learner(success_rate=[0.6, 0.7, 0.65, 0.8, 0.75]),
                     "td3-nocpg": _learner(success_rate=[0.9, 0.95, 0.92, 0.99, 0.97])})
    V = verdicts.judge({"target": target, "target-hard": hard}, resamples=2000)
    rows = {(r["protocol"], r["metric"], r["b"]): r for r in next(c for c in V["claims"] if c["id"] == "kappa")["rows"]}
    assert set(rows) == {("target", "arrival_time_mean_s", "td3-nocpg"), ("target", "arrival_time_mean_s", "td3"),
                         ("target-hard", "success_rate", "td3-nocpg"), ("target-hard", "success_rate", "td3")}
    slower = rows[("target", "arrival_time_mean_s", "td3-nocpg")]  # still slower than direct drive in every pair
    assert slower["verdict"] == "reversed" and slower["probability"] == 0.0
    assert slower["difference_s"] == pytest.approx(iqm(kappa["arrival_time_mean_s"]) - iqm(DIRECT["arrival_time_mean_s"]))
    sooner = rows[("target", "arrival_time_mean_s", "td3")]  # sooner than kappa = 1 in every pair
    assert sooner["verdict"] == "supported" and sooner["probability"] == 1.0 and sooner["difference_s"] < 0
    assert rows[("target-hard", "success_rate", "td3")]["verdict"] == "supported"
    assert rows[("target-hard", "success_rate", "td3-nocpg")]["verdict"] == "reversed"
    without = verdicts.judge({"target": _study("target", td3=_learner(**CPG), **{"td3-nocpg": _learner(**DIRECT)})})
    assert "kappa" not in {c["id"] for c in without["claims"]} and "target: td3-kappa, td3-nocpg, td3" in without["missing"]
