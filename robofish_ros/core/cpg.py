r"""Lamprey CPG with sensory neurons (paper eqs. 14-21, 29); weights in ``config/cpg.yaml``.

For joint j and side i (contralateral side i'), tau = tau_0 / kappa (eq. 29):

    EIN_i = A / (1 + exp(CIN_i')) - A/2                                        (17)
    tau CIN_i' = -CIN_i + w_ec EIN_i - w_lc LIN_i                              (15)
    tau LIN_i' = -LIN_i + w_el EIN_i + [j = 2] k_c (A/2) (w_LR LIN_1,i / LIN_ref + w_RL EIN_1,i / (A/2))  (16, 20)
    tau MN_i'  = -MN_i + beta A + w_em EIN_i + w_sm SN_i                       (18)
    y_j = max(MN_L, 0) - max(MN_R, 0),  theta_j = sat(delta_j y_j)             (19, 14)

sat is the fish's mechanical joint limit (``config/fish.yaml: joints``), not in the paper: the
identity up to the knee (above the straight-swimming amplitudes, so eq. 14 holds as written there)
and a tanh approach to the limit beyond it, continuous in value and slope, so joint rates stay
continuous and |theta| < limit whatever lambda does:

    sat(x) = x                                         |x| <= knee
    sat(x) = sign(x) (knee + w tanh((|x| - knee) / w)) |x| >  knee,   w = limit - knee

Sensory neurons (eq. 21), left driven by lambda+ = max(lambda, 0), right by lambda- = max(-lambda, 0):

    tau_res/kappa SN' = -SN + rho lambda+-   if lambda+- >= Omega,  else  tau_rec/kappa SN' = -SN

Sign convention: lambda > 0 excites the left MNs, bends the tail to the fish's left (theta > 0)
and turns the fish left (counter-clockwise, psi increasing). Joint rates come from the MN
derivatives, never from finite differences.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import layout
from . import params
@njit(cache=True)
def joint_saturation(x, P):
    """(sat(x), sat'(x)): the mechanical joint limit applied to an unlimited joint angle x (rad)."""
    knee = P[params.P_JOINT_KNEE]
    ax = abs(x)
    if ax <= knee:
        return x, 1.0
    w = P[params.P_JOINT_LIMIT] - knee
    t = math.tanh((ax - knee) / w)
    return math.copysign(knee + w * t, x), 1.0 - t * t


@njit(cache=True)
def joint_saturation_all(x, P):
    """(sat(x), sat'(x), sat''(x)) with one tanh: :func:`joint_saturation` and its curvature, 0 below the
    knee and -2 t (1 - t^2) sign(x) / w above it."""
    knee = P[params.P_JOINT_KNEE]
    ax = abs(x)
    if ax <= knee:
        return x, 1.0, 0.0
    w = P[params.P_JOINT_LIMIT] - knee
    t = math.tanh((ax - knee) / w)
    return math.copysign(knee + w * t, x), 1.0 - t * t, -math.copysign(2.0 * t * (1.0 - t * t) / w, x)


@njit(cache=True)
def _of_four(k, a0, a1, a2, a3):
    """The k-th of four values (k = 2 j + side: joint j, side 0 left, 1 right), without an array."""
    if k < 2:
        return a0 if k == 0 else a1
    return a2 if k == 2 else a3


@njit(cache=True, inline='always')
def cpg_derivatives(s, lam, kappa, P, ds):
    """Write d/dt of the 12 CPG and 2 SN states into ds; return the joint commands
    (theta1, theta2, dtheta1, dtheta2, ddtheta1, ddtheta2): eq. 14's angles, their rates and their
    second derivatives along the flow (the feed-forward of the torque-limited servo, core/actuator.py).

    exp(CIN) of each of the four CINs is taken once: the EINs (eq. 17) of both joints' sides, the
    coupling of joint 2 to joint 1 (eq. 20) and the EINs' rates all read it."""
    A = P[params.P_AMP]
    tau = P[params.P_TAU0] / kappa
    half = 0.5 * A
    # sensory neurons
    lp = lam if lam > 0.0 else 0.0
    lm = -lam if lam < 0.0 else 0.0
    om = P[params.P_SN_OMEGA]
    rho = P[params.P_SN_RHO]
    for side in range(2):
        inp = lp if side == 0 else lm
        x = s[layout.SN_L + side]
        if inp >= om and inp > 0.0:
            ds[layout.SN_L + side] = (-x + rho * inp) * kappa / P[params.P_TAU_RES]
        else:
            ds[layout.SN_L + side] = -x * kappa / P[params.P_TAU_REC]
    # exp(CIN) and EIN (eq. 17) of joint j's side i, k = 2 j + i
    z0, z1 = math.exp(s[layout.CPG0]), math.exp(s[layout.CPG0 + 3])
    z2, z3 = math.exp(s[layout.CPG0 + 6]), math.exp(s[layout.CPG0 + 9])
    e0, e1 = A / (1.0 + z0) - 0.5 * A, A / (1.0 + z1) - 0.5 * A
    e2, e3 = A / (1.0 + z2) - 0.5 * A, A / (1.0 + z3) - 0.5 * A
    th1 = th2 = dth1 = dth2 = 0.0
    dy_1 = dy_2 = 0.0
    slope_1 = slope_2 = curv_1 = curv_2 = 0.0
    for j in range(2):
        base = layout.CPG0 + 6 * j
        yj = 0.0
        dyj = 0.0
        for side in range(2):
            o = base + 3 * side
            cin, lin, mn = s[o], s[o + 1], s[o + 2]
            e = _of_four(2 * j + 1 - side, e0, e1, e2, e3)  # the contralateral EIN
            lin_in = P[params.P_W_EL] * e
            if j == 1:
                e_1 = _of_four(1 - side, e0, e1, e2, e3)
                lin1 = s[layout.CPG0 + 3 * side + 1]
                lin_in += P[params.P_K_C] * half * (P[params.P_W_LR] * lin1 / P[params.P_LIN_REF] + P[params.P_W_RL] * e_1 / half)
            dcin = (-cin + P[params.P_W_EC] * e - P[params.P_W_LC] * lin) / tau
            dlin = (-lin + lin_in) / tau
            dmn = (-mn + P[params.P_BETA] * A + P[params.P_W_EM] * e + P[params.P_W_SM] * s[layout.SN_L + side]) / tau
            ds[o], ds[o + 1], ds[o + 2] = dcin, dlin, dmn
            sgn = 1.0 if side == 0 else -1.0
            if mn > 0.0:
                yj += sgn * mn
                dyj += sgn * dmn
        d = P[params.P_DELTA1] if j == 0 else P[params.P_DELTA2]
        th, slope, curv = joint_saturation_all(d * yj, P)
        if j == 0:
            dy_1, slope_1, curv_1 = dyj, slope, curv
            th1, dth1 = th, slope * d * dyj
        else:
            dy_2, slope_2, curv_2 = dyj, slope, curv
            th2, dth2 = th, slope * d * dyj
    # second derivatives, once every first derivative is known: MN'' = (-MN' + w_em EIN' + w_sm SN') / tau,
    # EIN' = -A z / (1 + z)^2 CIN_contra' (z = exp(CIN_contra)), y'' from the MNs above zero
    ddth1 = ddth2 = 0.0
    for j in range(2):
        base = layout.CPG0 + 6 * j
        ddy = 0.0
        for side in range(2):
            o = base + 3 * side
            oc = base + 3 * (1 - side)
            if s[o + 2] > 0.0:
                z = _of_four(2 * j + 1 - side, z0, z1, z2, z3)
                de = -A * z / ((1.0 + z) * (1.0 + z)) * ds[oc]
                ddmn = (-ds[o + 2] + P[params.P_W_EM] * de + P[params.P_W_SM] * ds[layout.SN_L + side]) / tau
                ddy += ddmn if side == 0 else -ddmn
        d = P[params.P_DELTA1] if j == 0 else P[params.P_DELTA2]
        dyj, slope, curv = (dy_1, slope_1, curv_1) if j == 0 else (dy_2, slope_2, curv_2)
        dd = curv * (d * dyj) ** 2 + slope * d * ddy
        if j == 0:
            ddth1 = dd
        else:
            ddth2 = dd
    return th1, th2, dth1, dth2, ddth1, ddth2


@njit(cache=True)
def joint_angles(s, P):
    """theta_j = sat(delta_j (max(MN_L, 0) - max(MN_R, 0))) from a CPG state (eq. 19, 14)."""
    out = [0.0, 0.0]
    for j in range(2):
        base = layout.CPG0 + 6 * j
        ml, mr = s[base + 2], s[base + 5]
        y = (ml if ml > 0.0 else 0.0) - (mr if mr > 0.0 else 0.0)
        out[j] = joint_saturation(y * (P[params.P_DELTA1] if j == 0 else P[params.P_DELTA2]), P)[0]
    return out[0], out[1]


@njit(cache=True)
def joint_angles_batch(S, INP, P):
    """(N, 2) joint angles: the servo angles (core/actuator.py); in direct-drive mode the servo
    state, under the CPG its command theta_j plus the servo's lag behind it."""
    out = np.empty((S.shape[0], 2))
    for b in range(S.shape[0]):
        if INP[b, layout.IN_MODE] == layout.MODE_DIRECT:
            out[b, 0], out[b, 1] = S[b, layout.SERVO1], S[b, layout.SERVO2]
        else:
            c1, c2 = joint_angles(S[b], P)
            e1, e2 = S[b, layout.SERVO1], S[b, layout.SERVO2]
            out[b, 0] = c1 if e1 == 0.0 else c1 + e1
            out[b, 1] = c2 if e2 == 0.0 else c2 + e2
    return out
