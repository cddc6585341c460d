"""The robustness table: each perturbation changes what it says and nothing
else, the delay really delays, the noise really triples, the paired statistics match hand counts,
and a tiny end-to-end run writes the JSON it claims."""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from robofish_ros.cli import main
from robofish_ros.control import load_policy
from robofish_ros.core import config as _config
from robofish_ros.core import currents
from robofish_ros.core import params
from robofish_ros.core import protocols
from robofish_ros.core.scenarios import Scenario
from robofish_ros.core.sensor import RangeSensor
from robofish_ros.core.tasks import BatchTask
from robofish_ros.evaluation import robustness
from robofish_ros.evaluation import runner, stats

CFG = _config.default()


def _flat(node, prefix=""):
    out = {}
    for k, v in node.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def _differing(a: _config.Config, b: _config.Config) -> dict:
    fa, fb = _flat(a.values), _flat(b.values)
    assert fa.keys() == fb.keys()
    return {k: (fa[k], fb[k]) for k in fa if fa[k] != fb[k]}


# the packed parameters each config key reaches (an independent list, written out here)
P_OF = {"fish.inertia.added_mass_surge": params.P_M11, "fish.inertia.added_mass_sway": params.P_M22,
        "fish.inertia.added_yaw_inertia": params.P_M33, "fish.damping.surge_linear": params.P_DU,
        "fish.damping.surge_quadratic": params.P_DUU, "fish.damping.sway_linear": params.P_DV,
        "fish.damping.sway_quadratic": params.P_DVV, "fish.damping.yaw_linear": params.P_DR,
        "fish.damping.yaw_quadratic": params.P_DRR, "cpg.oscillator.tau": params.P_TAU0,
        "fish.joint_actuator.stall_torque": params.P_ACT_STALL, "fish.joint_actuator.envelope": params.P_ACT_ON,
        "fish.joint_actuator.no_load_speed": params.P_ACT_NO_LOAD}
EXPECTED = {  # perturbation -> {config key: factor} it must apply, and nothing else
    "added-mass-20": {k: 0.8 for k in list(P_OF)[:3]}, "added-mass+20": {k: 1.2 for k in list(P_OF)[:3]},
    "hull-drag-30": {k: 0.7 for k in list(P_OF)[3:9]}, "hull-drag+30": {k: 1.3 for k in list(P_OF)[3:9]},
    "cpg-tau-10": {"cpg.oscillator.tau": 0.9}, "cpg-tau+10": {"cpg.oscillator.tau": 1.1},
    "range-noise-x3": {"sensor.range_sensor.noise_std": 3.0}, "stall-torque-30": {"fish.joint_actuator.stall_torque": 0.7},
    "delay-1": {}, "current-0.10": {}, "servo-envelope": {}, "servo-weak-class": {},
}
# perturbation -> {config key: the value it must set} (the weaker servo class: HS-5646WP at 7.4 V as quoted)
EXPECTED_VALUES = {"servo-weak-class": {"fish.joint_actuator.stall_torque": 1.265,
                                        "fish.joint_actuator.no_load_speed": 333.3}}
NEEDS_ENVELOPE = ("stall-torque-30", "servo-envelope", "servo-weak-class")


def test_every_declared_perturbation_is_checked_here():
    assert set(EXPECTED) == set(robustness.BY_NAME)
    for p in robustness.PERTURBATIONS:
        assert p.reason and p.unit and p.label


@pytest.mark.parametrize("envelope", [0, 1, 2])
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_a_perturbation_changes_exactly_its_fields_by_its_factor(name, envelope):
    base = CFG.override("fish.joint_actuator.envelope", envelope)
    p = robustness.BY_NAME[name]
    pert = robustness.perturbed_config(p, base)
    diff = _differing(base, pert)
    want = dict(EXPECTED[name])
    values = EXPECTED_VALUES.get(name, {})
    # a weaker servo means nothing without the torque-speed envelope: it switches it on where it is
    # off, and keeps the torque-limited servo (envelope 2) where that is the model
    forced_on = name in NEEDS_ENVELOPE and envelope == 0
    expected_keys = set(want) | set(values) | ({"fish.joint_actuator.envelope"} if forced_on else set())
    assert set(diff) == expected_keys
    for key, factor in want.items():
        old, new = diff[key]
        assert new == pytest.approx(old * factor, rel=1e-15)
    for key, value in values.items():
        assert diff[key][1] == value
    assert int(pert["fish.joint_actuator.envelope"]) == (max(1, envelope) if name in NEEDS_ENVELOPE else envelope)
    # the packed parameters: exactly the slots these keys reach move
    Pb, Pp = params.pack(base), params.pack(pert)
    moved = set(np.flatnonzero(Pb != Pp))
    assert moved == {P_OF[k] for k in expected_keys if k in P_OF}
    for key, factor in want.items():
        if key in P_OF and not key.startswith("fish.inertia"):
            assert Pp[P_OF[key]] == pytest.approx(Pb[P_OF[key]] * factor, rel=1e-15)
        elif key.startswith("fish.inertia"):  # M = rigid + added: only the added part scales
            assert Pp[P_OF[key]] - Pb[P_OF[key]] == pytest.approx((factor - 1.0) * base.num(key), rel=1e-12)
    if forced_on:
        assert (Pb[params.P_ACT_ON], Pp[params.P_ACT_ON]) == (0.0, 1.0)


