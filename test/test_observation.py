"""Observation (eqs. 30-31), hull clearance, episode events, modulation (eqs. 26-28) and the range
sensor's read-out, each on hand-built inputs with the expected values worked out here."""

import math

import numpy as np
import pytest

from robofish_ros.core import config
from robofish_ros.core import layout
from robofish_ros.core import observation
from robofish_ros.core.modulation import bias_from_action, kappa_range, modulate, rate_limited, station_modulation
from robofish_ros.core.obstacles import BIG
from robofish_ros.core.params import P_SERVO_LIMIT
from robofish_ros.core.sensor import RangeSensor

CFG = config.default()


def a(*v):
    return np.array(v, float)


# ---------------------------------------------------------------- angles, geometry
@pytest.mark.parametrize("x, w", [(0.5, 0.5), (math.pi, -math.pi), (-math.pi, -math.pi), (3 * math.pi, -math.pi),
                                  (2 * math.pi + 0.1, 0.1), (-2 * math.pi - 0.1, -0.1), (4.0, 4.0 - 2 * math.pi)])
def test_wrap(x, w):
    assert observation.wrap(x) == pytest.approx(w, abs=1e-12)


def test_target_geometry():
    d, e = observation.target_geometry(a(1.0, 0.0), a(1.0, 0.0), a(math.pi / 2, 3.0),
                                       np.array([[4.0, 5.0], [-1.0, 0.0]]))
    np.testing.assert_allclose(d, [5.0, 1.0])
    np.testing.assert_allclose(e, [math.atan2(4, 3) - math.pi / 2, math.pi - 3.0], atol=1e-12)


def test_scales_come_from_the_config():
    s = observation.Scales.from_config(CFG)
    o = "tasks.observation."
    assert (s.speed, s.yaw_rate, s.distance, s.frequency, s.amplitude) == tuple(
        CFG.num(o + k) for k in ("speed_scale", "yaw_rate_scale", "distance_scale", "frequency_scale", "amplitude_scale"))


# ---------------------------------------------------------------------- eq. 30
def test_base_observation_entries_and_scaling():
    sc = observation.Scales(speed=2.0, yaw_rate=4.0, distance=8.0, frequency=2.0, amplitude=0.1)
    obs = observation.base_observation(np.array([[0.5, -0.25]]), a(1.0), a(math.pi / 6), a(4.0), a(-math.pi / 3),
                                       a(1.5), a(0.05),
                             a(0.3), a(0.6), sc)
    assert obs.dtype == np.float32 and obs.shape == (1, observation.BASE_OBS_DIM)
    want = {observation.OBS_U: 0.25, observation.OBS_V: -0.125, observation.OBS_R: 0.25,
            observation.OBS_COS_PSI: math.sqrt(3) / 2, observation.OBS_SIN_PSI: 0.5,
            observation.OBS_COS_E: 0.5, observation.OBS_SIN_E: -math.sqrt(3) / 2, observation.OBS_DIST: 0.5, observation.OBS_F_HAT: 0.75, observation.OBS_A_HAT: 0.5,
            observation.OBS_YDOT: 0.15, observation.OBS_LAMBDA_PREV: 0.6}
    assert sorted(want) == list(range(12))
    for k, v in want.items():
        assert obs[0, k] == np.float32(v), k


def test_lambda_slot():
    assert observation.lambda_slot(False, a(1.5), a(0.2), 3.0, 0.5)[0] == 0.5
    assert observation.lambda_slot(True, a(1.5), a(0.2), 3.0, 0.5)[0] == pytest.approx(0.4)
    assert observation.lambda_slot(False, a(0.0), a(0.0), 0.0, 0.5)[0] == 0.0  # lambda_max = 0 does not divide by zero


# ---------------------------------------------------------------------- eq. 31
OFFSETS = np.linspace(-math.pi / 2, math.pi / 2, 11)


