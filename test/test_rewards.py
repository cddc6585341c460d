"""Obstacle-task safety terms and their bookkeeping (core/rewards.py) on hand-built geometry, and
the task's reward stream term by term against the same quantities computed by hand."""

import math

import numpy as np
import pytest

from robofish_ros.core import config
from robofish_ros.core import rewards
from robofish_ros.core.obstacles import BIG
from robofish_ros.core.scenarios import Scenario
from robofish_ros.core.tasks import BatchTask


def a(*v):
    return np.array(v, float)


def slots(circles=(), rects=()):
    """One fish's obstacles in the task's slot layout (4 circles, 4 rectangles)."""
    c = np.zeros((1, 4, 3))
    cm = np.zeros((1, 4), bool)
    r = np.zeros((1, 4, 5))
    rm = np.zeros((1, 4), bool)
    for i, x in enumerate(circles):
        c[0, i], cm[0, i] = x, True
    for i, x in enumerate(rects):
        r[0, i], rm[0, i] = x, True
    return c, cm, r, rm


# ----------------------------------------------------------------- e_free (eq. 34)
def test_free_space_error_without_obstacles_is_the_goal_bearing():
    e = rewards.free_space_error(a(1.0), a(2.0), a(0.25), a(4.0, 6.0)[None], *slots(), 0.05, 0.05)
    assert e[0] == pytest.approx(math.atan2(4.0, 3.0) - 0.25, abs=1e-12)


@pytest.mark.parametrize("psi, expect", [(0.0, math.pi / 4), (math.pi / 2, -math.pi / 4), (-3.0, math.pi / 4 + 3.0 - 2 * math.pi)])
def test_free_space_error_repulsion_from_a_circle(psi, expect):
    """Circle of radius 0.5 centred 1 m to the right of the fish (below it): sd = 0.5, with eps = 0.5
    the gain is beta / 1^2 / 1 = beta, pushing along +y. Goal along +x, beta = 1: d_free = (1, 1)."""
    e = rewards.free_space_error(a(0.0), a(0.0), a(psi), a(3.0, 0.0)[None], *slots(circles=[(0.0, -1.0, 0.5)]), 1.0,
                                 0.5)
    assert e[0] == pytest.approx(expect, abs=1e-12)


def test_free_space_error_inside_an_obstacle_and_distance_law():
    # CoM 0.2 m inside a circle centred 0.3 m below: max(sd, 0) = 0 -> gain beta / eps^2 / |r|
    beta, eps = 0.02, 0.1
    e = rewards.free_space_error(a(0.0), a(0.0), a(0.0), a(5.0, 0.0)[None], *slots(circles=[(0.0, -0.3, 0.5)]), beta,
                                 eps)
    assert math.tan(e[0]) == pytest.approx(beta / eps ** 2, rel=1e-12)  # |r| cancels: k r_y = beta / eps^2
    # a rectangle 2 m ahead-left: sd to its face, repulsion along centre -> CoM
    rect = (2.0, 2.0, 2.0, 2.0, 0.0)  # face at x = 1 / y = 1, nearest point (1, 1): sd = sqrt(2)
    e = rewards.free_space_error(a(0.0), a(0.0), a(0.0), a(0.0, -5.0)[None], *slots(rects=[rect]), 1.0, 0.0)
    k = 1.0 / 2.0 / math.hypot(2, 2)
    assert e[0] == pytest.approx(math.atan2(-1.0 - 2 * k, -2 * k), abs=1e-12)


def test_free_space_error_symmetric_obstacles_cancel_and_empty_slots_count_nothing():
    c, cm, r, rm = slots(circles=[(2.0, 1.0, 0.4), (2.0, -1.0, 0.4), (9.0, 9.0, 0.5)])
    cm[0, 2] = False  # an unused slot with stale numbers in it
    e = rewards.free_space_error(a(0.0), a(0.0), a(0.1), a(5.0, 0.0)[None], c, cm, r, rm, 0.3, 0.05)
    assert e[0] == pytest.approx(-0.1, abs=1e-12)