def test_range_noise_x3_triples_the_readings_deviation():
    pert = robustness.perturbed_config(robustness.BY_NAME["range-noise-x3"], CFG)
    assert RangeSensor.from_config(pert).noise_std == pytest.approx(3 * RangeSensor.from_config(CFG).noise_std)
    sc = Scenario(start=(0.0, 0.0, 0.0), target=(5.0, 0.0), circles=np.array([[2.0, 0.2, 0.6]]),
                  rects=np.array([[1.0, 1.5, 0.4, 2.0, 0.0]]))
    dev = {}
    for name, cfg in (("base", CFG), ("x3", pert)):
        task = BatchTask("obstacle", 1, cfg=cfg)
        task.reset_one(0, seed=123, scenario=sc)
        _, extra = task.observe()  # the same generator state: the same standard-normal draws
        S = task.S
        true = task.sensor.true_ranges(S[:, 0], S[:, 1], S[:, 2], task.circles, task.cmask, task.rects, task.rmask)
        dev[name] = (extra["beams"] - true)[0]
        hit = true[0] < task.sensor.max_range - 0.5  # beams that see an obstacle (not clipped at the range)
    assert hit.sum() >= 3
    np.testing.assert_allclose(dev["x3"][hit], 3.0 * dev["base"][hit], atol=2e-6)
    assert np.abs(dev["base"][hit]).max() > 1e-3  # there is noise to triple


class _Recorder:
    """A policy that records what it is shown and always swims straight."""
    name, task, direct, act_dim, obs_dim = "recorder", "target", False, 1, None

    def __init__(self):
        self.seen = []

    def reset(self, n):
        self.n = n

    def act(self, obs, info):
        self.seen.append((np.array(obs), np.array(info["heading_error"]), np.array(info["t"])))
        return np.zeros((self.n, 1))


class _Spy(_Recorder):
    def __init__(self, inner):
        super().__init__()
        self.inner = inner

    def reset(self, n):
        super().reset(n)
        self.inner.reset(n)

    def act(self, obs, info):
        super().act(obs, info)
        return self.inner.act(obs, info)


def test_delay_shows_the_policy_the_observation_of_one_period_ago():
    pr = protocols.build("target", 0, CFG).head(2)
    inner = _Recorder()
    outer = _Spy(robustness.DelayedPolicy(inner, 1))
    res = runner.run(outer, pr, CFG)
    k = len(outer.seen)
    assert k > 10 and len(inner.seen) == k
    # step 0: nothing older exists, the reset's observation; step j: the runner's observation of step j - 1
    np.testing.assert_array_equal(inner.seen[0][0], outer.seen[0][0])
    for j in range(1, k):
        for a, b in zip(inner.seen[j], outer.seen[j - 1]):
            np.testing.assert_array_equal(a, b)
    period = CFG.num("tasks.control.period")
    assert inner.seen[5][2] == pytest.approx(outer.seen[5][2] - period)  # the info's clock: one period behind
    assert not np.array_equal(inner.seen[5][0], outer.seen[5][0])  # the observations do move
    assert len(res.episodes) == 2


def test_current_replaces_only_the_scenarios_current():
    pr = protocols.build("target", 0, CFG).head(5)
    before = [sc.current.copy() for sc in pr.scenarios]
    p = robustness.BY_NAME["current-0.10"]
    pp = robustness.perturbed_protocol(p, pr)
    want = currents.make("constant", robustness.CURRENT_SPEED, math.radians(robustness.CURRENT_DIRECTION))
    for a, b, old in zip(pr.scenarios, pp.scenarios, before):
        np.testing.assert_array_equal(b.current, want)
        np.testing.assert_array_equal(a.current, old)  # the nominal protocol is untouched
        assert (a.start, a.target) == (b.start, b.target)
    assert (pp.groups, pp.noise_seeds, pp.time_limit) == (pr.groups, pr.noise_seeds, pr.time_limit)
    assert robustness.perturbed_protocol(robustness.BY_NAME["delay-1"], pr) is pr
    assert robustness.perturbed_config(robustness.BY_NAME["current-0.10"], CFG) is CFG


