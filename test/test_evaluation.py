"""Protocols, per-episode metrics and the evaluate command."""

import json
import math

import numpy as np
import pytest

from robofish_ros.core.scenarios import Scenario
from robofish_ros.core import config, protocols
from robofish_ros.evaluation import metrics, runner
from robofish_ros.core.protocols import Protocol
from robofish_ros.control import PIDCPGPolicy


class ConstantPolicy:
    """Holds one action: lambda = 0 swims straight (a policy with no skill, for metric checks)."""

    direct = False
    obs_dim = None

    def __init__(self, value=0.0, act_dim=1, name="constant"):
        self.value, self.act_dim, self.name = value, act_dim, name

    def reset(self, n):
        pass

    def act(self, obs, info):
        return np.full((len(obs), self.act_dim), self.value)


def test_target_protocol_matches_table_1():
    pr = protocols.build("target", 0)
    counts = {g: pr.groups.count(g) for g in set(pr.groups)}
    assert counts == {"front": 50, "near_rear_right": 15, "near_rear_left": 15, "deep_rear_right": 10,
                      "deep_rear_left": 10}
    limits = {"front": (-90, 90), "near_rear_right": (-135, -90), "near_rear_left": (90, 135),
              "deep_rear_right": (-165, -135), "deep_rear_left": (135, 165)}
    for sc, g in zip(pr.scenarios, pr.groups):
        d = math.hypot(*sc.target)
        b = math.degrees(math.atan2(sc.target[1], sc.target[0]))
        assert 4.5 <= d <= 6.5 and limits[g][0] <= b <= limits[g][1]
        assert sc.start == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("name", protocols.PROTOCOLS)
def test_protocols_are_seeded_fresh_draws(name):
    a, b, c = protocols.build(name, 0), protocols.build(name, 0), protocols.build(name, 1)
    assert [s.target for s in a.scenarios] == [s.target for s in b.scenarios]
    assert a.noise_seeds == b.noise_seeds and a.noise_seeds != c.noise_seeds
    key = (lambda s: s.start) if name in ("random-start", "constant", "gust") else (lambda s: s.target)
    if name == "rect":
        key = lambda s: tuple(s.rects[0, :2])  # noqa: E731
    assert [key(s) for s in a.scenarios] != [key(s) for s in c.scenarios]
    assert len(a.head(5)) == 5 and a.head(5).scenarios[0].target == a.scenarios[0].target


def test_obstacle_protocol_geometry():
    circ = protocols.build("circle", 0)
    assert len(circ) == 100
    for sc in circ.scenarios:
        (cx, cy, r), = sc.circles
        tx, ty = sc.target
        # centre within 0.25 m of the straight path, between 35 % and 65 % along it
        along = (cx * tx + cy * ty) / math.hypot(tx, ty)
        across = abs(cx * ty - cy * tx) / math.hypot(tx, ty)
        assert 0.25 <= r <= 0.5 and across <= 0.25 + 1e-9 and 0.35 <= along / math.hypot(tx, ty) <= 0.65
    rect = protocols.build("rect", 0)
    assert len(rect) == 96 and rect.groups.count("scenario_1") == 12
    table7 = [(0.50, 0.60, 0.70), (0.50, 0.65, 0.70), (0.50, 0.60, 0.90), (0.50, 0.65, 0.90),
              (0.60, 0.70, 0.70), (0.60, 0.75, 0.70), (0.60, 0.70, 0.90), (0.60, 0.75, 0.90)]
    for sc, g in zip(rect.scenarios, rect.groups):
        s1, s2, gap = table7[int(g.split("_")[1]) - 1]
        (x1, y1, w1, h1, _), (x2, y2, w2, h2, _) = sc.rects
        assert (x1, x2) == pytest.approx((s1 * 5.5, s2 * 5.5))
        # bar 1 left, bar 2 right, leaving a lateral opening of exactly `gap`
        assert (y1 - h1 / 2) - (y2 + h2 / 2) == pytest.approx(gap)
    for kind in ("constant", "gust"):
        pr = protocols.build(kind, 0)
        assert len(pr) == 100 and all(s.target == (0.0, 0.0) for s in pr.scenarios)


def test_unknown_protocol_is_named():
    with pytest.raises(ValueError, match="unknown protocol 'tables'"):
        protocols.build("tables", 0)