# ------------------------------------------------------------------------ e_obs
def test_obstacle_bearing_points_at_the_nearest_surface():
    # circle 2 m to the east, fish heading north: the obstacle is at -90 deg
    e = rewards.obstacle_bearing(a(0.0), a(0.0), a(math.pi / 2), *slots(circles=[(2.0, 0.0, 0.5)]))
    assert e[0] == pytest.approx(-math.pi / 2, abs=1e-12)
    # rectangle's nearest point is its corner (1, 1): 45 deg, fish heading -45 deg -> +90 deg
    e = rewards.obstacle_bearing(a(0.0), a(0.0), a(-math.pi / 4), *slots(rects=[(2.0, 2.0, 2.0, 2.0, 0.0)]))
    assert e[0] == pytest.approx(math.pi / 2, abs=1e-12)
    # the nearer of two: a face straight behind (x = -1) beats a circle 3 m ahead
    e = rewards.obstacle_bearing(a(0.0), a(0.0), a(0.0),
                                 *slots(circles=[(3.5, 0.0, 0.5)], rects=[(-2.0, 0.0, 2.0, 4.0, 0.0)]))
    assert abs(e[0]) == pytest.approx(math.pi, abs=1e-12)


# -------------------------------------------------------------- rho, eta, recovery
@pytest.mark.parametrize("c, rho, eta", [(0.25, 0.6875, 0.140625), (0.0, 1.0, 1.0), (0.2, 0.75, 0.25), (0.4, 0.5, 0.0),
                                         (0.7, 0.125, 0.0), (0.8, 0.0, 0.0), (1.5, 0.0, 0.0), (BIG, 0.0, 0.0),
                                         (-0.1, 1.125, 1.5625)])
def test_proximity_and_nearness(c, rho, eta):
    assert rewards.proximity(a(c), 0.8)[0] == pytest.approx(rho, abs=1e-12)
    assert rewards.nearness(a(c), 0.4)[0] == pytest.approx(eta, abs=1e-12)


def test_clearance_recovery_and_its_state():
    c = a(0.35, 0.30, 0.95, 1.20, 0.50, BIG, 1.0)
    prev = a(0.30, 0.35, 0.90, 1.00, BIG, BIG, 0.9)
    rec, state = rewards.clearance_recovery(c, prev, 1.0)
    # regained 5 cm | lost ground | regained 5 cm just inside the range | outside the range |
    # first step after reset (previous = BIG) | no obstacle at all | at the range itself (outside)
    np.testing.assert_allclose(rec, [0.05, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0], atol=1e-12)
    assert np.array_equal(state, c)


# --------------------------------------------------------------------- C_k events
def test_safe_pass_fires_once_per_obstacle_behind_the_fish():
    start, target = a(0.0, 0.0, 0.0)[None], a(10.0, 0.0)[None]
    # circle at s = 5 with radius 0.5 (passed beyond s = 5.5); 0.6 x 0.8 bar at s = 3 (half-diagonal 0.5)
    c, cm, r, rm = slots(circles=[(5.0, 1.0, 0.5)], rects=[(3.0, -1.0, 0.6, 0.8, 0.3)])
    cen, valid, ext = rewards.obstacle_slots(c, cm, r, rm)
    assert ext[0, 0] == pytest.approx(0.5) and ext[0, 4] == pytest.approx(0.5)
    assert valid[0].tolist() == [True, False, False, False, True, False, False, False]
    np.testing.assert_array_equal(cen[0, [0, 4]], [[5.0, 1.0], [3.0, -1.0]])
    passed = np.zeros((1, 8), bool)
    clear = a(0.5)
    expect = [(3.4, []), (3.6, [4]), (4.0, []), (5.5, []), (5.6, [0]), (8.0, []), (9.0, [])]  # 5.5: at the edge
    for x, fired in expect:
        safe, passed = rewards.safe_pass_events(a(x), a(0.2), start, target, cen, valid, ext, passed, clear, 0.1)
        assert np.flatnonzero(safe[0]).tolist() == fired, x
    assert np.flatnonzero(passed[0]).tolist() == [0, 4]


def test_an_unsafe_pass_is_booked_but_not_paid():
    start, target = a(0.0, 0.0, 0.0)[None], a(10.0, 0.0)[None]
    cen, valid, ext = rewards.obstacle_slots(*slots(circles=[(5.0, 1.0, 0.5)]))
    passed = np.zeros((1, 8), bool)
    for x, mc in ((5.6, 0.10), (7.0, 0.5)):  # clearance at the bar (0.10 is not > 0.10), then far away
        safe, passed = rewards.safe_pass_events(a(x), a(0.0), start, target, cen, valid, ext, passed, a(mc), 0.1)
        assert not safe.any()
        assert passed[0, 0]