def test_not_applicable_says_why():
    nocpg = load_policy("builtin:td3nocpg-target", task="target", cfg=CFG)
    pid = load_policy("pid", task="target", cfg=CFG)
    tau = robustness.BY_NAME["cpg-tau+10"]
    assert "direct joint drive" in robustness.not_applicable(tau, nocpg, "target", CFG)
    assert robustness.not_applicable(tau, pid, "target", CFG) is None
    assert "range beams" in robustness.not_applicable(robustness.BY_NAME["range-noise-x3"], pid, "target", CFG)
    assert robustness.not_applicable(robustness.BY_NAME["range-noise-x3"], pid, "obstacle", CFG) is None
    env = robustness.BY_NAME["servo-envelope"]
    on = CFG.override("fish.joint_actuator.envelope", 1)
    assert robustness.not_applicable(env, pid, "target", on) is not None
    assert robustness.not_applicable(env, pid, "target", CFG.override("fish.joint_actuator.envelope", 2)) is not None
    assert robustness.not_applicable(env, pid, "target", CFG.override("fish.joint_actuator.envelope", 0)) is None


def _fake(success, arrival):
    return SimpleNamespace(episodes=[{"success": bool(s), "arrival_time_s": a if s else math.nan}
                                     for s, a in zip(success, arrival)])


def test_paired_counts_and_exact_mcnemar_by_hand():
    base = _fake([1, 1, 1, 0, 0, 1, 1], [10, 11, 12, 0, 0, 13, 14])
    pert = _fake([0, 0, 1, 0, 1, 0, 1], [0, 0, 15, 0, 9, 0, 14.5])
    r = robustness.paired(base, pert)
    assert (r["nominal_only"], r["perturbed_only"], r["both_solved"]) == (3, 1, 2)
    assert r["mcnemar_exact_p"] == pytest.approx(2 * 5 / 16)  # 2 P(Binom(4, 1/2) <= 1) = 0.625
    assert r["arrival_change_median_s"] == pytest.approx((3.0 + 0.5) / 2)  # episodes 2 and 6: +3, +0.5
    r = robustness.paired(base, base)
    assert (r["nominal_only"], r["perturbed_only"], r["mcnemar_exact_p"]) == (0, 0, 1.0)
    # 8 discordant, all one way: 2 / 2^8
    r = robustness.paired(_fake([1] * 8 + [0], [10] * 9), _fake([0] * 9, [0] * 9))
    assert r["mcnemar_exact_p"] == pytest.approx(2 / 256)
    with pytest.raises(ValueError):
        robustness.paired(base, _fake([1], [1]))


def test_unknown_perturbation_is_refused():
    with pytest.raises(ValueError, match="unknown perturbation 'mass'"):
        robustness.by_name(["mass"])
    with pytest.raises(SystemExit) as e:
        main(["robustness", "--perturbations", "mass"])
    assert e.value.code == 2


def test_tiny_end_to_end_run_writes_the_table(tmp_path, capsys):
    out, fig = tmp_path / "r.json", tmp_path / "figures" / "r.png"
    code = main(["robustness", "--policy", "pid", "--perturbations", "hull-drag+30", "cpg-tau-10", "--episodes", "2",
                 "--save", str(out), "--plot", str(fig), "--no-progress", "--json"])
    assert code == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    t = json.loads(out.read_text())
    assert printed["rows"] == t["rows"]
    assert (t["protocol"], t["seed"], t["episodes"]) == ("target", 0, 2)
    assert [p["name"] for p in t["perturbations"]] == ["hull-drag+30", "cpg-tau-10"]
    tau = t["perturbations"][1]["config"]["cpg.oscillator.tau"]
    assert tau["to"] == pytest.approx(0.9 * tau["from"]) and tau["from"] == CFG.num("cpg.oscillator.tau")
    assert [(r["controller"], r["perturbation"]) for r in t["rows"]] == [
        ("PID-CPG", "nominal"), ("PID-CPG", "hull-drag+30"), ("PID-CPG", "cpg-tau-10")]
    # the nominal row is what `evaluate` measures on the same episodes
    pr = protocols.build("target", 0, CFG).head(2)
    ref = runner.run(load_policy("pid", cfg=CFG), pr, CFG)
    nom = t["rows"][0]
    assert nom["successes"] == sum(e["success"] for e in ref.episodes)
    for r in t["rows"]:
        assert 0 <= r["successes"] <= 2 and r["wilson_ci"] == pytest.approx(list(stats.wilson(r["successes"], 2)))
    for r in t["rows"][1:]:
        assert r["nominal_only"] + r["perturbed_only"] <= 2 and 0 < r["mcnemar_exact_p"] <= 1
    # a faster CPG (tau -10 %) beats faster: the fish that arrive, arrive sooner
    if t["rows"][2]["both_solved"]:
        assert t["rows"][2]["arrival_change_median_s"] < 0
    assert t["figure"] == "figures/r.png" and fig.stat().st_size > 10_000
    assert "--perturbations hull-drag+30 cpg-tau-10" in t["command"]


