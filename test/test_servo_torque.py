"""The torque-limited servo (``fish.joint_actuator.envelope: 2``, core/actuator.py): the joint's whole
load (core/joint_load.joint_torques_moving) checked against an independent world-frame computation,
the envelope's bounds by hand, the limiter's shape, and the model's promises -- no controller gets a
torque outside the envelope, straight CPG swimming is the model without the limit to the bit, a
servo's speed changes only by its torque, and the substeps a saturated step takes have converged."""

import math

import numpy as np
import pytest

from robofish_ros.core import config
from robofish_ros.core import layout
from robofish_ros.core import params
from robofish_ros.core.actuator import limit_torque, torque_bounds
from robofish_ros.core.dynamics import tail_points
from robofish_ros.core.integrator import body_rhs, cpg_rhs
from robofish_ros.core.joint_load import joint_torques_moving
from robofish_ros.core.joint_meter import (JOINT_STATS_DIM, JS_OVER1, JS_OVER2, JS_PEAK_TAU1, JS_PEAK_TAU2,
                                           JS_SAMPLES)
from robofish_ros.core.sim import FishModel


def _model(envelope=2, **over):
    cfg = config.default().override("fish.joint_actuator.envelope", envelope)
    for k, v in over.items():
        cfg = cfg.override(k, v)
    return FishModel.from_config(cfg)


@pytest.fixture(scope="module")
def limited():
    return _model(2)


def test_whole_load_inertia_equals_a_world_frame_computation():
    """A prescribed motion of body and joints, drag off: the links' inertial torque from the moment
    balance about each joint in the world frame, with link-centre accelerations by finite differences
    of their world positions, equals joint_torques_moving's body-frame formula."""
    P = FishModel.from_config().P.copy()
    P[params.P_AREA1] = P[params.P_AREA2] = 0.0

    def motion(t):
        return (0.3 * t + 0.1 * math.sin(2 * t), 0.05 * math.cos(3 * t), 0.4 * math.sin(1.7 * t),
                0.3 * math.sin(9 * t), 0.4 * math.sin(9 * t - 0.9))

    def world(t):
        x, y, psi, th1, th2 = motion(t)
        c1x, c1y, c2x, c2y, _, _ = tail_points(th1, th2, P)
        R = np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])
        j1 = np.array([-P[params.P_A_JOINT], 0.0])
        j2 = j1 + P[params.P_L1] * np.array([-math.cos(th1), math.sin(th1)])
        return [np.array([x, y]) + R @ p for p in (np.array([c1x, c1y]), np.array([c2x, c2y]), j1, j2)]

    def body_velocity(t, h):
        psi = motion(t)[2]
        xd = (motion(t + h)[0] - motion(t - h)[0]) / (2 * h)
        yd = (motion(t + h)[1] - motion(t - h)[1]) / (2 * h)
        return np.array([math.cos(psi) * xd + math.sin(psi) * yd, -math.sin(psi) * xd + math.cos(psi) * yd])

    h = 1e-4
    m1, m2 = P[params.P_LINK1_MASS], P[params.P_LINK2_MASS]
    I1, I2 = m1 * P[params.P_L1] ** 2 / 12, m2 * P[params.P_L2] ** 2 / 12
    cross = lambda a, b: a[0] * b[1] - a[1] * b[0]  # noqa: E731
    for t in (0.37, 1.1, 2.9):
        pm, p0, pp = world(t - h), world(t), world(t + h)
        a1, a2 = ((pp[i] - 2 * p0[i] + pm[i]) / h ** 2 for i in range(2))
        d1 = [(motion(t + h)[k] - motion(t - h)[k]) / (2 * h) for k in range(5)]
        d2 = [(motion(t + h)[k] - 2 * motion(t)[k] + motion(t - h)[k]) / h ** 2 for k in range(5)]
        c1, c2, J1, J2 = p0
        # links' z angular accelerations: psi'' - phi_i'' (a positive theta turns a link clockwise)
        tau2 = -m2 * cross(c2 - J2, a2) + I2 * ((d2[3] + d2[4]) - d2[2])
        tau1 = (-m1 * cross(c1 - J1, a1) - m2 * cross(c2 - J1, a2) + I1 * (d2[3] - d2[2])
                + I2 * ((d2[3] + d2[4]) - d2[2]))
        uv = body_velocity(t, h)
        duv = (body_velocity(t + h, h) - body_velocity(t - h, h)) / (2 * h)
        _, _, _, th1, th2 = motion(t)
        got = joint_torques_moving(uv[0], uv[1], d1[2], duv[0], duv[1], d2[2], th1, th2, d1[3], d1[4], d2[3], d2[4], P)
        assert got == pytest.approx((tau1, tau2), rel=1e-5, abs=1e-9)
        assert abs(tau1) > 1e-4  # not vacuous