def test_safe_pass_along_an_oblique_line():
    """Start (1, 1), target 5 m away along (0.6, 0.8): an obstacle 2 m down the line with radius 0.3
    is passed at 2.3 m along it, whatever the fish's lateral offset."""
    start, target = a(1.0, 1.0, 0.0)[None], a(4.0, 5.0)[None]
    cen, valid, ext = rewards.obstacle_slots(*slots(circles=[(1.0 + 1.2, 1.0 + 1.6, 0.3)]))
    assert rewards.along_track(a(2.2), a(2.6), start, target)[0] == pytest.approx(2.0, abs=1e-12)
    for s, lateral, fires in ((2.25, 1.0, False), (2.35, 1.0, True), (2.35, -2.0, True)):
        x, y = 1.0 + 0.6 * s - 0.8 * lateral, 1.0 + 0.8 * s + 0.6 * lateral
        safe, _ = rewards.safe_pass_events(a(x), a(y), start, target, cen, valid, ext, np.zeros((1, 8), bool), a(1.0),
                                           0.1)
        assert bool(safe[0, 0]) == fires, (s, lateral)


def test_progress_and_world_velocity():
    vx, vy = rewards.world_velocity(a(math.pi / 2, 0.6), np.array([[0.4, 0.1], [0.4, 0.1]]))
    assert (vx[0], vy[0]) == pytest.approx((-0.1, 0.4), abs=1e-12)
    c, s = math.cos(0.6), math.sin(0.6)  # R(psi) (u, v)
    assert (vx[1], vy[1]) == pytest.approx((c * 0.4 - s * 0.1, s * 0.4 + c * 0.1), abs=1e-12)
    assert rewards.progress_speed(a(0.3), a(0.4), a(6.0), a(8.0), a(10.0))[0] == pytest.approx(0.5, abs=1e-12)
    assert rewards.progress_speed(a(0.3), a(0.4), a(0.0), a(0.0), a(0.0))[0] == 0.0  # at the target


# --------------------------------------------------------- the task's reward stream
W = dict(config.default()["tasks.reward_obstacle"])


def only(*keys):
    """Every weight (w_*, R_*) zero but those named; ranges and gains as configured."""
    return {k: (v if k in keys or not k.startswith(("w_", "R_")) else 0.0) for k, v in W.items()}


def _one(info):
    return {k: np.asarray(v)[0] for k, v in info.items() if np.ndim(v) >= 1}


def episode(task, scenario, weights, steps=300):
    """(reset info, [(reward, info) per step]), steering toward the target."""
    task.w = weights
    task.reset_one(0, seed=0, scenario=scenario)
    first = _one(task.reset_obs(np.array([0]))[1])
    out, info = [], first
    for _ in range(steps):
        act = np.clip(2.0 * info["heading_error"], -1.0, 1.0)
        _, rew, term, trunc, info = task.step(np.array([[act]]))
        info = _one(info)
        out.append((float(rew[0]), info))
        if term[0] or trunc[0]:
            break
    return first, out


@pytest.fixture(scope="module")
def obstacle_task():
    return BatchTask("obstacle", 1)


PAST = Scenario(start=(0, 0, 0), target=(6.0, 0.0), circles=[[2.0, 0.8, 0.3]], rects=[[4.0, -0.9, 0.4, 0.6, 0.2]])
NEAR = Scenario(start=(0, 0, 0), target=(6.0, 0.0), circles=[[2.5, 0.5, 0.3]])


def test_safe_pass_reward_is_paid_once_per_obstacle(obstacle_task):
    _, ep = episode(obstacle_task, PAST, only("R_cp"))
    paid = [k for k, (r, _) in enumerate(ep) if r != 0.0]
    assert [ep[k][0] for k in paid] == [W["R_cp"], W["R_cp"]]
    assert ep[-1][1]["success"] and ep[-1][1]["min_clearance"] > 0.1
    # paid on the step the fish's x passes the circle's 2.0 + 0.3 and the bar's 4.0 + its half-diagonal
    edges = (2.3, 4.0 + math.hypot(0.4, 0.6) / 2)
    for k, edge in zip(paid, edges):
        assert ep[k - 1][1]["x"] <= edge < ep[k][1]["x"]


