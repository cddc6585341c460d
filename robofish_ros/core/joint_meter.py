"""The joint figures of every evaluation: rates, torques (:mod:`.joint_load`) and power, sampled at
the start of every RK4 step while the fish integrates.

:func:`advance_measured` is the split integration of :mod:`.integrator`, step by step, so the states
are those of ``integrator.advance`` to the bit (tested). At every step start it samples the stage-1
joint kinematics (the values the body integrates with, 100 Hz), the joint accelerations by central
differences along the flow of the CPG side (theta'' = grad(theta') . s', step ``FD_TIME`` s), and
the torques with the body's velocity through the water.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import layout
from . import params
from .integrator import body_advance_one, cpg_advance_one, cpg_rhs, current_forecast_one
from .joint_load import joint_torques

# per-fish accumulators of advance_measured (J[b, k])
JS_PEAK_W1, JS_PEAK_W2 = 0, 1          # max |theta_j'|, rad/s
JS_SUM_W1SQ, JS_SUM_W2SQ = 2, 3        # sum of theta_j'^2 over the samples, rad^2/s^2
JS_PEAK_TAU1, JS_PEAK_TAU2 = 4, 5      # max |tau_j|, N m
JS_SUM_POWER = 6                       # sum of tau_1 theta_1' + tau_2 theta_2' over the samples, W
JS_SAMPLES = 7                         # number of samples (RK4 steps)
JS_OVER1, JS_OVER2 = 8, 9              # samples where |tau_j| > stall (1 - |theta_j'| / no_load)
JOINT_STATS_DIM = 10
FD_TIME = 1e-6  # s, the central-difference step of the joint accelerations


@njit(cache=True)
def _sample(s, inp, P, ds, sp, J):
    """Joint rates, torques and power at state s into J (the stage-1 kinematics of the step from s)."""
    th1, th2, w1, w2 = cpg_rhs(s, inp, P, ds)
    a, b = layout.CPG_SIDE_START, layout.CPG_SIDE_END
    scratch = np.zeros(layout.STATE_DIM)
    for i in range(a, b):
        sp[i] = s[i] + FD_TIME * ds[i]
    _, _, wp1, wp2 = cpg_rhs(sp, inp, P, scratch)
    for i in range(a, b):
        sp[i] = s[i] - FD_TIME * ds[i]
    _, _, wm1, wm2 = cpg_rhs(sp, inp, P, scratch)
    acc1 = (wp1 - wm1) / (2.0 * FD_TIME)
    acc2 = (wp2 - wm2) / (2.0 * FD_TIME)
    tau1, tau2 = joint_torques(s[layout.U], s[layout.V], s[layout.R], th1, th2, w1, w2, acc1, acc2, P)
    J[JS_PEAK_W1] = max(J[JS_PEAK_W1], abs(w1))
    J[JS_PEAK_W2] = max(J[JS_PEAK_W2], abs(w2))
    J[JS_SUM_W1SQ] += w1 * w1
    J[JS_SUM_W2SQ] += w2 * w2
    J[JS_PEAK_TAU1] = max(J[JS_PEAK_TAU1], abs(tau1))
    J[JS_PEAK_TAU2] = max(J[JS_PEAK_TAU2], abs(tau2))
    J[JS_SUM_POWER] += tau1 * w1 + tau2 * w2
    J[JS_SAMPLES] += 1.0
    stall, w0 = P[params.P_ACT_STALL], P[params.P_ACT_NO_LOAD]
    if abs(tau1) > stall * (1.0 - abs(w1) / w0):
        J[JS_OVER1] += 1.0
    if abs(tau2) > stall * (1.0 - abs(w2) / w0):
        J[JS_OVER2] += 1.0


@njit(cache=True)
def advance_measured_one(s, t0, dt, n_steps, inp, cp, P, flags, J):
    """The split integration of one fish (as integrator._advance_one, to the bit), sampling the joints
    into J (JOINT_STATS_DIM,) at the start of every step. Returns the new time."""
    K = np.empty((1, 4, 4))
    F = np.empty((3, 2))
    ds = np.zeros(layout.STATE_DIM)
    sp = s.copy()
    t = t0
    for _ in range(n_steps):
        _sample(s, inp, P, ds, sp, J)
        cpg_advance_one(s, dt, 1, inp, P, K)
        current_forecast_one(cp, t, dt, 1, P, F)
        t = body_advance_one(s, t, dt, 1, K, F, P, flags)
    return t


@njit(cache=True)
def advance_measured(S, T, dt, n_steps, INP, CP, P, flags, J):
    """Every fish n_steps RK4 steps in place, its joint figures accumulated into J (N, JOINT_STATS_DIM)."""
    for b in range(S.shape[0]):
        T[b] = advance_measured_one(S[b], T[b], dt, n_steps, INP[b], CP[b], P, flags, J[b])