def test_obstacle_features_by_hand():
    beams = np.full((3, 11), 4.0)
    beams[0, 2], beams[0, 8] = 1.0, 2.0  # something right (beam 2) and left (beam 8)
    beams[1, 5] = 0.5  # the centre beam: nearest, and not counted left or right
    f = observation.obstacle_features(beams, a(0.3, BIG, 6.0), OFFSETS, 4.0)
    assert f.dtype == np.float32 and f.shape == (3, 15)
    np.testing.assert_array_equal(f[:, :11], (beams / 4.0).astype(np.float32))
    c, dlr, ce, se = (f[:, observation.OBS_CLEARANCE - 12], f[:, observation.OBS_DELTA_LR - 12],
                      f[:, observation.OBS_COS_E_OBS - 12],
                      f[:, observation.OBS_SIN_E_OBS - 12])
    np.testing.assert_allclose(c, [0.075, 1.0, 1.0], rtol=1e-6)  # clearance capped at the range
    # left mean (beams 6-10) minus right mean (beams 0-4), in range units
    np.testing.assert_allclose(dlr, [(18.0 / 5 - 17.0 / 5) / 4, 0.0, 0.0], atol=1e-7)
    e0 = -math.pi / 2 + 2 * math.pi / 10  # beam 2's bearing
    np.testing.assert_allclose(ce, [math.cos(e0), 1.0, -1.0], atol=1e-7)  # nothing seen: e_obs = pi
    np.testing.assert_allclose(se, [math.sin(e0), 0.0, 0.0], atol=1e-7)


def test_obstacle_feature_indices():
    assert (observation.OBS_BEAMS, observation.OBS_CLEARANCE, observation.OBS_DELTA_LR, observation.OBS_COS_E_OBS,
            observation.OBS_SIN_E_OBS) == (12, 23, 24, 25, 26)


# ------------------------------------------------------------ hull and clearance
def test_hull_points_world(model):
    P = model.P
    lb, l1, l2 = (CFG.num("fish.geometry." + k) for k in ("body_length", "link1_length", "link2_length"))
    aj = CFG.num("fish.geometry.com_to_joint1")
    h = observation.hull_points_world(a(1.0), a(2.0), a(math.pi / 2), np.zeros((1, 2)), P)[0]
    # straight fish heading +y from (1, 2): nose ahead, the tail behind along -y
    np.testing.assert_allclose(h, [[1, 2 + lb / 2], [1, 2], [1, 2 - aj], [1, 2 - aj - l1], [1, 2 - aj - l1 - l2]],
                               atol=1e-12)
    h = observation.hull_points_world(a(0.0), a(0.0), a(0.0), np.array([[math.pi / 2, 0.0]]), P)[0]
    np.testing.assert_allclose(h[3], [-aj, l1], atol=1e-12)  # theta1 = 90 deg: link 1 points left
    np.testing.assert_allclose(h[4], [-aj, l1 + l2], atol=1e-12)
    # both at once: heading +y, link 1 bent to the fish's left, which is world -x
    h = observation.hull_points_world(a(1.0), a(2.0), a(math.pi / 2), np.array([[math.pi / 2, 0.0]]), P)[0]
    np.testing.assert_allclose(h[3], [1.0 - l1, 2.0 - aj], atol=1e-12)


def _one(circles=(), rects=()):
    c, cm, r, rm = np.zeros((1, 4, 3)), np.zeros((1, 4), bool), np.zeros((1, 4, 5)), np.zeros((1, 4), bool)
    for i, x in enumerate(circles):
        c[0, i], cm[0, i] = x, True
    for i, x in enumerate(rects):
        r[0, i], rm[0, i] = x, True
    return c, cm, r, rm