@pytest.mark.parametrize("share,lo,hi", [(0.0, -1.0, 1.0), (0.5, -1.0, 0.5), (-0.5, -0.5, 1.0), (1.0, -1.0, 0.0),
                                         (2.0, -1.0, -1.0), (-1.5, 0.5, 1.0)])
def test_torque_bounds_by_hand(limited, share, lo, hi):
    """At w = share x w_0: driving the motion, tau_s (1 - |w| / w_0); against it, the stall torque."""
    P = limited.P
    stall = P[params.P_ACT_STALL]
    assert torque_bounds(share * P[params.P_ACT_NO_LOAD], P) == pytest.approx((lo * stall, hi * stall), abs=1e-12)


@pytest.mark.parametrize("w_share", [0.0, 0.4, -0.7, 1.3])
def test_limiter_shape(limited, w_share):
    """Identity within the knee of either bound, never past a bound, monotone, continuous in slope."""
    P = limited.P
    w = w_share * P[params.P_ACT_NO_LOAD]
    lo, hi = torque_bounds(w, P)
    knee = P[params.P_ACT_KNEE]
    x = np.linspace(-10.0, 10.0, 20001)
    out = np.array([limit_torque(v, w, P) for v in x])
    assert np.all(out <= hi) and np.all(out >= lo)
    slope = np.diff(out) / np.diff(x)
    assert np.all(slope >= -1e-12) and np.abs(np.diff(slope)).max() < 0.05
    if lo < 0.0 < hi:
        inside = (x <= knee * hi) & (x >= knee * lo)
        assert np.array_equal(out[inside], x[inside])


def _meter(model, INP_of, periods, n=1, current=None):
    S = model.initial_state(n)
    T = np.zeros(n)
    CP = np.zeros((n, layout.CURRENT_DIM)) if current is None else current
    J = np.zeros((n, JOINT_STATS_DIM))
    for k in range(periods):
        model.advance_measured(S, T, INP_of(k), CP, 10, J)
    return S, J


def _direct_commands(model, seed=0, n=3):
    rng = np.random.default_rng(seed)
    cmds = rng.uniform(-0.6, 0.6, size=(300, n, 2))

    def inputs(k):
        INP = model.inputs(n, mode=layout.MODE_DIRECT)
        INP[:, layout.IN_CMD1], INP[:, layout.IN_CMD2] = cmds[k, :, 0], cmds[k, :, 1]
        return INP
    return inputs


def test_bang_bang_direct_drive_stays_inside_the_envelope(limited):
    """Random +-34 deg steps every 0.1 s for 30 s (harder than any policy): with the limit, the torque
    never leaves the envelope and never passes stall, though it reaches it; with the speed envelope of
    envelope 1 the same commands get more than stall, outside the envelope -- the leak this limit closes."""
    S, J = _meter(limited, _direct_commands(limited), 300, n=3)
    stall = limited.P[params.P_ACT_STALL]
    assert np.all(np.isfinite(S))
    assert J[:, JS_OVER1].sum() == 0 and J[:, JS_OVER2].sum() == 0
    assert J[:, [JS_PEAK_TAU1, JS_PEAK_TAU2]].max() <= stall
    assert J[:, JS_PEAK_TAU1].min() > 0.99 * stall  # it does saturate
    old = _model(1)
    _, J1 = _meter(old, _direct_commands(old), 300, n=3)
    assert J1[:, JS_PEAK_TAU1].max() > 1.05 * stall and J1[:, JS_OVER1].sum() / J1[:, JS_SAMPLES].sum() > 0.01