def test_metrics_of_a_straight_swimmer():
    """lambda = 0: a target dead ahead is reached (path ~ distance), one behind times out."""
    pr = Protocol("t", "target", 0, [Scenario(target=(4.0, 0.0)), Scenario(target=(-4.0, 0.0))], ["a", "b"], [1, 2])
    res = runner.run(ConstantPolicy(), pr)
    ahead, behind = res.episodes
    assert ahead["success"] and not ahead["timeout"] and 8.0 < ahead["arrival_time_s"] < 14.0
    # swims straight: path ~ distance minus the goal radius, plus the yaw wobble
    assert 3.85 / 4.0 <= ahead["path_stretch"] < 1.02
    assert ahead["mean_speed_mps"] == pytest.approx(ahead["path_length_m"] / ahead["arrival_time_s"])
    assert behind["timeout"] and not behind["success"] and math.isnan(behind["arrival_time_s"])
    assert behind["end_time_s"] == pytest.approx(30.0)
    assert ahead["energy_proxy_m2ps"] > 0 and ahead["mean_abs_lambda"] == 0.0
    # traces stop when the episode ends
    k = int(round(ahead["arrival_time_s"] / res.control_period))
    assert np.isfinite(res.traces["x"][k - 1, 0]) and np.isnan(res.traces["x"][k:, 0]).all()
    s = runner.summarize(res)
    assert (s["successes"], s["timeouts"], s["success_rate"]) == (1, 1, 0.5)


def test_collision_is_a_failure():
    sc = Scenario(target=(5.0, 0.0), circles=np.array([[2.5, 0.0, 0.4]]))
    res = runner.run(ConstantPolicy(), Protocol("c", "obstacle", 0, [sc], ["c"], [3]))
    e = res.episodes[0]
    assert e["collision"] and not e["success"] and not e["safe_pass"]
    assert e["min_clearance_m"] <= 0.0 and e["end_time_s"] < 10.0


def test_station_metrics_without_current():
    """No current, lambda = 0: the fish swims out of the station, so the stay ratio is small but > 0."""
    pr = Protocol("s", "station", 0, [Scenario(target=(0.0, 0.0))], ["none"], [4])
    e = runner.run(ConstantPolicy(0.0, act_dim=2), pr).episodes[0]
    assert 0.0 < e["stay_ratio"] < 0.2 and e["distance_mean_m"] > 1.0 and not e["success"]


def test_sine_fit_and_saturation():
    t = np.arange(300) * 0.1
    assert metrics.sine_fit_r2(0.3 * np.sin(2 * np.pi * 1.4 * t + 0.4), 0.1) > 0.999
    assert metrics.sine_fit_r2(np.full(300, 0.5), 0.1) == 0.0
    noise = np.random.default_rng(0).standard_normal(300)
    assert metrics.sine_fit_r2(noise, 0.1) < 0.1
    sq = 0.5 * np.sign(np.sin(2 * np.pi * 0.4 * t))
    assert metrics.saturation_ratio(sq, 0.5, 0.95) == pytest.approx(1.0, abs=0.02)
    assert metrics.saturation_ratio(0.5 * np.sin(2 * np.pi * 1.4 * t), 0.5, 0.95) < 0.25


def test_pid_baseline_on_the_benchmark_head():
    pr = protocols.build("target", 0).head(20)
    s = runner.summarize(runner.run(PIDCPGPolicy(), pr))
    assert s["episodes"] == 20 and s["success_rate"] >= 0.7
    assert 10.0 < s["arrival_time_mean_s"] < 30.0 and s["path_stretch_mean"] >= 0.96


def test_evaluate_command_json(tmp_path, capsys):
    from robofish_ros.cli import main
    rc = main(["evaluate", "--protocol", "target", "--policy", "pid", "--episodes", "10", "--json",
               "--no-progress", "--out", str(tmp_path)])
    assert rc == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("protocol", "episodes", "success_rate", "wilson_ci", "collision_rate", "arrival_time_mean_s",
                "path_stretch_mean", "energy_proxy_mean", "min_clearance_mean_m"):
        assert key in res
    assert res["episodes"] == 10 and 0 <= res["wilson_ci"][0] <= res["success_rate"] <= res["wilson_ci"][1] <= 1
    assert (tmp_path / "episodes.csv").read_text().count("\n") == 11