def test_hull_clearance_by_hand(model):
    hw = CFG.num("fish.geometry.body_half_width")
    l1, l2, aj = (CFG.num("fish.geometry." + k) for k in ("link1_length", "link2_length", "com_to_joint1"))
    straight = np.zeros((1, 2))
    # circle beside the CoM: the CoM is the hull point nearest to it
    c = observation.hull_clearance(a(0.0), a(0.0), a(0.0), straight, *_one(circles=[(0.0, 0.5, 0.2)]), model.P, hw)
    assert c[0] == pytest.approx(0.3 - hw, abs=1e-12)
    # a wall behind the tail tip
    tip = aj + l1 + l2
    c = observation.hull_clearance(a(0.0), a(0.0), a(0.0), straight, *_one(rects=[(-tip - 0.5, 0.0, 0.4, 2.0, 0.0)]),
                                   model.P, hw)
    assert c[0] == pytest.approx(0.3 - hw, abs=1e-12)
    # overlap is negative clearance
    c = observation.hull_clearance(a(0.0), a(0.0), a(0.0), straight, *_one(circles=[(0.0, 0.0, 0.1)]), model.P, hw)
    assert c[0] == pytest.approx(-0.1 - hw, abs=1e-12)


def test_hull_clearance_without_obstacles_is_big(model):
    hw = 0.025
    assert observation.hull_clearance(a(0.0), a(0.0), a(0.0), np.zeros((1, 2)), *_one(), model.P, hw)[0] == BIG
    # in a batch with obstacles, the fish without any still reads BIG
    c1, m1, r1, q1 = _one(circles=[(0.0, 0.5, 0.2)])
    c2, m2, r2, q2 = _one()
    cl = observation.hull_clearance(a(0.0, 0.0), a(0.0, 0.0), a(0.0, 0.0), np.zeros((2, 2)), np.concatenate([c1, c2]),
                          np.concatenate([m1, m2]), np.concatenate([r1, r2]), np.concatenate([q1, q2]), model.P, hw)
    assert cl[0] == pytest.approx(0.3 - hw) and cl[1] == BIG


# ------------------------------------------------------------------------ events
def test_episode_events():
    d, c = a(0.10, 0.15, 0.16, 0.05), a(1.0, 0.0, -0.1, 0.0)
    s, k = observation.episode_events("target", d, c, 0.15, 0.0)
    assert s.tolist() == [True, True, False, True] and not k.any()
    s, k = observation.episode_events("obstacle", d, c, 0.15, 0.0)
    assert k.tolist() == [False, True, True, True]  # clearance <= 0 is a collision
    assert s.tolist() == [True, False, False, False]  # arriving while colliding is not a success
    s, k = observation.episode_events("obstacle", d, c, 0.15, -0.05)
    assert k.tolist() == [False, False, True, False]
    s, k = observation.episode_events("station", a(0.0, 2.0), a(-1.0, -1.0), 0.15, 0.0)
    assert not s.any() and not k.any()


# -------------------------------------------------------------- modulation 26-28
def test_rate_limit_and_bias():
    assert rate_limited(2.0, 0.5, 0.5) == 1.0 and rate_limited(-2.0, 0.5, 0.5) == 0.0 and rate_limited(0.7, 0.5, 0.5) == 0.7
    np.testing.assert_allclose(bias_from_action(a(0.1, 0.9, 5.0, -5.0, -0.1), a(0.0, 0.0, 2.8, -2.8, 0.0), 3.0, 0.5),
                               [0.3, 0.5, 3.0, -3.0, -0.3])


def test_station_modulation():
    lam, kappa = station_modulation(a(0.5, 3.0, -0.05, -4.0), a(1.0, -2.0, 0.2, 3.0), a(0.0, 4.4, 0.0, -4.4), 6.0, 0.5,
                                    0.55)
    np.testing.assert_allclose(lam, [0.5, 6.0 * math.tanh(1.0), 6.0 * math.tanh(-0.05), -6.0 * math.tanh(1.0)])
    np.testing.assert_allclose(kappa, [1 + 0.55 * math.tanh(1.0), 1 - 0.55 * math.tanh(1.0), 1 + 0.55 * math.tanh(0.2),
                                       1 + 0.55 * math.tanh(1.0)])
    lo, hi = kappa_range(0.55)
    assert (lo, hi) == pytest.approx((1 - 0.55 * math.tanh(1.0), 1 + 0.55 * math.tanh(1.0)))