def test_servo_torque_is_what_the_links_and_rotors_take(limited, rng):
    """At saturated states the servo's torque equals the whole load of the acceleration the model
    integrates: joint_torques_moving(acc) + J_r acc (the mass-matrix solve checked from outside)."""
    P = limited.P
    jr = P[params.P_ROTOR_INERTIA]
    seen = 0
    for _ in range(200):
        s = limited.initial_state(1)[0]
        s[[layout.U, layout.V, layout.R]] = rng.uniform([-0.2, -0.2, -2], [0.6, 0.2, 2])
        s[[layout.SERVO1, layout.SERVO2, layout.SERVO_RATE1, layout.SERVO_RATE2]] = rng.uniform(-1, 1, 4) * [0.5, 0.5, 8, 8]
        c = np.array([*rng.uniform(-0.5, 0.5, 2), 0.0, 0.0, 0.0, 0.0])
        ds = np.zeros(layout.STATE_DIM)
        th1, th2, w1, w2, t1, t2, sat = body_rhs(s, c, layout.MODE_DIRECT, 0.0, 0.0, P, 7, ds)
        a1, a2 = ds[layout.SERVO_RATE1], ds[layout.SERVO_RATE2]
        q = joint_torques_moving(s[layout.U], s[layout.V], s[layout.R], ds[layout.U], ds[layout.V], ds[layout.R],
                                 th1, th2, w1, w2, a1, a2, P)
        assert (q[0] + jr * a1, q[1] + jr * a2) == pytest.approx((t1, t2), rel=1e-9, abs=1e-12)
        lo, hi = torque_bounds(w1, P)
        assert lo <= t1 <= hi
        seen += sat
    assert seen > 50


def test_straight_and_gentle_cpg_swimming_is_the_unlimited_model_to_the_bit(limited):
    """lambda within +-1 at kappa 1 for 30 s: the servos stay on their commands (lag and its rate 0.0
    exactly), so every state is envelope 0's to the bit: the limit costs the CPG nothing there."""
    free = _model(0)
    rng = np.random.default_rng(3)
    lam = rng.uniform(-1, 1, 300)
    states = []
    for model in (limited, free):
        S, _ = _meter(model, lambda k: model.inputs(1, lam=lam[k]), 300)
        states.append(S[0, :layout.SERVO_RATE2 + 1])
    assert np.array_equal(states[0].view(np.int64), states[1].view(np.int64))
    assert states[0][layout.SERVO1] == 0.0 and states[0][layout.SERVO_RATE1] == 0.0
    assert np.hypot(*states[0][[layout.X, layout.Y]]) > 10.0


def test_a_kappa_step_leaves_the_servo_speed_where_it_was(limited):
    """The command's rate jumps with kappa; the servo's speed does not (it changes only by its torque)."""
    from robofish_ros.core.integrator import _keep_servo_speed

    s = limited.initial_state(1)[0]
    F = limited.current_period(np.zeros(layout.CURRENT_DIM), 0.0, 10)
    for _ in range(5):
        s, K = limited.cpg_period(s, limited.inputs(1)[0], 10)
        s, _ = limited.body_period(s, 0.0, K, F, 10, mode=layout.MODE_CPG)
    w_old = s[layout.FOLLOWED_RATE1] + s[layout.SERVO_RATE1]
    assert w_old == limited.servo_state(s, K[-1], layout.MODE_CPG)[2]
    _, K2 = limited.cpg_period(s, limited.inputs(1, kappa=1.3)[0], 10)
    assert abs(K2[0, layout.CMD_DC1] - s[layout.FOLLOWED_RATE1]) > 0.1 * abs(w_old)  # the rate did jump
    entering = s.copy()
    _keep_servo_speed(entering, K2[0])
    assert K2[0, layout.CMD_DC1] + entering[layout.SERVO_RATE1] == pytest.approx(w_old, abs=1e-12)
    # and with no jump (kappa held) nothing moves, to the bit
    _, K1 = limited.cpg_period(s, limited.inputs(1)[0], 10)
    held = s.copy()
    _keep_servo_speed(held, K1[0])
    assert np.array_equal(held, s)


def test_saturated_steps_have_converged_in_their_substeps():
    """The direct-drive schedule above with 4 substeps (the configuration) and with 32: the same
    trajectory to 2 mm and 0.5 deg after 10 s."""
    out = []
    for m in (4, 32):
        model = _model(2, **{"fish.joint_actuator.saturated_substeps": m})
        S, _ = _meter(model, _direct_commands(model), 100, n=3)
        out.append(S)
    assert np.abs(out[0][:, [layout.X, layout.Y]] - out[1][:, [layout.X, layout.Y]]).max() < 2e-3
    assert np.abs(out[0][:, [layout.SERVO1, layout.SERVO2]] - out[1][:, [layout.SERVO1, layout.SERVO2]]).max() < math.radians(0.5)


