"""The coupled fish + CPG ODE, its RK4 step, and batched stepping over N fish.

The ODE is two functions, ``cpg_rhs`` (CPG side) and ``body_rhs`` (body side), composed into
``rhs`` for the ``solve_ivp`` cross-check. Stepping goes through the split: ``cpg_advance_one``,
``current_forecast_one``, ``body_advance_one`` — the Gymnasium environments, the evaluation and
the ROS nodes (one function per node) all call these, and together they equal the coupled RK4
``rk4_step`` to the bit (tested). ``flags`` switch physics terms off for
invariant tests (bit 0 damping, bit 1 tail forces, bit 2 current).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from . import layout
from . import params
from .actuator import servos_direct, servos_follow
from .cpg import cpg_derivatives
from .currents import current_velocity
from .dynamics import body_acceleration, tail_forces, tail_points, tip_lateral_velocity

FLAG_DAMPING, FLAG_TAIL, FLAG_CURRENT = 1, 2, 4
FLAGS_ALL = FLAG_DAMPING | FLAG_TAIL | FLAG_CURRENT


@njit(cache=True)
def cpg_rhs(s, inp, P, ds):
    """CPG side of the ODE: d/dt of the CPG, sensory neurons, joint servos and tail filters (the
    indices ``layout.CPG_SIDE``) into ds. None of them reads the body, so the CPG side integrates
    on its own. Returns the joint kinematics (theta1, theta2, dtheta1, dtheta2) at this state."""
    for k in range(layout.CPG_SIDE_START, layout.CPG_SIDE_END):
        ds[k] = 0.0
    # every controller's command goes through the same joint servo (core/actuator.py)
    if inp[layout.IN_MODE] == layout.MODE_DIRECT:
        lim = P[params.P_SERVO_LIMIT]
        c1 = min(max(inp[layout.IN_CMD1], -lim), lim)
        c2 = min(max(inp[layout.IN_CMD2], -lim), lim)
        th1, th2, dth1, dth2 = servos_direct(s[layout.SERVO1], s[layout.SERVO2], c1, c2, P)
        ds[layout.SERVO1], ds[layout.SERVO2] = dth1, dth2
    else:
        c1, c2, dc1, dc2 = cpg_derivatives(s, inp[layout.IN_LAMBDA], inp[layout.IN_KAPPA], P, ds)
        th1, th2, dth1, dth2, ds[layout.SERVO1], ds[layout.SERVO2] = servos_follow(s[layout.SERVO1], s[layout.SERVO2],
                                                                                   c1, c2, dc1, dc2, P)
    # observation filters and the energy integral ride along: they depend on the joints only
    pts = tail_points(th1, th2, P)
    ytip = pts[5]
    vtip = tip_lateral_velocity(th1, th2, dth1, dth2, P)
    ds[layout.YDOT_LP] = (vtip - s[layout.YDOT_LP]) / P[params.P_TAU_YDOT]
    te = P[params.P_TAU_EST]
    dev = ytip - s[layout.TIP_MEAN]
    ds[layout.TIP_MEAN] = dev / P[params.P_TAU_MEAN]
    ds[layout.TIP_VAR] = (dev * dev - s[layout.TIP_VAR]) / te
    ds[layout.TIPV_SQ] = (vtip * vtip - s[layout.TIPV_SQ]) / te
    ds[layout.TIP_VAR2] = (s[layout.TIP_VAR] - s[layout.TIP_VAR2]) / te
    ds[layout.TIPV_SQ2] = (s[layout.TIPV_SQ] - s[layout.TIPV_SQ2]) / te
    ds[layout.ENERGY] = s[layout.YDOT_LP] * s[layout.YDOT_LP]
    return th1, th2, dth1, dth2


@njit(cache=True)
def body_rhs(s, th1, th2, dth1, dth2, cx, cy, P, flags, ds):
    """Body side of the ODE (indices ``layout.BODY_SIDE``): driven by the joint kinematics and the
    world current (cx, cy) at this instant."""
    psi, u, v, r = s[layout.PSI], s[layout.U], s[layout.V], s[layout.R]
    X = Y = N = 0.0
    if flags & FLAG_TAIL:
        X, Y, N = tail_forces(u, v, r, th1, th2, dth1, dth2, P)
    du, dv, dr = body_acceleration(u, v, r, X, Y, N, P, (flags & FLAG_DAMPING) != 0)
    if not (flags & FLAG_CURRENT):
        cx = cy = 0.0
    c, sn = math.cos(psi), math.sin(psi)
    xd = c * u - sn * v + cx
    yd = sn * u + c * v + cy
    ds[layout.X], ds[layout.Y], ds[layout.PSI] = xd, yd, r
    ds[layout.U], ds[layout.V], ds[layout.R] = du, dv, dr
    ds[layout.PATH] = math.sqrt(xd * xd + yd * yd)


@njit(cache=True)
def rhs(s, t, inp, cp, P, flags, ds):
    """ds = f(s, t) for one fish, the coupled ODE: the CPG side and the body side composed."""
    th1, th2, dth1, dth2 = cpg_rhs(s, inp, P, ds)
    cx, cy = current_velocity(cp, t, P)
    body_rhs(s, th1, th2, dth1, dth2, cx, cy, P, flags, ds)


@njit(cache=True)
def rk4_step(s, t, dt, inp, cp, P, flags, out, k1, k2, k3, k4, tmp):
    """One coupled RK4 step: the reference the split integration below must equal to the bit."""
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
# The split: the model cut at the joint. The CPG side integrates alone and hands over the joint
# kinematics at the four RK4 stages of every physics step; the current is evaluated at the 2n+1
# half-step times of the control period; the body integrates with both. Run in sequence this is
# the coupled RK4 above, to the bit; run in separate processes it is the node graph.

@njit(cache=True)
def cpg_advance_one(s, dt, n_steps, inp, P, K):
    """In place on the CPG side of s: n_steps RK4 steps. K (n_steps, 4, 4) receives, per step and
    RK4 stage (offsets 0, dt/2, dt/2, dt), the joint kinematics (theta1, theta2, dtheta1, dtheta2)."""
    n = layout.STATE_DIM
    k1 = np.zeros(n)
    k2 = np.zeros(n)
    k3 = np.zeros(n)
    k4 = np.zeros(n)
    tmp = s.copy()
    a, b = layout.CPG_SIDE_START, layout.CPG_SIDE_END
    for j in range(n_steps):
        K[j, 0, 0], K[j, 0, 1], K[j, 0, 2], K[j, 0, 3] = cpg_rhs(s, inp, P, k1)
        for i in range(a, b):
            tmp[i] = s[i] + 0.5 * dt * k1[i]
        K[j, 1, 0], K[j, 1, 1], K[j, 1, 2], K[j, 1, 3] = cpg_rhs(tmp, inp, P, k2)
        for i in range(a, b):
            tmp[i] = s[i] + 0.5 * dt * k2[i]
        K[j, 2, 0], K[j, 2, 1], K[j, 2, 2], K[j, 2, 3] = cpg_rhs(tmp, inp, P, k3)
        for i in range(a, b):
            tmp[i] = s[i] + dt * k3[i]
        K[j, 3, 0], K[j, 3, 1], K[j, 3, 2], K[j, 3, 3] = cpg_rhs(tmp, inp, P, k4)
        for i in range(a, b):
            s[i] = s[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def current_forecast_one(cp, t0, dt, n_steps, P, F):
    """F (2 n_steps + 1, 2): world current at t0, t0 + dt/2, t1, t1 + dt/2, ..., t_n, where the step
    times accumulate t_{j+1} = t_j + dt exactly as the body integration does."""
    t = t0
    for j in range(n_steps):
        F[2 * j, 0], F[2 * j, 1] = current_velocity(cp, t, P)
        F[2 * j + 1, 0], F[2 * j + 1, 1] = current_velocity(cp, t + 0.5 * dt, P)
        t += dt
    F[2 * n_steps, 0], F[2 * n_steps, 1] = current_velocity(cp, t, P)


@njit(cache=True)
def body_advance_one(s, t0, dt, n_steps, K, F, P, flags):
    """In place on the body side of s: n_steps RK4 steps driven by K (cpg_advance_one) and F
    (current_forecast_one). Returns the new time."""
    n = layout.STATE_DIM
    k1 = np.zeros(n)
    k2 = np.zeros(n)
    k3 = np.zeros(n)
    k4 = np.zeros(n)
    tmp = s.copy()
    t = t0
    for j in range(n_steps):
        f0, fh, f1 = 2 * j, 2 * j + 1, 2 * j + 2
        body_rhs(s, K[j, 0, 0], K[j, 0, 1], K[j, 0, 2], K[j, 0, 3], F[f0, 0], F[f0, 1], P, flags, k1)
        for i in layout.BODY_SIDE:
            tmp[i] = s[i] + 0.5 * dt * k1[i]
        body_rhs(tmp, K[j, 1, 0], K[j, 1, 1], K[j, 1, 2], K[j, 1, 3], F[fh, 0], F[fh, 1], P, flags, k2)
        for i in layout.BODY_SIDE:
            tmp[i] = s[i] + 0.5 * dt * k2[i]
        body_rhs(tmp, K[j, 2, 0], K[j, 2, 1], K[j, 2, 2], K[j, 2, 3], F[fh, 0], F[fh, 1], P, flags, k3)
        for i in layout.BODY_SIDE:
            tmp[i] = s[i] + dt * k3[i]
        body_rhs(tmp, K[j, 3, 0], K[j, 3, 1], K[j, 3, 2], K[j, 3, 3], F[f1, 0], F[f1, 1], P, flags, k4)
        for i in layout.BODY_SIDE:
            s[i] = s[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        t += dt
    return t


@njit(cache=True)
def _advance_one(s, t0, dt, n_steps, inp, cp, P, flags):
    K = np.empty((n_steps, 4, 4))
    F = np.empty((2 * n_steps + 1, 2))
    cpg_advance_one(s, dt, n_steps, inp, P, K)
    current_forecast_one(cp, t0, dt, n_steps, P, F)
    return body_advance_one(s, t0, dt, n_steps, K, F, P, flags)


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