def test_modulate_per_mode():
    A = np.array([[0.4, -0.6], [2.0, 0.3], [-0.1, -1.5], [-3.0, 1.7]])  # four fish, two action entries
    prev = a(0.2, -0.1, 0.0, 0.0)
    lam, kappa, c1, c2 = modulate("target", False, A[:, :1], prev, 3.0, 0.5, 0.55, 0.5)
    np.testing.assert_allclose(lam, [0.7, 0.4, -0.3, -0.5])
    assert kappa.tolist() == [1.0] * 4 and c1.tolist() == [0.0] * 4 and c2.tolist() == [0.0] * 4
    lam, kappa, c1, c2 = modulate("station", False, A, prev, 6.0, 0.5, 0.55, 0.5)
    np.testing.assert_allclose(lam, [0.7, 0.4, -0.5, -0.5])  # 6 tanh(-0.1) = -0.6, rate-limited
    np.testing.assert_allclose(kappa, [1 + 0.55 * math.tanh(-0.6), 1 + 0.55 * math.tanh(0.3), 1 - 0.55 * math.tanh(1.0),
                                       1 + 0.55 * math.tanh(1.0)])
    assert c1.tolist() == [0.0] * 4 and c2.tolist() == [0.0] * 4
    lam, kappa, c1, c2 = modulate("obstacle", True, A, prev, 4.5, 0.5, 0.55, 0.5)
    np.testing.assert_allclose(c1, [0.2, 0.5, -0.05, -0.5])  # limit * clip(a, -1, 1)
    np.testing.assert_allclose(c2, [-0.3, 0.15, -0.5, 0.5])
    assert lam.tolist() == prev.tolist() and lam is not prev and kappa.tolist() == [1.0] * 4


# --------------------------------------------------------------------- the sensor
def test_sensor_configuration():
    s = RangeSensor.from_config(CFG)
    r = "sensor.range_sensor."
    assert s.fov == pytest.approx(math.radians(CFG.num(r + "field_of_view")))
    assert (s.beams, s.max_range, s.noise_std, s.mount_forward) == (
        int(CFG.num(r + "beams")), CFG.num(r + "max_range"), CFG.num(r + "noise_std"), CFG.num(r + "mount_forward"))
    np.testing.assert_allclose(s.offsets, OFFSETS)


def test_sensor_origin_is_on_the_nose_whatever_the_heading():
    s = RangeSensor(beams=3, fov=math.pi, max_range=4.0, noise_std=0.0, mount_forward=0.1)
    ox, oy = s.origin(a(1.0), a(2.0), a(math.pi / 2))
    assert (ox[0], oy[0]) == pytest.approx((1.0, 2.1), abs=1e-12)
    # a wall 1 m ahead of the CoM on the heading reads 0.9 on the centre beam; a wall 1 m left reads 1.0
    c, cm, r, rm = _one(rects=[(1.0, 4.5, 4.0, 3.0, 0.0)])
    d = s.read(a(1.0), a(2.0), a(math.pi / 2), c, cm, r, rm, None)
    assert d[0, 1] == pytest.approx(np.float32(0.9), abs=1e-7)
    c, cm, r, rm = _one(rects=[(-1.5, 2.0, 3.0, 8.0, 0.0)])
    d = s.read(a(1.0), a(2.0), a(math.pi / 2), c, cm, r, rm, None)
    assert d[0, 2] == pytest.approx(np.float32(1.0), abs=1e-7) and d[0, 0] == 4.0