def test_commands_carry_their_second_derivative(limited):
    """cpg_rhs's c'' is the derivative of its c' along the flow (central differences), also past the knee."""
    from robofish_ros.core.integrator import advance

    inp = limited.inputs(1, lam=6.0)
    S = limited.initial_state(1)
    ds = np.zeros(layout.STATE_DIM)
    h = 1e-4
    rows = []
    for _ in range(20000):
        advance(S, np.zeros(1), h, 1, inp, np.zeros((1, layout.CURRENT_DIM)), limited.P, 0)
        rows.append(cpg_rhs(S[0], inp[0], limited.P, ds))
    rows = np.array(rows)
    fd = (rows[2:, 2:4] - rows[:-2, 2:4]) / (2 * h)
    err = np.abs(rows[1:-1, 4:6] - fd)
    assert np.quantile(err, 0.99) < 1e-3 * np.abs(rows[:, 4:6]).max()
    assert np.abs(rows[:, :2]).max() > limited.P[params.P_JOINT_KNEE]  # past the knee


def _step_as_written(model, s, t, K, F, mode):
    """One physics step by the rule of body_advance_one's docstring, spelled out: all four RK4 stages,
    then, if a servo saturated in any of them, the step again from s in substeps (an independent
    statement of what the integrator's early exit must equal)."""
    from robofish_ros.core import integrator as I

    P, dt, flags = model.P, model.dt, I.FLAGS_ALL
    s = s.copy()
    follow = P[params.P_ACT_ON] == 2.0 and mode != layout.MODE_DIRECT
    if follow:
        I._keep_servo_speed(s, K[0])
    ks = [np.zeros(layout.STATE_DIM) for _ in range(4)]
    tmp = s.copy()
    side = list(layout.BODY_SIDE)
    saturated = []
    for stage, (row, f, h) in enumerate(((0, 0, 0.0), (1, 1, 0.5), (2, 1, 0.5), (3, 2, 1.0))):
        if stage:
            tmp[side] = s[side] + h * dt * ks[stage - 1][side]
        saturated.append(body_rhs(tmp if stage else s, K[row], mode, F[f, 0], F[f, 1], P, flags, ks[stage])[6])
    if any(saturated) and P[params.P_ACT_SUBSTEPS] > 1:
        I._body_substeps(s, dt, int(P[params.P_ACT_SUBSTEPS]), K, F, 0, mode, P, flags, *ks, tmp)
    else:
        s[side] = s[side] + dt / 6.0 * (ks[0][side] + 2.0 * ks[1][side] + 2.0 * ks[2][side] + ks[3][side])
    if follow:
        s[layout.FOLLOWED_RATE1], s[layout.FOLLOWED_RATE2] = K[4, layout.CMD_DC1], K[4, layout.CMD_DC2]
        s[layout.FOLLOWING] = 1.0
    return s, saturated.index(True) if any(saturated) else None


def test_a_step_takes_its_substeps_when_any_stage_saturates(limited):
    """Hard turns at kappa 0.6-1.4, both drives: every step equals, to the bit, all four stages then
    the substeps if any stage saturated -- whichever stage saturates first, the integrator stops at it
    and takes the substeps. The first, second and fourth stages each saturate first in this sample;
    the third, at the same time and command time as the second, almost never does (a scan found it first
    in one of thousands of saturated CPG steps), and the integrator runs every stage through one loop."""
    from robofish_ros.core import integrator as I

    model, rng = limited, np.random.default_rng(5)
    n = 64
    S = model.initial_state(n, psi=0.0)
    T = np.zeros(n)
    CP = np.zeros((n, layout.CURRENT_DIM))
    first = [0, 0, 0, 0]
    K, F = np.empty((5, layout.CMD_DIM)), np.empty((3, 2))
    for k in range(200):
        if k % 10 == 0:  # new commands every control period: hard turns, kappa steps, direct-drive jumps
            INP = np.concatenate([model.inputs(n // 2, lam=rng.uniform(-3, 3, n // 2), kappa=rng.uniform(0.6, 1.4, n // 2)),
                                  model.inputs(n // 2, mode=layout.MODE_DIRECT, cmd1=rng.uniform(-0.6, 0.6, n // 2),
                                               cmd2=rng.uniform(-0.6, 0.6, n // 2))])
        for b in range(n):
            s = S[b]
            I.cpg_advance_one(s, model.dt, 1, INP[b], model.P, K)
            I.current_forecast_one(CP[b], T[b], model.dt, 1, model.P, F)
            want, stage = _step_as_written(model, s, T[b], K, F, INP[b, layout.IN_MODE])
            T[b] = I.body_advance_one(s, T[b], model.dt, 1, K, F, model.P, I.FLAGS_ALL, INP[b, layout.IN_MODE])
            assert np.array_equal(s.view(np.int64), want.view(np.int64))
            if stage is not None:
                first[stage] += 1
    assert first[0] > 0 and first[1] > 0 and first[3] > 0, first