def test_evaluate_errors_are_named(capsys):
    from robofish_ros.cli import main
    assert main(["evaluate", "--policy", "builtin:nope", "--no-progress"]) == 2
    assert "unknown builtin policy 'nope'" in capsys.readouterr().err
    assert main(["evaluate", "--policy", "/no/such/file.pt", "--no-progress"]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["evaluate", "--protocol", "circle", "--policy", "pid", "--no-progress"]) == 2
    assert "trained for task 'target', not 'obstacle'" in capsys.readouterr().err
    assert main(["evaluate", "--policy", "pid", "--episodes", "500", "--no-progress"]) == 2
    assert "has 100 episodes" in capsys.readouterr().err


def test_an_episode_does_not_depend_on_its_batch(tmp_path):
    """Episode 2 alone, in the first 3, or in all 100: identical metrics (network policy included)."""
    from robofish_ros.learning.policies import from_agent
    from robofish_ros.learning.td3 import TD3
    agent = TD3(12, 1, seed=5, meta={"task": "target"})
    pol = from_agent(agent)
    pr = protocols.build("target", 0)
    one = Protocol("target", "target", 0, pr.scenarios[2:3], pr.groups[2:3], pr.noise_seeds[2:3])
    a = runner.run(pol, one).episodes[0]
    b = runner.run(pol, pr.head(3)).episodes[2]
    c = runner.run(pol, pr).episodes[2]
    for k in ("end_time_s", "path_length_m", "energy_proxy_m2ps", "success"):
        assert a[k] == b[k] == c[k]


def test_compare_is_paired_and_consistent(capsys):
    from robofish_ros.cli import main
    assert main(["compare", "--protocol", "target", "--policies", "builtin:td3-target", "pid", "--json",
                 "--no-progress"]) == 0
    r = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    a, b = r["summaries"]
    c = r["comparisons"][0]
    # the discordant counts reconcile the two success counts exactly
    assert a["successes"] - b["successes"] == c["a_only"] - c["b_only"]
    assert c["both_solved"] == a["successes"] - c["a_only"]
    from robofish_ros.evaluation import stats
    assert c["mcnemar_p"] == pytest.approx(stats.mcnemar(c["a_only"], c["b_only"]))
    m = c["metrics"]["arrival_time_s"]
    assert m["bootstrap_ci"][0] <= m["mean_difference"] <= m["bootstrap_ci"][1]


def test_compare_needs_two_policies(capsys):
    from robofish_ros.cli import main
    assert main(["compare", "--policies", "pid", "--no-progress"]) == 2
    assert "at least two policies" in capsys.readouterr().err


@pytest.mark.slow
def test_report_regenerates(tmp_path):
    from robofish_ros.apps.report import generate
    path = generate(tmp_path, progress=False, tune_pid=False)
    text = path.read_text()
    for table in ("Table 2", "Table 3", "Table 4", "Table 5", "Table 6", "Table 7", "Table 9", "Joint motion"):
        assert table in text
    assert len(list((tmp_path / "figures").glob("*.png"))) >= 8
    # REPORT.md is the rendering of results.json alone
    from robofish_ros.apps.report import render_file
    assert render_file(tmp_path / "results.json").read_text() == text


def test_evaluate_station_json_and_plot(tmp_path, capsys):
    from robofish_ros.cli import main
    png = tmp_path / "station.png"
    assert main(["evaluate", "--protocol", "gust", "--policy", "builtin:td3-station", "--episodes", "4", "--json",
                 "--no-progress", "--plot", str(png)]) == 0
    r = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert r["protocol"] == "gust" and r["episodes"] == 4
    assert 0.0 <= r["stay_ratio_mean"] <= 1.0 and r["distance_mean_m"] > 0.0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_centre_of_mass_and_hull_clearance_of_a_straight_pass():
    """lambda = 0 past a circle 0.8 m beside the path: the CoM clearance is the closest approach
    of the CoM track to the circle (|y| - r, the track stays near y = 0), the hull clearance is
    smaller by at least the half width (the hull holds the CoM and the tail swings toward it)."""
    r, off = 0.3, 0.8
    sc = Scenario(target=(6.0, 0.0), circles=np.array([[3.0, off, r]]))
    res = runner.run(ConstantPolicy(), Protocol("c", "obstacle", 0, [sc], ["c"], [3]))
    e = res.episodes[0]
    x, y = res.traces["x"][:, 0], res.traces["y"][:, 0]
    live = np.isfinite(x)
    closest = float(np.min(np.hypot(x[live] - 3.0, y[live] - off)) - r)
    assert e["success"] and not e["collision"]
    assert e["min_com_clearance_m"] == pytest.approx(closest, abs=1e-12)
    assert 0.4 < e["min_com_clearance_m"] < off - r + 0.05
    half = runner._config.default().num("fish.geometry.body_half_width")
    assert e["min_clearance_m"] <= e["min_com_clearance_m"] - half + 1e-12
    s = runner.summarize(res)
    assert s["min_com_clearance_mean_m"] == pytest.approx(e["min_com_clearance_m"])
    # no obstacle: no clearance at all (NaN per episode, like the hull's)
    free = runner.run(ConstantPolicy(), Protocol("t", "target", 0, [Scenario(target=(4.0, 0.0))], ["a"], [1]))
    assert math.isnan(free.episodes[0]["min_com_clearance_m"]) and math.isnan(free.episodes[0]["min_clearance_m"])


