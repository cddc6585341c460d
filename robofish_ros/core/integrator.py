"""The coupled fish + CPG ODE, its RK4 step, and batched stepping over N fish.

``rhs`` is the single source of truth: the RK4 integrator, the ``solve_ivp`` cross-check, the
Gymnasium environments and the ROS nodes all call it. ``flags`` switch physics terms off for
invariant tests (bit 0 damping, bit 1 tail forces, bit 2 current).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from . import layout as L
from . import params as PP
from .cpg import cpg_derivatives
from .currents import current_velocity
from .dynamics import body_acceleration, tail_forces, tail_points, tip_lateral_velocity

FLAG_DAMPING, FLAG_TAIL, FLAG_CURRENT = 1, 2, 4
FLAGS_ALL = FLAG_DAMPING | FLAG_TAIL | FLAG_CURRENT


@njit(cache=True)
def rhs(s, t, inp, cp, P, flags, ds):
    """ds = f(s, t) for one fish; inputs held constant over the call."""
    for k in range(L.STATE_DIM):
        ds[k] = 0.0
    if inp[L.IN_MODE] == L.MODE_DIRECT:
        lim = P[PP.P_SERVO_LIMIT]
        c1 = min(max(inp[L.IN_CMD1], -lim), lim)
        c2 = min(max(inp[L.IN_CMD2], -lim), lim)
        th1, th2 = s[L.SERVO1], s[L.SERVO2]
        dth1 = (c1 - th1) / P[PP.P_TAU_SERVO]
        dth2 = (c2 - th2) / P[PP.P_TAU_SERVO]
        ds[L.SERVO1], ds[L.SERVO2] = dth1, dth2
    else:
        th1, th2, dth1, dth2 = cpg_derivatives(s, inp[L.IN_LAMBDA], inp[L.IN_KAPPA], P, ds)
    psi, u, v, r = s[L.PSI], s[L.U], s[L.V], s[L.R]
    X = Y = N = 0.0
    if flags & FLAG_TAIL:
        X, Y, N = tail_forces(u, v, r, th1, th2, dth1, dth2, P)
    du, dv, dr = body_acceleration(u, v, r, X, Y, N, P, (flags & FLAG_DAMPING) != 0)
    cx = cy = 0.0
    if flags & FLAG_CURRENT:
        cx, cy = current_velocity(cp, t, P)
    c, sn = math.cos(psi), math.sin(psi)
    xd = c * u - sn * v + cx
    yd = sn * u + c * v + cy
    ds[L.X], ds[L.Y], ds[L.PSI] = xd, yd, r
    ds[L.U], ds[L.V], ds[L.R] = du, dv, dr
    # observation filters and running integrals ride along in the same ODE
    pts = tail_points(th1, th2, P)
    ytip = pts[5]
    vtip = tip_lateral_velocity(th1, th2, dth1, dth2, P)
    ds[L.YDOT_LP] = (vtip - s[L.YDOT_LP]) / P[PP.P_TAU_YDOT]
    te = P[PP.P_TAU_EST]
    dev = ytip - s[L.TIP_MEAN]
    ds[L.TIP_MEAN] = dev / P[PP.P_TAU_MEAN]
    ds[L.TIP_VAR] = (dev * dev - s[L.TIP_VAR]) / te
    ds[L.TIPV_SQ] = (vtip * vtip - s[L.TIPV_SQ]) / te
    ds[L.TIP_VAR2] = (s[L.TIP_VAR] - s[L.TIP_VAR2]) / te
    ds[L.TIPV_SQ2] = (s[L.TIPV_SQ] - s[L.TIPV_SQ2]) / te
    ds[L.ENERGY] = s[L.YDOT_LP] * s[L.YDOT_LP]
    ds[L.PATH] = math.sqrt(xd * xd + yd * yd)


@njit(cache=True)
def rk4_step(s, t, dt, inp, cp, P, flags, out, k1, k2, k3, k4, tmp):
    n = L.STATE_DIM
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


@njit(cache=True)
def _advance_one(s, t0, dt, n_steps, inp, cp, P, flags):
    n = L.STATE_DIM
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


@njit(cache=True, parallel=True)
def advance_batch_parallel(S, T, dt, n_steps, INP, CP, P, flags):
    for b in prange(S.shape[0]):
        T[b] = _advance_one(S[b], T[b], dt, n_steps, INP[b], CP[b], P, flags)


@njit(cache=True)
def advance_batch_serial(S, T, dt, n_steps, INP, CP, P, flags):
    for b in range(S.shape[0]):
        T[b] = _advance_one(S[b], T[b], dt, n_steps, INP[b], CP[b], P, flags)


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
    ds = np.empty(L.STATE_DIM)
    rhs(np.ascontiguousarray(s, dtype=np.float64), float(t), inp, cp, P, flags, ds)
    return ds
