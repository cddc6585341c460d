r"""The torque each tail joint must deliver, from the model's own tail forces (eqs. 10-12).

The body dynamics (eq. 5) treat the tail as massless: its mass is in m, and the links act on the
body only through their drag F_i (eqs. 10-12, applied at the link centres c_i). A real joint
drive must still deliver the moment of that drag, and accelerate the links. With the body frame
of :mod:`.dynamics` (joint 1 at J_1 = (-a, 0), J_2 = J_1 + L_1 t_1, absolute link angles
phi_1 = theta_1, phi_2 = theta_1 + theta_2, t_i = (-cos phi_i, sin phi_i), n_i = dt_i/dphi_i):

* a positive theta turns a link *clockwise* seen from above (t_i(0) = (-1, 0) goes to +y), so a
  joint torque tau_j (the theta_j sense) is a z-moment -tau_j on the links beyond joint j;
* the angular-momentum balance of the links i >= j about J_j (valid about any point when a_i is
  the absolute acceleration of the link centre):

      -tau_j + M_j = sum_{i>=j} [(c_i - J_j) x m_i a_i]_z - I_i phi_i''
      M_j = sum_{i>=j} [(c_i - J_j) x F_i]_z                         (the drag's moment, z up)

  so  tau_j = M_j - sum_{i>=j} [(c_i - J_j) x m_i a_i]_z + sum_{i>=j} I_i phi_i'',  I_i = m_i L_i^2 / 12,
  with c_1'' = (L_1/2)(n_1 phi_1'' - t_1 phi_1'^2),
       c_2'' = L_1 (n_1 phi_1'' - t_1 phi_1'^2) + (L_2/2)(n_2 phi_2'' - t_2 phi_2'^2)
  (dn/dphi = -t). Check: link 2 alone about a fixed joint gives m_2 L_2^2 / 3 phi_2'', a rod about its end.
* equivalently (tested against it, independently, by finite differences of ``tail_points``):
  tau_j = -sum_i F_i . dc_i/dtheta_j (virtual work: the drive cancels the drag's generalised force).
* the mechanical power the joints deliver is P = tau_1 theta_1' + tau_2 theta_2'.

What is left out, and why it is small: the link accelerations are taken relative to the body
frame (the body's own acceleration and rotation act on link masses of 0.1 kg and less); the tail
has no added mass in the model (quasi-steady drag only), so none is in the torque either. The link
masses (``fish.joint_actuator.link*_mass``) enter only this read-out, never eq. 5.

Measured in every evaluation (:func:`advance_measured`): the joint rates, torques and power at the
start of every RK4 step (100 Hz, the stage-1 values the body integrates with); the joint
accelerations by central differences along the flow of the CPG side (theta'' = d theta'/dt =
grad(theta') . s', step ``FD_TIME`` s). The integration itself is the split's, step by step, so the
states are those of :func:`core.integrator.advance` to the bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import layout as L
from . import params as PP
from .dynamics import _link_force
from .integrator import body_advance_one, cpg_advance_one, cpg_rhs, current_forecast_one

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
def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


@njit(cache=True)
def joint_torques(u, v, r, th1, th2, dth1, dth2, ddth1, ddth2, P):
    """(tau_1, tau_2), N m, in the theta sense: what joints 1 and 2 must deliver against the drag
    of eqs. 10-12 (body velocity relative to the water u, v, r) and the links' inertia."""
    a, L1, L2 = P[PP.P_A_JOINT], P[PP.P_L1], P[PP.P_L2]
    m1, m2 = P[PP.P_LINK1_MASS], P[PP.P_LINK2_MASS]
    p1, p2 = th1, th1 + th2
    dp1, dp2 = dth1, dth1 + dth2
    ddp1, ddp2 = ddth1, ddth1 + ddth2
    t1x, t1y = -math.cos(p1), math.sin(p1)
    t2x, t2y = -math.cos(p2), math.sin(p2)
    n1x, n1y = math.sin(p1), math.cos(p1)
    n2x, n2y = math.sin(p2), math.cos(p2)
    j1x, j1y = -a, 0.0
    j2x, j2y = j1x + L1 * t1x, j1y + L1 * t1y
    c1x, c1y = j1x + 0.5 * L1 * t1x, j1y + 0.5 * L1 * t1y
    c2x, c2y = j2x + 0.5 * L2 * t2x, j2y + 0.5 * L2 * t2y
    # the drag of each link, exactly as tail_forces computes it
    c1dx, c1dy = 0.5 * L1 * n1x * dp1, 0.5 * L1 * n1y * dp1
    c2dx = L1 * n1x * dp1 + 0.5 * L2 * n2x * dp2
    c2dy = L1 * n1y * dp1 + 0.5 * L2 * n2y * dp2
    f1x, f1y = _link_force(u, v, r, c1x, c1y, c1dx, c1dy, p1, P[PP.P_AREA1], P)
    f2x, f2y = _link_force(u, v, r, c2x, c2y, c2dx, c2dy, p2, P[PP.P_AREA2], P)
    # link-centre accelerations in the body frame
    e1x = n1x * ddp1 - t1x * dp1 * dp1
    e1y = n1y * ddp1 - t1y * dp1 * dp1
    a1x, a1y = 0.5 * L1 * e1x, 0.5 * L1 * e1y
    a2x = L1 * e1x + 0.5 * L2 * (n2x * ddp2 - t2x * dp2 * dp2)
    a2y = L1 * e1y + 0.5 * L2 * (n2y * ddp2 - t2y * dp2 * dp2)
    i1, i2 = m1 * L1 * L1 / 12.0, m2 * L2 * L2 / 12.0
    tau2 = _cross(c2x - j2x, c2y - j2y, f2x, f2y) - m2 * _cross(c2x - j2x, c2y - j2y, a2x, a2y) + i2 * ddp2
    tau1 = (_cross(c1x - j1x, c1y - j1y, f1x, f1y) + _cross(c2x - j1x, c2y - j1y, f2x, f2y)
            - m1 * _cross(c1x - j1x, c1y - j1y, a1x, a1y) - m2 * _cross(c2x - j1x, c2y - j1y, a2x, a2y)
            + i1 * ddp1 + i2 * ddp2)
    return tau1, tau2