def test_sensor_noise_scaling_and_clipping():
    s = RangeSensor(beams=3, fov=math.pi, max_range=4.0, noise_std=0.05, mount_forward=0.0)
    c, cm, r, rm = _one(circles=[(2.0, 0.0, 0.5)])
    clean = s.read(a(0.0), a(0.0), a(0.0), c, cm, r, rm, None)
    assert clean[0].tolist() == [4.0, 1.5, 4.0]
    noisy = s.read(a(0.0), a(0.0), a(0.0), c, cm, r, rm, np.array([[1.0, 2.0, -3.0]]))
    # + std * noise, then clipped to [0, range], then rounded to float32
    np.testing.assert_array_equal(noisy[0], np.float32([4.0, 1.5 + 0.1, 4.0 - 0.15]).astype(np.float64))
    assert s.read(a(0.0), a(0.0), a(0.0), c, cm, r, rm, np.array([[0.0, -100.0, 0.0]]))[0, 1] == 0.0
    quiet = RangeSensor(beams=3, fov=math.pi, max_range=4.0, noise_std=0.0, mount_forward=0.0)
    assert quiet.read(a(0.0), a(0.0), a(0.0), c, cm, r, rm, np.ones((1, 3)))[0].tolist() == [4.0, 1.5, 4.0]


def test_state_of_names_the_columns(model):
    S = np.arange(2 * layout.STATE_DIM, dtype=float).reshape(2, layout.STATE_DIM)
    x, y, psi, r, yd = observation.state_of(S)
    for got, col in ((x, layout.X), (y, layout.Y), (psi, layout.PSI), (r, layout.R), (yd, layout.YDOT_LP)):
        np.testing.assert_array_equal(got, S[:, col])


def test_servo_limit_is_the_configured_angle(model):
    assert model.P[P_SERVO_LIMIT] == pytest.approx(math.radians(CFG.num("fish.joint_servo.angle_limit")))


def test_settings_follow_the_given_config_and_are_immutable():
    import dataclasses
    cfg = CFG.override("tasks.observation.speed_scale", 0.7).override("sensor.range_sensor.max_range", 3.0)
    sc, sensor = observation.Scales.from_config(cfg), RangeSensor.from_config(cfg)
    assert sc.speed == 0.7 and sensor.max_range == 3.0
    for obj, field in ((sc, "speed"), (sensor, "max_range")):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, field, 1.0)


def test_parameter_indices_are_each_slot_once():
    """core/params.py writes its indices out by hand: every P_* is a distinct slot of 0..N_PARAMS-1."""
    from robofish_ros.core import params

    idx = sorted(v for k, v in vars(params).items() if k.startswith("P_") and isinstance(v, int))
    assert idx == list(range(params.N_PARAMS))


def test_episode_end_is_checked_after_a_step_never_at_the_reset():
    """core.observation.episode_end, the one end rule of the tasks, the policy node and the manager."""
    import numpy as np

    from robofish_ros.core.observation import episode_end, outcome_of

    at_goal, far = np.array([0.1]), np.array([3.0])
    inf = np.full(1, np.inf)
    assert outcome_of(*episode_end("target", 0, 300, at_goal, inf, 0.15, 0.0)) is None  # the reset ends nothing
    assert outcome_of(*episode_end("target", 1, 300, at_goal, inf, 0.15, 0.0)) == "success"
    assert outcome_of(*episode_end("target", 300, 300, at_goal, inf, 0.15, 0.0)) == "success"  # success beats timeout
    assert outcome_of(*episode_end("target", 300, 300, far, inf, 0.15, 0.0)) == "timeout"
    assert outcome_of(*episode_end("target", 299, 300, far, inf, 0.15, 0.0)) is None
    assert outcome_of(*episode_end("target", 10_000, None, far, inf, 0.15, 0.0)) is None  # open-ended: no limit
    hit = np.array([-0.01])
    assert outcome_of(*episode_end("obstacle", 5, 300, at_goal, hit, 0.15, 0.0)) == "collision"
    assert outcome_of(*episode_end("station", 5, 300, at_goal, inf, 0.15, 0.0)) is None  # runs to its limit
    s, c, t = episode_end("target", np.array([0, 2]), 300, np.array([0.1, 0.1]), np.full(2, np.inf), 0.15, 0.0)
    assert s.tolist() == [False, True] and not c.any() and not t.any()