def test_largest_joint_angle_is_reported_and_within_the_limit():
    """max_abs_theta_deg: the largest |theta| of either joint over an episode's control steps."""
    pr = Protocol("t", "target", 0, [Scenario(target=(4.0, 0.0)), Scenario(target=(-4.0, 0.0))], ["a", "b"], [1, 2])
    straight = runner.run(ConstantPolicy(0.0), pr)
    turning = runner.run(ConstantPolicy(1.0), pr)  # lambda_max held: the hardest turn
    for res in (straight, turning):
        for i, e in enumerate(res.episodes):
            th = np.abs(np.stack([res.traces["theta1"][:, i], res.traces["theta2"][:, i]]))
            assert e["max_abs_theta_deg"] == pytest.approx(math.degrees(np.nanmax(th)))
    lim = runner._config.default().num("fish.joints.angle_limit")
    knee = runner._config.default().num("fish.joints.soft_knee")
    assert straight.episodes[0]["max_abs_theta_deg"] < knee
    assert knee < turning.episodes[0]["max_abs_theta_deg"] < lim
    assert runner.summarize(turning)["max_abs_theta_deg"] == max(e["max_abs_theta_deg"] for e in turning.episodes)


def test_target_hard_protocol():
    """Beyond the paper: the benchmark's sectors at 6-8 m, a constant cross-current of 0.1-0.2 m/s at
    60-120 deg to the start-target line, and a 22 s limit that ends every episode by then."""
    from robofish_ros.core import layout
    pr = protocols.build("target-hard", 0)
    assert len(pr) == 100 and pr.task == "target" and pr.time_limit == 22.0
    assert {g: pr.groups.count(g) for g in set(pr.groups)}["front"] == 50
    sides = set()
    for sc in pr.scenarios:
        assert 6.0 <= math.hypot(*sc.target) <= 8.0
        assert sc.current[layout.CUR_KIND] == layout.CURRENT_CONSTANT and 0.1 <= sc.current[layout.CUR_SPEED] <= 0.2
        rel = math.degrees(sc.current[layout.CUR_DIR] - math.atan2(sc.target[1], sc.target[0]))
        rel = (rel + 180.0) % 360.0 - 180.0
        assert 60.0 - 1e-9 <= abs(rel) <= 120.0 + 1e-9
        sides.add(rel > 0)
    assert sides == {True, False}
    res = runner.run(ConstantPolicy(0.0), pr.head(6))
    assert all(e["end_time_s"] <= 22.0 + 1e-9 for e in res.episodes)
    assert any(e["timeout"] and e["end_time_s"] == pytest.approx(22.0) for e in res.episodes)
    # the recorded-states path ends episodes at the same limit
    assert runner.control_timing(runner._config.default(), 0.01, pr.time_limit)[2] == 220