def test_a_close_pass_earns_nothing(obstacle_task):
    close = Scenario(start=(0, 0, 0), target=(6.0, 0.0), circles=[[2.0, 0.45, 0.3]])
    _, ep = episode(obstacle_task, close, only("R_cp"))
    assert all(r == 0.0 for r, _ in ep)
    assert 0.0 < ep[-1][1]["min_clearance"] < 0.1 and ep[-1][1]["success"]


def test_near_and_approach_terms_follow_the_clearance(obstacle_task):
    _, ep = episode(obstacle_task, NEAR, only("w_n"))
    assert min(r for r, _ in ep) < -0.1
    for r, i in ep:
        assert r == pytest.approx(-W["w_n"] * max(0.0, 1.0 - i["clearance"] / W["near_range"]) ** 2, abs=1e-12)
    _, ep = episode(obstacle_task, NEAR, only("w_0"))
    for r, i in ep:
        # circle: the nearest surface point lies toward its centre
        e = math.atan2(0.5 - i["y"], 2.5 - i["x"]) - i["psi"]
        rho = max(0.0, 1.0 - i["clearance"] / W["proximity_range"])
        assert r == pytest.approx(-W["w_0"] * max(math.cos(e), 0.0) * rho, abs=1e-12)
    assert min(r for r, _ in ep) < -0.1


def test_recovery_term_pays_regained_clearance(obstacle_task):
    prev, ep = episode(obstacle_task, NEAR, only("w_c"))
    prev = prev["clearance"]
    for r, i in ep:
        c = i["clearance"]
        assert r == pytest.approx(W["w_c"] * max(c - prev, 0.0) if c < W["proximity_range"] else 0.0, abs=1e-12)
        prev = c
    assert sum(r > 0 for r, _ in ep) > 3  # clearance regained after the closest approach


def test_free_space_term_by_hand(obstacle_task):
    """w_f cos e_free with eq. 34 for one circle, computed here from the info alone."""
    beta, eps = W["repulsion_gain"], W["repulsion_eps"]
    _, ep = episode(obstacle_task, NEAR, only("w_f"))
    for r, i in ep:
        x, y = i["x"], i["y"]
        rn = math.hypot(x - 2.5, y - 0.5)
        k = beta / (max(rn - 0.3, 0.0) + eps) ** 2 / rn
        g = math.hypot(6.0 - x, -y)
        fx, fy = (6.0 - x) / g + k * (x - 2.5), -y / g + k * (y - 0.5)
        assert r == pytest.approx(W["w_f"] * math.cos(math.atan2(fy, fx) - i["psi"]), abs=1e-12)


def test_collision_pays_the_penalty_once_and_ends(obstacle_task):
    sc = Scenario(start=(0, 0, 0), target=(6.0, 0.0), circles=[[1.5, 0.0, 0.3]])
    _, ep = episode(obstacle_task, sc, only("R_coll"))
    assert [r for r, _ in ep[:-1]] == [0.0] * (len(ep) - 1)
    assert ep[-1][0] == W["R_coll"] and ep[-1][1]["collision"] and ep[-1][1]["clearance"] <= 0.0


def test_bookkeeping_restarts_with_the_episode(obstacle_task):
    first = [r for r, _ in episode(obstacle_task, PAST, only("R_cp", "w_c"))[1]]
    again = [r for r, _ in episode(obstacle_task, PAST, only("R_cp", "w_c"))[1]]
    assert first == again and sum(1 for r in first if r >= W["R_cp"]) == 2


def test_along_track_per_fish_for_points_and_slots():
    """Two fish with their own start-target lines; one point per fish and two per fish (obstacle slots)."""
    start = np.array([[1.0, 2.0, 0.0], [-1.0, 0.0, 0.0]])
    target = np.array([[4.0, 6.0], [-1.0, 5.0]])  # directions (0.6, 0.8) and (0, 1)
    s = rewards.along_track(a(1.0 + 0.6 * 2 - 0.8, -3.0), a(2.0 + 0.8 * 2 + 0.6, 1.5), start, target)
    np.testing.assert_allclose(s, [2.0, 1.5], atol=1e-12)
    px = np.array([[1.0, 4.0], [7.0, -1.0]])
    py = np.array([[2.0, 6.0], [0.5, -2.0]])
    np.testing.assert_allclose(rewards.along_track(px, py, start, target), [[0.0, 5.0], [0.5, -2.0]], atol=1e-12)
