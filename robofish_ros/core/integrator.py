"""The coupled fish + CPG ODE, its RK4 step, and batched stepping over N fish.

The ODE is two functions, ``cpg_rhs`` (the controller side: the CPG and its sensory neurons, which
hand over joint commands) and ``body_rhs`` (the plant side: the joint servos, the body, and the tail
filters and energy integral that read the servo angles), composed into ``rhs`` for the
``solve_ivp`` cross-check. This is the ros2_control shape: controllers command, the hardware holds
and reports the joint state. Stepping goes through the split: ``cpg_advance_one``,
``current_forecast_one``, ``body_advance_one`` — the Gymnasium environments, the evaluation and
the ROS nodes (one function per node) all call these, and together they equal the coupled RK4
``rk4_step`` to the bit (tested) in every step where no torque-limited servo saturates. ``flags`` switch physics terms off for
invariant tests (bit 0 damping, bit 1 tail forces, bit 2 current).

Speed: the right-hand sides and what they call per stage (``cpg_rhs``, ``cpg_derivatives``,
``body_rhs``, ``servo_kinematics``, ``servo_torques_of``, ``load_of``) are inlined by numba
(``inline='always'``): LLVM left them as calls, and a numba call passes every array as its seven fields
and returns through memory (docs/performance.md measures what inlining gave). Each integrator calls
them from one loop over the RK4 stages, so each is compiled once per integrator, not four times. The
arithmetic is unchanged, so are the bits (``test_actuator.py``, ``test_model.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from . import layout
from . import params
from .actuator import servo_torques_of, servos_direct, servos_follow
from .cpg import cpg_derivatives
from .currents import current_speed, current_velocity
from .dynamics import body_acceleration, link_forces, link_trig, tail_forces_of, tail_points_of, tip_lateral_velocity_of
from .joint_load import drag_moments

FLAG_DAMPING, FLAG_TAIL, FLAG_CURRENT = 1, 2, 4
FLAGS_ALL = FLAG_DAMPING | FLAG_TAIL | FLAG_CURRENT


@njit(cache=True, inline='always')
def cpg_rhs(s, inp, P, ds):
    """Controller side of the ODE: d/dt of the CPG and its sensory neurons (the indices
    ``layout.CPG_SIDE``) into ds. None of them reads the body or the servos, so this side integrates on
    its own. Returns the joint commands at this state, (c1, c2, c1', c2', c1'', c2'') (``layout.CMD_*``):
    the CPG's theta_j of eq. 14 with its rates, or the held direct-drive command (clipped to the servo's
    range; its rates 0)."""
    for k in range(layout.CPG_SIDE_START, layout.CPG_SIDE_END):
        ds[k] = 0.0
    if inp[layout.IN_MODE] == layout.MODE_DIRECT:
        lim = P[params.P_SERVO_LIMIT]
        c1 = min(max(inp[layout.IN_CMD1], -lim), lim)
        c2 = min(max(inp[layout.IN_CMD2], -lim), lim)
        return c1, c2, 0.0, 0.0, 0.0, 0.0
    return cpg_derivatives(s, inp[layout.IN_LAMBDA], inp[layout.IN_KAPPA], P, ds)


@njit(cache=True, inline='always')
def servo_kinematics(s, c, mode, P, ds):
    """(theta1, theta2, theta1', theta2') of the servos at state s under commands c (``layout.CMD_*``).
    Envelopes 0 and 1 (the servo's speed algebraic in its state) also write the servo states'
    derivatives into ds; envelope 2 leaves them to :func:`body_rhs`, which needs the torque first."""
    direct = mode == layout.MODE_DIRECT
    if P[params.P_ACT_ON] == 2.0:
        if direct:
            return s[layout.SERVO1], s[layout.SERVO2], s[layout.SERVO_RATE1], s[layout.SERVO_RATE2]
        e1, e2, f1, f2 = s[layout.SERVO1], s[layout.SERVO2], s[layout.SERVO_RATE1], s[layout.SERVO_RATE2]
        # c + 0.0 would turn a -0.0 command into +0.0: a servo on its command is its command, to the bit
        th1 = c[layout.CMD_C1] if e1 == 0.0 else c[layout.CMD_C1] + e1
        th2 = c[layout.CMD_C2] if e2 == 0.0 else c[layout.CMD_C2] + e2
        w1 = c[layout.CMD_DC1] if f1 == 0.0 else c[layout.CMD_DC1] + f1
        w2 = c[layout.CMD_DC2] if f2 == 0.0 else c[layout.CMD_DC2] + f2
        return th1, th2, w1, w2
    ds[layout.SERVO_RATE1] = ds[layout.SERVO_RATE2] = 0.0
    if direct:
        th1, th2, w1, w2 = servos_direct(s[layout.SERVO1], s[layout.SERVO2], c[layout.CMD_C1], c[layout.CMD_C2], P)
        ds[layout.SERVO1], ds[layout.SERVO2] = w1, w2
        return th1, th2, w1, w2
    th1, th2, w1, w2, ds[layout.SERVO1], ds[layout.SERVO2] = servos_follow(
        s[layout.SERVO1], s[layout.SERVO2], c[layout.CMD_C1], c[layout.CMD_C2], c[layout.CMD_DC1], c[layout.CMD_DC2], P)
    return th1, th2, w1, w2


@njit(cache=True, inline='always')
def body_rhs(s, c, mode, cx, cy, P, flags, ds):
    """Plant side of the ODE (indices ``layout.BODY_SIDE``): the servos under the joint commands c
    (``layout.CMD_*``, of the controller side at this instant), the body driven by them and by the world
    current (cx, cy), and the tail filters and the energy integral, which read the servo angles.
    Returns (theta1, theta2, theta1', theta2', tau1, tau2, saturated): the joints, and for the
    torque-limited servo (envelope 2) the torques they deliver and whether either reached its knee
    (NaN and False otherwise)."""
    th1, th2, dth1, dth2 = servo_kinematics(s, c, mode, P, ds)
    psi, u, v, r = s[layout.PSI], s[layout.U], s[layout.V], s[layout.R]
    # the links' trigonometry and drag, once: the tail's force on the body, the servos' load and the
    # tail filters all read them (each computed its own before, to the same bits)
    trig = link_trig(th1, th2)
    torque_limited = P[params.P_ACT_ON] == 2.0
    links = link_forces(u, v, r, dth1, dth2, trig, P) if flags & FLAG_TAIL or torque_limited else \
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    X = Y = N = 0.0
    if flags & FLAG_TAIL:
        X, Y, N = tail_forces_of(links)
    du, dv, dr = body_acceleration(u, v, r, X, Y, N, P, (flags & FLAG_DAMPING) != 0)
    if not (flags & FLAG_CURRENT):
        cx = cy = 0.0
    cs, sn = math.cos(psi), math.sin(psi)
    xd = cs * u - sn * v + cx
    yd = sn * u + cs * v + cy
    ds[layout.X], ds[layout.Y], ds[layout.PSI] = xd, yd, r
    ds[layout.U], ds[layout.V], ds[layout.R] = du, dv, dr
    ds[layout.PATH] = math.sqrt(xd * xd + yd * yd)
    ds[layout.FOLLOWED_RATE1] = ds[layout.FOLLOWED_RATE2] = ds[layout.FOLLOWING] = 0.0  # set between periods
    tau1 = tau2 = math.nan
    saturated = False
    if torque_limited:
        tau1, tau2, a1, a2, saturated = servo_torques_of(u, v, du, dv, dr, r, trig, drag_moments(trig, links, P),
                                                         th1, th2, dth1, dth2, c[layout.CMD_C1], c[layout.CMD_C2],
                                                         c[layout.CMD_DC1], c[layout.CMD_DC2], c[layout.CMD_DDC1],
                                                         c[layout.CMD_DDC2], P)
        if mode == layout.MODE_DIRECT:
            ds[layout.SERVO1], ds[layout.SERVO2] = dth1, dth2
            ds[layout.SERVO_RATE1], ds[layout.SERVO_RATE2] = a1, a2
        else:  # the lag and its rate
            ds[layout.SERVO1], ds[layout.SERVO2] = s[layout.SERVO_RATE1], s[layout.SERVO_RATE2]
            ds[layout.SERVO_RATE1] = a1 - c[layout.CMD_DDC1]
            ds[layout.SERVO_RATE2] = a2 - c[layout.CMD_DDC2]
    # observation filters and the energy integral: they read the servo angles
    ytip = tail_points_of(trig, P)[5]
    vtip = tip_lateral_velocity_of(trig, dth1, dth2, P)
    ds[layout.YDOT_LP] = (vtip - s[layout.YDOT_LP]) / P[params.P_TAU_YDOT]
    te = P[params.P_TAU_EST]
    dev = ytip - s[layout.TIP_MEAN]
    ds[layout.TIP_MEAN] = dev / P[params.P_TAU_MEAN]
    ds[layout.TIP_VAR] = (dev * dev - s[layout.TIP_VAR]) / te
    ds[layout.TIPV_SQ] = (vtip * vtip - s[layout.TIPV_SQ]) / te
    ds[layout.TIP_VAR2] = (s[layout.TIP_VAR] - s[layout.TIP_VAR2]) / te
    ds[layout.TIPV_SQ2] = (s[layout.TIPV_SQ] - s[layout.TIPV_SQ2]) / te
    ds[layout.ENERGY] = s[layout.YDOT_LP] * s[layout.YDOT_LP]
    return th1, th2, dth1, dth2, tau1, tau2, saturated


@njit(cache=True)
def rhs(s, t, inp, cp, P, flags, ds):
    """ds = f(s, t) for one fish, the coupled ODE: the controller side and the plant side composed."""
    c = np.empty(layout.CMD_DIM)
    c[0], c[1], c[2], c[3], c[4], c[5] = cpg_rhs(s, inp, P, ds)
    cx, cy = current_velocity(cp, t, P)
    body_rhs(s, c, inp[layout.IN_MODE], cx, cy, P, flags, ds)


@njit(cache=True)
def rk4_step(s, t, dt, inp, cp, P, flags, out, k1, k2, k3, k4, tmp):
    """One coupled RK4 step: the reference the split integration below must equal to the bit (in a
    step where no torque-limited servo saturates; one that does, the split takes in substeps)."""
    n = layout.STATE_DIM
    rhs(s, t, inp, cp, P, flags, k1)
    for i in range(n):
        tmp[i] = s[i] + 0.5 * dt * k1[i]
    rhs(tmp, t + 0.5 * dt, inp, cp, P, flags, k2)
    for i in range(n):
        tmp[i] = s[i] + 0.5 * dt * k2[i]
    rhs(tmp, t + 0.5 * dt, inp, cp, P, flags, k3)
    for i in range(n):
        tmp[i] = s[i] + dt * k3[i]
    rhs(tmp, t + dt, inp, cp, P, flags, k4)
    for i in range(n):
        out[i] = s[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


# ------------------------------------------------------------------------------------------------
# The split: the model cut at the joint commands. The controller side integrates alone and hands over
# the commands at the four RK4 stages of every physics step, and at the period's end; the current is
# evaluated at the 2n+1 half-step times of the control period; the plant side (servos, body, filters)
# integrates with both. Run in sequence this is the coupled RK4 above, to the bit; run in separate
# processes it is the node graph.

@njit(cache=True)
def _stages(s, W):
    """The RK4 stages k1..k4 (zeroed) and the stage state (a copy of s) in the rows of the work array W
    (5, STATE_DIM): one allocation for a fish's period where each side made five of its own."""
    for i in range(layout.STATE_DIM):
        W[0, i] = W[1, i] = W[2, i] = W[3, i] = 0.0
        W[4, i] = s[i]
    return W[0], W[1], W[2], W[3], W[4]


@njit(cache=True)
def cpg_advance_one(s, dt, n_steps, inp, P, K):
    """In place on the controller side of s: n_steps RK4 steps. K (4 n_steps + 1, CMD_DIM) receives the
    joint commands at every RK4 stage (row 4 j + stage; offsets 0, dt/2, dt/2, dt) and, in its last row,
    at the state the period ends in."""
    _cpg_advance(s, dt, n_steps, inp, P, K, np.empty((5, layout.STATE_DIM)))


@njit(cache=True)
def _cpg_advance(s, dt, n_steps, inp, P, K, W):
    # the four stages in one loop, so that cpg_rhs (inlined) is compiled at one call site; stage 0
    # reads a copy of s (the same values, the same bits) so that every stage reads the same array
    _stages(s, W)
    tmp = W[4]
    a, b = layout.CPG_SIDE_START, layout.CPG_SIDE_END
    for r in range(4 * n_steps + 1):
        q = r % 4
        if q == 0:
            if r > 0:  # the step's end: s from its four stages
                for i in range(a, b):
                    s[i] = s[i] + dt / 6.0 * (W[0, i] + 2.0 * W[1, i] + 2.0 * W[2, i] + W[3, i])
            for i in range(a, b):
                tmp[i] = s[i]
        else:
            h = dt if q == 3 else 0.5 * dt
            for i in range(a, b):
                tmp[i] = s[i] + h * W[q - 1, i]
        K[r, 0], K[r, 1], K[r, 2], K[r, 3], K[r, 4], K[r, 5] = cpg_rhs(tmp, inp, P, W[q])


@njit(cache=True)
def current_forecast_one(cp, t0, dt, n_steps, P, F):
    """F (2 n_steps + 1, 2): world current at t0, t0 + dt/2, t1, t1 + dt/2, ..., t_n, where the step
    times accumulate t_{j+1} = t_j + dt exactly as the body integration does."""
    # current_velocity's direction, its cosine and sine taken once a period instead of at each of the
    # 2 n + 1 times (the products are the same, so the bits are)
    d = cp[layout.CUR_DIR]
    cd, sd = math.cos(d), math.sin(d)
    t = t0
    for j in range(n_steps):
        u0, uh = current_speed(cp, t, P), current_speed(cp, t + 0.5 * dt, P)
        F[2 * j, 0], F[2 * j, 1] = u0 * cd, u0 * sd
        F[2 * j + 1, 0], F[2 * j + 1, 1] = uh * cd, uh * sd
        t += dt
    u1 = current_speed(cp, t, P)
    F[2 * n_steps, 0], F[2 * n_steps, 1] = u1 * cd, u1 * sd


@njit(cache=True)
def command_between(c0, c1, x, dt, out):
    """The joint commands at the fraction x of a physics step: the quintic through the step's end
    commands c0 and c1 (angle, rate and acceleration at both ends, ``layout.CMD_*``) into out. Exact
    for a held command; what a saturated step's substeps are driven with."""
    for j in range(2):
        p0, v0, q0 = c0[j], dt * c0[2 + j], dt * dt * c0[4 + j]
        p1, v1, q1 = c1[j], dt * c1[2 + j], dt * dt * c1[4 + j]
        a2 = 0.5 * q0
        P1 = p1 - (p0 + v0 + a2)
        V1 = v1 - (v0 + 2.0 * a2)
        A1 = q1 - 2.0 * a2
        a3 = 10.0 * P1 - 4.0 * V1 + 0.5 * A1
        a4 = -15.0 * P1 + 7.0 * V1 - A1
        a5 = 6.0 * P1 - 3.0 * V1 + 0.5 * A1
        out[j] = p0 + x * (v0 + x * (a2 + x * (a3 + x * (a4 + x * a5))))
        out[2 + j] = (v0 + x * (2.0 * a2 + x * (3.0 * a3 + x * (4.0 * a4 + x * 5.0 * a5)))) / dt
        out[4 + j] = (2.0 * a2 + x * (6.0 * a3 + x * (12.0 * a4 + x * 20.0 * a5))) / (dt * dt)


@njit(cache=True)
def _current_between(f0, fh, f1, x):
    """The current at the fraction x of a physics step: the quadratic through its values at 0, 1/2, 1."""
    return (f0 + x * ((-3.0 * f0 + 4.0 * fh - f1) + x * (2.0 * f0 - 4.0 * fh + 2.0 * f1)))


@njit(cache=True)
def _body_substeps(s, dt, m, K, F, j, mode, P, flags, k1, k2, k3, k4, tmp):
    """Physics step j of s in m RK4 substeps, driven by the commands and the current interpolated
    over the step (:func:`command_between`, :func:`_current_between`)."""
    h = dt / m
    c0, c1 = K[4 * j], K[4 * j + 4]
    ca = np.empty(layout.CMD_DIM)
    cm = np.empty(layout.CMD_DIM)
    cb = np.empty(layout.CMD_DIM)
    f0x, fhx, f1x = F[2 * j, 0], F[2 * j + 1, 0], F[2 * j + 2, 0]
    f0y, fhy, f1y = F[2 * j, 1], F[2 * j + 1, 1], F[2 * j + 2, 1]
    ks = (k1, k2, k3, k4)
    for q in range(m):
        xa, xm, xb = q / m, (q + 0.5) / m, (q + 1.0) / m
        command_between(c0, c1, xa, dt, ca)
        command_between(c0, c1, xm, dt, cm)
        command_between(c0, c1, xb, dt, cb)
        cmx, cmy = _current_between(f0x, fhx, f1x, xm), _current_between(f0y, fhy, f1y, xm)
        for st in range(4):  # one call site of body_rhs (inlined); stage 0 reads a copy of s
            hs = h if st == 3 else 0.5 * h
            for i in layout.BODY_SIDE:
                tmp[i] = s[i] if st == 0 else s[i] + hs * ks[st - 1][i]
            if st == 0:
                c, cx, cy = ca, _current_between(f0x, fhx, f1x, xa), _current_between(f0y, fhy, f1y, xa)
            elif st == 3:
                c, cx, cy = cb, _current_between(f0x, fhx, f1x, xb), _current_between(f0y, fhy, f1y, xb)
            else:
                c, cx, cy = cm, cmx, cmy
            body_rhs(tmp, c, mode, cx, cy, P, flags, ks[st])
        for i in layout.BODY_SIDE:
            s[i] = s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def body_advance_one(s, t0, dt, n_steps, K, F, P, flags, mode):
    """In place on the plant side of s: n_steps RK4 steps driven by K (cpg_advance_one) and F
    (current_forecast_one), ``mode`` the episode's (``layout.MODE_*``). A step in which a torque-limited
    servo saturates at any stage is taken again in ``fish.joint_actuator.saturated_substeps`` substeps.
    Returns the new time."""
    return _body_advance(s, t0, dt, n_steps, K, F, P, flags, mode, np.empty((5, layout.STATE_DIM)))


@njit(cache=True)
def _body_advance(s, t0, dt, n_steps, K, F, P, flags, mode, W):
    m = int(P[params.P_ACT_SUBSTEPS])
    follow = P[params.P_ACT_ON] == 2.0 and mode != layout.MODE_DIRECT
    if follow:
        _keep_servo_speed(s, K[0])
    k1, k2, k3, k4, tmp = _stages(s, W)
    t = t0
    for j in range(n_steps):
        f0, fh, f1 = 2 * j, 2 * j + 1, 2 * j + 2
        r = 4 * j
        # a stage in which a servo saturates sends the step to its substeps, which start again from s:
        # the stages after it are not needed (with m = 1 the step is RK4's whatever saturates)
        sat = False
        for q in range(4):  # one call site of body_rhs (inlined); stage 0 reads a copy of s
            h = 0.0 if q == 0 else (dt if q == 3 else 0.5 * dt)
            for i in layout.BODY_SIDE:
                tmp[i] = s[i] if q == 0 else s[i] + h * W[q - 1, i]
            f = f0 if q == 0 else (f1 if q == 3 else fh)
            sat = body_rhs(tmp, K[r + q], mode, F[f, 0], F[f, 1], P, flags, W[q])[6] and m > 1
            if sat:
                break
        if sat:
            _body_substeps(s, dt, m, K, F, j, mode, P, flags, k1, k2, k3, k4, tmp)
        else:
            for i in layout.BODY_SIDE:
                s[i] = s[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        t += dt
    if follow:
        r = 4 * n_steps
        s[layout.FOLLOWED_RATE1], s[layout.FOLLOWED_RATE2] = K[r, layout.CMD_DC1], K[r, layout.CMD_DC2]
        s[layout.FOLLOWING] = 1.0
    return t


@njit(cache=True)
def _keep_servo_speed(s, c):
    """Envelope 2 under the CPG: the servos' speeds are their commands' rates plus the lag's rate. Where
    a period's commands start at other rates than the last period's ended with (a step in kappa), the
    lag's rate takes the difference, so the servos' speeds carry on: a servo's speed changes only by
    its torque. Nothing happens at an episode's start or when the rates carry on (the same bits)."""
    if s[layout.FOLLOWING] == 0.0:
        return
    for j in range(2):
        jump = s[layout.FOLLOWED_RATE1 + j] - c[layout.CMD_DC1 + j]
        if jump != 0.0:
            s[layout.SERVO_RATE1 + j] = s[layout.SERVO_RATE1 + j] + jump


@njit(cache=True)
def _advance_one(s, t0, dt, n_steps, inp, cp, P, flags):
    K = np.empty((4 * n_steps + 1, layout.CMD_DIM))
    F = np.empty((2 * n_steps + 1, 2))
    W = np.empty((5, layout.STATE_DIM))  # each side's RK4 stages in turn
    _cpg_advance(s, dt, n_steps, inp, P, K, W)
    current_forecast_one(cp, t0, dt, n_steps, P, F)
    return _body_advance(s, t0, dt, n_steps, K, F, P, flags, inp[layout.IN_MODE], W)


@njit(cache=True, parallel=True)
def advance_batch_parallel(S, T, dt, n_steps, INP, CP, P, flags):
    for b in prange(S.shape[0]):
        T[b] = _advance_one(S[b], T[b], dt, n_steps, INP[b], CP[b], P, flags)


@njit(cache=True)
def advance_batch_serial(S, T, dt, n_steps, INP, CP, P, flags):
    for b in range(S.shape[0]):
        T[b] = _advance_one(S[b], T[b], dt, n_steps, INP[b], CP[b], P, flags)


@njit(cache=True)
def advance_coupled_one(s, t0, dt, n_steps, inp, cp, P, flags):
    """The coupled RK4 over n_steps (reference for the split; tests only)."""
    n = layout.STATE_DIM
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tmp = np.empty(n)
    nxt = np.empty(n)
    t = t0
    for _ in range(n_steps):
        rk4_step(s, t, dt, inp, cp, P, flags, nxt, k1, k2, k3, k4, tmp)
        for i in range(n):
            s[i] = nxt[i]
        t += dt
    return t


@njit(cache=True)
def advance_time(t0, dt, n_steps):
    """The time after n_steps physics steps, accumulated exactly as the integrators do."""
    t = t0
    for _ in range(n_steps):
        t += dt
    return t


# Below this many fish the thread pool's start-up costs more than it saves.
PARALLEL_MIN_BATCH = 64


def advance(S, T, dt, n_steps, INP, CP, P, flags=FLAGS_ALL):
    """Integrate every fish n_steps RK4 steps of dt in place. S: (N, STATE_DIM), T: (N,)."""
    if S.shape[0] >= PARALLEL_MIN_BATCH:
        advance_batch_parallel(S, T, dt, n_steps, INP, CP, P, flags)
    else:
        advance_batch_serial(S, T, dt, n_steps, INP, CP, P, flags)


def rhs_py(t: float, s: np.ndarray, inp: np.ndarray, cp: np.ndarray, P: np.ndarray, flags: int = FLAGS_ALL) -> np.ndarray:
    """f(t, s) with solve_ivp's argument order, for cross-checks."""
    ds = np.empty(layout.STATE_DIM)
    rhs(np.ascontiguousarray(s, dtype=np.float64), float(t), inp, cp, P, flags, ds)
    return ds