@njit(cache=True)
def _sample(s, inp, P, ds, sp, J):
    """Joint rates, torques and power at state s into J (the stage-1 kinematics of the step from s)."""
    th1, th2, w1, w2 = cpg_rhs(s, inp, P, ds)
    a, b = L.CPG_SIDE_START, L.CPG_SIDE_END
    scratch = np.zeros(L.STATE_DIM)
    for i in range(a, b):
        sp[i] = s[i] + FD_TIME * ds[i]
    _, _, wp1, wp2 = cpg_rhs(sp, inp, P, scratch)
    for i in range(a, b):
        sp[i] = s[i] - FD_TIME * ds[i]
    _, _, wm1, wm2 = cpg_rhs(sp, inp, P, scratch)
    acc1 = (wp1 - wm1) / (2.0 * FD_TIME)
    acc2 = (wp2 - wm2) / (2.0 * FD_TIME)
    tau1, tau2 = joint_torques(s[L.U], s[L.V], s[L.R], th1, th2, w1, w2, acc1, acc2, P)
    J[JS_PEAK_W1] = max(J[JS_PEAK_W1], abs(w1))
    J[JS_PEAK_W2] = max(J[JS_PEAK_W2], abs(w2))
    J[JS_SUM_W1SQ] += w1 * w1
    J[JS_SUM_W2SQ] += w2 * w2
    J[JS_PEAK_TAU1] = max(J[JS_PEAK_TAU1], abs(tau1))
    J[JS_PEAK_TAU2] = max(J[JS_PEAK_TAU2], abs(tau2))
    J[JS_SUM_POWER] += tau1 * w1 + tau2 * w2
    J[JS_SAMPLES] += 1.0
    stall, w0 = P[PP.P_ACT_STALL], P[PP.P_ACT_NO_LOAD]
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
    ds = np.zeros(L.STATE_DIM)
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