def _table(worse_p=0.001):
    """A hand-made robustness table: two controllers, two perturbations (one n/a for the second)."""
    cfg_tau = {"cpg.oscillator.tau": {"from": 0.105, "to": 0.1155, "unit": "s"}}
    def row(c, p, k, arr, **kw):
        return {"controller": c, "perturbation": p, "episodes": 100, "successes": k, "success_rate": k / 100,
                "wilson_ci": list(stats.wilson(k, 100)), "timeouts": 100 - k, "collisions": 0,
                "arrival_median_s": arr, "arrival_mean_s": arr, **kw}
    return {"protocol": "target", "seed": 0, "episodes": 100, "task": "target",
            "arrival_statistic": "median over the successful episodes (arrival_mean_s: their mean)",
            "nominal": {"envelope": 1, "control_period_s": 0.1},
            "controllers": [{"name": "TD3-CPG", "spec": "builtin:td3-target", "direct": False},
                            {"name": "TD3 (no CPG)", "spec": "builtin:td3nocpg-target", "direct": True}],
            "perturbations": [{"name": "cpg-tau+10", "label": "CPG τ +10 %", "unit": "x1.1", "reason": "clock",
                               "config": cfg_tau, "delay_steps": 0, "current": None, "needs": "cpg", "reference": None},
                              {"name": "delay-1", "label": "observation delay 1 period", "unit": "1 period",
                               "reason": "late", "config": {}, "delay_steps": 1, "current": None, "needs": None,
                               "reference": None}],
            "rows": [row("TD3-CPG", "nominal", 99, 14.6),
                     row("TD3-CPG", "cpg-tau+10", 97, 16.0, nominal_only=2, perturbed_only=0, both_solved=97,
                         mcnemar_exact_p=0.5, arrival_change_median_s=1.4),
                     row("TD3-CPG", "delay-1", 80, 15.0, nominal_only=19, perturbed_only=0, both_solved=80,
                         mcnemar_exact_p=worse_p, arrival_change_median_s=0.4),
                     row("TD3 (no CPG)", "nominal", 100, 7.8),
                     {"controller": "TD3 (no CPG)", "perturbation": "cpg-tau+10",
                      "not_applicable": "direct joint drive: the CPG drives no joint"},
                     row("TD3 (no CPG)", "delay-1", 100, 11.4, nominal_only=0, perturbed_only=0, both_solved=100,
                         mcnemar_exact_p=1.0, arrival_change_median_s=3.6)],
            "command": "robofish robustness --protocol target --seed 0", "figure": "figures/robustness.png"}


def test_the_report_section_follows_the_table():
    from robofish_ros.evaluation.report_sections.robustness import robustness_section
    md = "\n".join(robustness_section({"robustness": _table()}))
    assert "| nominal | **99** [95, 100] · 14.6 s | **100** [96, 100] · 7.8 s |" in md
    assert "| CPG τ +10 % | **97** [92, 99] · 16.0 s · p 0.5 | n/a |" in md
    assert "worse: TD3-CPG under observation delay 1 period (19/0, p 0.001)." in md
    assert "Largest loss of success: TD3-CPG under observation delay 1 period, 80 % against 99 % nominal" in md
    assert "Largest slow-down: TD3 (no CPG) under observation delay 1 period, 3.60 s (median paired change of " \
        "arrival over the 100 episodes both runs solved)." in md
    assert "`cpg.oscillator.tau` 0.105 → 0.1155 s" in md and "(0.1 s) ago" in md
    assert "![Robustness" in md and "figures/robustness.png" in md and "envelope` is off" not in md
    quiet = "\n".join(robustness_section({"robustness": _table(worse_p=0.2)}))
    assert "McNemar separates no perturbed run from its nominal run at p < 0.05." in quiet
    assert robustness_section({}) == []


def test_render_only_picks_up_the_table_beside_the_results(tmp_path):
    from pathlib import Path

    from robofish_ros.apps.report import render_file
    fixture = Path(__file__).parent / "fixtures" / "report_results.json"
    (tmp_path / "results.json").write_text(fixture.read_text())
    assert "## Robustness" not in render_file(tmp_path / "results.json").read_text()
    (tmp_path / "robustness.json").write_text(json.dumps(_table()))
    other = {**_table(), "protocol": "circle"}
    (tmp_path / "robustness-circle.json").write_text(json.dumps(other))
    md = render_file(tmp_path / "results.json").read_text()
    assert md.index("under changes they were not trained on (target,") < md.index("not trained on (circle,")
