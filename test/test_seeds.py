"""Many seeds per learner: IQM and stratified-bootstrap CIs across seeds, the arrival profile, the command."""

import json
import math

import numpy as np
import pytest

from robofish_ros.evaluation import stats
from robofish_ros.evaluation.seeds import summarize_learner


def _row(seed, success, arrivals):
    ok = [a for a in arrivals if a is not None]
    return {"seed": seed, "success_rate": success, "arrival_time_mean_s": float(np.mean(ok)) if ok else None,
            "path_stretch_mean": 1.1 + 0.01 * seed, "episodes": len(arrivals), "arrival_times_s": arrivals}


def test_summary_across_seeds():
    rows = [_row(0, 1.0, [10.0, 12.0]), _row(1, 0.5, [11.0, None]), _row(2, 1.0, [9.0, 14.0]),
            _row(3, 0.0, [None, None]), _row(4, 1.0, [10.0, 10.0])]
    s = summarize_learner(rows, resamples=300, seed=0, time_limit=30.0)
    assert s["seeds"] == 5
    assert s["success_rate"]["iqm"] == pytest.approx(stats.iqm([1.0, 0.5, 1.0, 0.0, 1.0]))
    assert s["success_rate"]["per_seed"] == [1.0, 0.5, 1.0, 0.0, 1.0]
    # a seed that never arrived has no arrival time; the IQM is over the four that did
    assert s["arrival_time_mean_s"]["per_seed"][3] is None
    assert s["arrival_time_mean_s"]["iqm"] == pytest.approx(stats.iqm([11.0, 11.0, 11.5, 10.0]))
    lo, hi = s["path_stretch_mean"]["ci"]
    assert lo <= s["path_stretch_mean"]["iqm"] <= hi
    p = s["profile"]
    tau = np.array(p["tau_s"])
    assert tau[0] == 0.0 and tau[-1] == 30.0
    # at the time limit the profile is the mean success rate over seeds; at 10 s: 1/2, 0, 1/2, 0, 1 of episodes
    assert p["fraction"][-1] == pytest.approx(np.mean([1.0, 0.5, 1.0, 0.0, 1.0]))
    k10 = int(np.argmin(np.abs(tau - 10.0)))
    assert p["fraction"][k10] == pytest.approx(np.mean([0.5, 0.0, 0.5, 0.0, 1.0]))
    assert len(p["lo"]) == len(p["hi"]) == len(p["fraction"]) == len(tau)
    assert all(a <= f + 1e-12 and f <= b + 1e-12 for a, f, b in zip(p["lo"], p["fraction"], p["hi"]))
    assert np.all(np.diff(p["fraction"]) >= 0)
    # only seed 0 arrives by 9.5 s: its bootstrap band must reach above 0 there (seed 0 is resampled too)
    k9 = int(np.argmin(np.abs(tau - 9.5)))
    early = [_row(0, 1.0, [9.0, 9.0])] + [_row(s, 1.0, [20.0, 20.0]) for s in (1, 2, 3, 4)]
    pe = summarize_learner(early, resamples=300, seed=0, time_limit=30.0)["profile"]
    assert pe["fraction"][k9] == pytest.approx(0.2) and pe["hi"][k9] >= 0.4 and pe["lo"][k9] == 0.0


def test_seeds_command_over_sweep_tables(tmp_path, capsys):
    """Two 'learners' from two sweep tables (the PID with its gains, as a policy spec) on the first
    episodes of the benchmark; a table without policies is one clear error."""
    from robofish_ros.cli import main

    for name, rows in (("a", [{"task": "target", "algo": "pid", "tag": "", "seed": s, "policy": "pid"} for s in (0, 1)]),
                       ("b", [{"task": "target", "algo": "constant", "tag": "", "seed": 0, "policy": "pid"}])):
        (tmp_path / name).mkdir()
        (tmp_path / name / "sweep.json").write_text(json.dumps({"runs": rows}))
    out = tmp_path / "seeds.json"
    png = tmp_path / "profile.png"
    rc = main(["seeds", "--sweeps", str(tmp_path / "a"), str(tmp_path / "b"), "--episodes", "3", "--save", str(out),
               "--plot", str(png), "--no-progress", "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(res["learners"]) == {"pid", "constant"} and res["episodes"] == 3
    run0 = res["learners"]["pid"]["runs"][0]
    assert res["learners"]["pid"]["seeds"] == 2 and len(run0["arrival_times_s"]) == 3 and run0["episodes"] == 3
    # an arrival time exactly for each successful episode
    assert sum(a is not None for a in run0["arrival_times_s"]) == round(3 * run0["success_rate"])
    assert json.loads(out.read_text())["learners"]["pid"]["success_rate"]["per_seed"] == \
        res["learners"]["pid"]["success_rate"]["per_seed"]
    assert png.stat().st_size > 10_000
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "sweep.json").write_text(json.dumps({"runs": [{"task": "target", "algo": "td3", "seed": 3,
                                                                     "policy": None, "error": "boom"}]}))
    rc = main(["seeds", "--sweeps", str(tmp_path / "c"), "--no-progress", "--json"])
    err = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 2 and "td3 seed 3 has no policy (boom)" in err["error"]
    assert not math.isnan(res["learners"]["pid"]["success_rate"]["iqm"])


def test_learners_are_compared_pairwise_by_probability_of_improvement():
    from robofish_ros.evaluation.seeds import COMPARED, compare_learners

    def learner(success, arrival, cot):
        return {"success_rate": {"per_seed": success}, "arrival_time_mean_s": {"per_seed": arrival},
                "cost_of_transport_jpm_mean": {"per_seed": cot}}

    L = {"a": learner([1.0, 0.9, 1.0], [14.0, 15.0, 14.5], [1.4, 1.5, 1.4]),
         "b": learner([0.5, 0.6, None], [9.0, 9.5, None], [4.3, 4.4, None])}
    out = compare_learners(L, 2000, 0)
    assert set(out) == {"a vs b", "b vs a"} and set(out["a vs b"]) == set(COMPARED)
    assert out["a vs b"]["success_rate"]["probability"] == 1.0  # every seed of a beats every seed of b
    assert out["a vs b"]["arrival_time_mean_s"]["probability"] == 0.0  # b arrives sooner: lower is better
    assert out["a vs b"]["cost_of_transport_jpm_mean"]["probability"] == 1.0
    for k in COMPARED:
        assert out["a vs b"][k]["probability"] + out["b vs a"][k]["probability"] == pytest.approx(1.0)


@pytest.mark.parametrize("study,learner,index", [("seeds-target-hard.json", "td3", 2),
                                                  ("seeds-target-current.json", "ddpg-current", 3),
                                                  ("seeds.json", "td3-kappa", 1)])
def test_a_committed_seed_file_gives_its_studys_figures_on_todays_model(study, learner, index):
    """Anyone can re-evaluate the studies from the committed files: one seed's policy, on the study's protocol
    and seed, gives the study's numbers exactly (the model has not moved under the files)."""
    from pathlib import Path

    from robofish_ros.control import load_policy
    from robofish_ros.core import config, protocols
    from robofish_ros.evaluation.seeds import seed_result

    root = Path(__file__).resolve().parents[1]
    S = json.loads((root / "reports" / study).read_text())
    run = S["learners"][learner]["runs"][index]
    protocol = protocols.build(S["protocol"], S["protocol_seed"])
    assert S["episodes"] == len(protocol)
    got = seed_result(load_policy(root / run["policy"]), protocol, config.default())
    for key in ("success_rate", "arrival_time_mean_s", "cost_of_transport_jpm_mean", "arrival_times_s"):
        assert got[key] == run[key], key