@pytest.mark.parametrize("seed", [0, 1])
def test_target_current_protocol(seed):
    """The benchmark's 100 targets and noise seeds (the same draw as `target`, seed for
    seed), its 30 s limit, and per episode a constant current of 0.1-0.2 m/s at 60-120 deg to the
    start-target line, either side."""
    from robofish_ros.core import layout
    still, wet = protocols.build("target", seed), protocols.build("target-current", seed)
    assert len(wet) == 100 and wet.task == "target" and wet.time_limit is None
    assert wet.groups == still.groups and wet.noise_seeds == still.noise_seeds
    rels, speeds = [], []
    for a, b in zip(still.scenarios, wet.scenarios):
        assert a.start == b.start and a.target == b.target
        assert a.current[layout.CUR_KIND] == layout.CURRENT_NONE
        assert b.current[layout.CUR_KIND] == layout.CURRENT_CONSTANT and 0.1 <= b.current[layout.CUR_SPEED] <= 0.2
        rel = math.degrees(b.current[layout.CUR_DIR] - math.atan2(b.target[1], b.target[0]))
        rels.append((rel + 180.0) % 360.0 - 180.0)
        speeds.append(b.current[layout.CUR_SPEED])
    assert all(60.0 - 1e-9 <= abs(r) <= 120.0 + 1e-9 for r in rels)
    assert any(r > 0 for r in rels) and any(r < 0 for r in rels)
    assert len(set(speeds)) == 100  # one draw per episode
    # a fresh seed, fresh water (and targets); the same seed, the same protocol
    other = protocols.build("target-current", seed + 1)
    assert [s.current.tolist() for s in other.scenarios] != [s.current.tolist() for s in wet.scenarios]
    assert [s.current.tolist() for s in protocols.build("target-current", seed).scenarios] == \
        [s.current.tolist() for s in wet.scenarios]
    # the water acts: the same episodes with the same actions end elsewhere than in still water
    a, b = runner.run(ConstantPolicy(0.0), still.head(2)), runner.run(ConstantPolicy(0.0), wet.head(2))
    assert all(x["end_time_s"] <= 30.0 + 1e-9 for x in b.episodes)
    assert not np.allclose(a.traces["y"][20], b.traces["y"][20])  # 2 s in: every episode still swims


@pytest.mark.parametrize("spec", ["builtin:td3-target", "builtin:td3nocpg-target"])
def test_joint_figures_from_recorded_states_equal_the_live_run(spec):
    """bag-eval's path (recorded control-step states, each period replayed) gives every joint figure of
    the live evaluation; the figures are finite and the direct-drive ones far larger."""
    from robofish_ros.control import load_policy
    from robofish_ros.core.tasks import BatchTask

    pr = protocols.build("target-hard", 0).head(2)  # with cross-currents: the replay must use them
    pol = load_policy(spec, task=pr.task)
    task = BatchTask(pr.task, len(pr), direct=pol.direct, episode_time=pr.time_limit)
    for i, (sc, seed) in enumerate(zip(pr.scenarios, pr.noise_seeds)):
        task.reset_one(i, seed=seed, scenario=sc)
    obs, info = task.reset_obs(np.arange(len(pr)))
    pol.reset(len(pr))
    rec = [{"t": [0.0], "S": [task.S[i].copy()], "INP": [task.INP[i].copy()]} for i in range(len(pr))]
    alive = np.ones(len(pr), bool)
    for _ in range(task.max_steps):
        obs, _, term, trunc, info = task.step(pol.act(obs, info), active=alive)
        for i in np.flatnonzero(alive):
            rec[i]["t"].append(task.T[i])
            rec[i]["S"].append(task.S[i].copy())
            rec[i]["INP"].append(task.INP[i].copy())
        alive &= ~(term | trunc)
        if not alive.any():
            break
    replayed = runner.result_from_states(pr, spec, rec, direct=pol.direct)
    live = runner.run(load_policy(spec, task=pr.task), pr)
    for a, b in zip(replayed.episodes, live.episodes):
        for key in metrics.JOINT_KEYS:
            assert math.isfinite(b[key]), key
            assert a[key] == pytest.approx(b[key], rel=1e-12, abs=1e-15), key
    peak1, peak2 = live.episodes[0]["peak_speed_theta1_dps"], live.episodes[0]["peak_speed_theta2_dps"]
    if pol.direct:
        # the torque-limited servo: direct drive runs into its envelope (the stall torque, joint 2 past its
        # no-load speed when link 1's swing drives it faster than its motor brakes) where the CPG stays far
        # below (~230 / ~300 deg/s), and never outside it
        w0 = config.default().num("fish.joint_actuator.no_load_speed")
        stall = config.default().num("fish.joint_actuator.stall_torque")
        e = live.episodes[0]
        assert 280 < peak1 < w0 and 0.95 * w0 < peak2 < 1.2 * w0
        assert 0.99 * stall < max(e["peak_torque_theta1_nm"], e["peak_torque_theta2_nm"]) <= stall
        assert e["over_envelope_theta1"] == 0.0 and e["over_envelope_theta2"] == 0.0
    else:
        assert 150 < peak1 < 260 and 150 < peak2 < 400
