"""Straight-swim times in a constant current (evaluation.reach): the closed forms, a brute-force search over
headings, and the report's per-episode target-hard table built from them."""

import math

import numpy as np
import pytest

from robofish_ros.core import currents
from robofish_ros.evaluation import reach


def test_closed_forms():
    start, target, w = (0.0, 0.0, 0.0), (6.0, 0.0), 0.5
    still = currents.make("none")
    assert reach.straight_swim_time(start, target, still, w) == pytest.approx(12.0)
    assert reach.straight_swim_time(start, target, still, w, goal_radius=1.0) == pytest.approx(10.0)
    head = currents.make("constant", 0.2, math.pi)  # flows toward -x, against the swim
    assert reach.straight_swim_time(start, target, head, w) == pytest.approx(6.0 / 0.3)
    follow = currents.make("constant", 0.2, 0.0)
    assert reach.straight_swim_time(start, target, follow, w) == pytest.approx(6.0 / 0.7)
    across = currents.make("constant", 0.3, math.pi / 2)
    assert reach.straight_swim_time(start, target, across, w) == pytest.approx(6.0 / 0.4)  # sqrt(0.25 - 0.09)
    assert reach.straight_swim_time(start, target, currents.make("constant", 0.6, math.pi / 2), w) == math.inf
    assert reach.straight_swim_time(start, target, currents.make("constant", 0.6, math.pi), w) == math.inf
    assert reach.cross_component(start, target, across) == pytest.approx((0.0, 0.3), abs=1e-12)
    with pytest.raises(ValueError, match="speed must be a positive"):
        reach.straight_swim_time(start, target, still, 0.0)
    with pytest.raises(ValueError, match="only still water or a constant current"):
        reach.straight_swim_time(start, target, currents.make("gust", 0.3, 0.0), w)


def _brute_force(start, target, speed, direction, w):
    """Search the heading: of the headings whose ground velocity points along the line (no drift off it),
    the one that makes the most ground along it, by bisection on the cross-line speed in each bracket."""
    g = np.subtract(target, start[:2])
    distance = float(np.hypot(*g))
    g = g / distance
    n = np.array([-g[1], g[0]])
    c = speed * np.array([math.cos(direction), math.sin(direction)])

    def ground(h):
        return w * np.array([math.cos(h), math.sin(h)]) + c

    hs = np.linspace(-math.pi, math.pi, 3601)
    cross = np.array([ground(h) @ n for h in hs])
    best = -math.inf
    for k in np.flatnonzero(np.sign(cross[:-1]) != np.sign(cross[1:])):
        lo, hi = hs[k], hs[k + 1]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if np.sign(ground(mid) @ n) == np.sign(ground(lo) @ n) else (lo, mid)
        best = max(best, float(ground(0.5 * (lo + hi)) @ g))
    return distance / best if best > 0 else math.inf


def test_agrees_with_a_search_over_headings():
    rng = np.random.default_rng(3)
    for _ in range(40):
        start = (*rng.uniform(-2, 2, 2), 0.0)
        target = tuple(rng.uniform(-8, 8, 2))
        speed, direction, w = rng.uniform(0.0, 0.6), rng.uniform(-math.pi, math.pi), rng.uniform(0.3, 0.7)
        got = reach.straight_swim_time(start, target, currents.make("constant", speed, direction), w)
        want = _brute_force(start, target, speed, direction, w)
        assert (got == math.inf) == (want == math.inf)
        if math.isfinite(want):
            assert got == pytest.approx(want, rel=1e-6)


def test_the_reports_target_hard_table():
    """Each episode's figures are the closed form's on that episode's own scenario; the lists follow them."""
    from robofish_ros.apps.report import hard_reach
    from robofish_ros.core import config, protocols

    cfg = config.default()
    H = hard_reach(cfg, {})
    pr = protocols.build("target-hard", 0, cfg)
    assert len(H["episodes"]) == len(pr) and H["time_limit_s"] == pr.time_limit
    assert H["kappa_max"] > 1.0 and H["top_speed_mps"] > H["unit_gain_speed_mps"] > 0.4  # a faster beat swims faster
    goal = cfg.num("tasks.success.goal_radius")
    for row, sc in zip(H["episodes"], pr.scenarios):
        assert row["straight_time_nominal_s"] == reach.straight_swim_time(sc.start, sc.target, sc.current, 0.47, goal)
        assert row["straight_time_top_s"] <= row["straight_time_nominal_s"]
        assert row["makeable_nominal"] == (row["straight_time_nominal_s"] <= pr.time_limit)
        assert row["solved_by"] == []
    assert H["cannot_nominal"] == [r["episode"] for r in H["episodes"] if not r["makeable_nominal"]]
    assert set(H["cannot_top"]) <= set(H["cannot_nominal"])
    assert H["over_limit_with_turn"] == [r["episode"] for r in H["episodes"]
                                         if not r["turn_then_straight_nominal_s"] <= pr.time_limit]
    by_bearing = sorted(H["episodes"], key=lambda r: r["bearing_deg"])
    turns = [r["turn_s"] for r in by_bearing]
    assert turns == sorted(turns) and turns[0] < 1.0 < turns[-1]  # a wider turn takes longer; a small one is quick


def test_the_cpg_learners_never_beat_the_top_speed_bound():
    """The bound holds for the fish it describes: TD3-CPG (κ = 1) and the TD3-CPG trained in currents arrive no
    sooner than a straight swim at the CPG's top speed (κ_max) would, on target-hard and target-current."""
    from robofish_ros.apps.report import top_speed
    from robofish_ros.control import load_policy
    from robofish_ros.core import config, protocols
    from robofish_ros.evaluation import runner

    cfg = config.default()
    top = top_speed(cfg)["top_speed_mps"]
    goal = cfg.num("tasks.success.goal_radius")
    arrived = 0
    for spec in ("builtin:td3-target", "builtin:td3-target-current"):
        for name in ("target-hard", "target-current"):
            pr = protocols.build(name, 0, cfg).head(30)
            res = runner.run(load_policy(spec, task="target", cfg=cfg), pr, cfg)
            for e, sc in zip(res.episodes, pr.scenarios):
                if e["success"]:
                    arrived += 1
                    assert e["arrival_time_s"] >= reach.straight_swim_time(sc.start, sc.target, sc.current, top, goal)
    assert arrived >= 40
