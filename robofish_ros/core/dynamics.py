r"""Planar rigid-body dynamics of the fish with quasi-steady tail drag (paper eqs. 1-13).

Body frame at the centre of mass, x forward, y to the fish's left (port), yaw r positive
counter-clockwise. With the velocity relative to the water nu_r = (u, v, r):

    eta_dot = J(psi) nu_r + (V_c, 0)                               (eq. 2 with Fossen's current)
    M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau_hyd             (eq. 5)
    M = diag(m11, m22, m33)                                        (eq. 6)
    C(nu) nu = (-m22 v r, m11 u r, (m22 - m11) u v)                (eq. 7, skew-symmetric)
    D(nu) nu = ((du + duu|u|) u, (dv + dvv|v|) v, (dr + drr|r|) r) (eq. 8)

Tail: joint 1 sits ``a`` behind the CoM; link i points backwards at relative angle
phi_1 = theta_1, phi_2 = theta_1 + theta_2, *positive toward the fish's left*:
tangent t_i = (-cos phi_i, sin phi_i), normal n_i = dt_i/dphi_i = (sin phi_i, cos phi_i).
Each link's centre moves through the water with V_i = (u - r y_c, v + r x_c) + c_dot_i (eq. 9);
F_i = -1/2 rho A_i (C_N V_N|V_N| n_i + C_T V_T|V_T| t_i) (eqs. 10-12), and
tau_hyd = sum_i (F_x, F_y, x_c F_y - y_c F_x) (eq. 13). Thrust comes only from the travelling
wave: with theta_dot = 0 the tail is pure drag.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import params
@njit(cache=True)
def link_trig(th1, th2):
    """(sin phi_1, cos phi_1, sin phi_2, cos phi_2) of the absolute link angles phi_1 = th1, phi_2 = th1 +
    th2: all the trigonometry the tail's functions read. One body_rhs stage computes it once and hands it
    to each (the *_of functions); the values are those each computed itself before, so the bits are too."""
    p2 = th1 + th2
    return math.sin(th1), math.cos(th1), math.sin(p2), math.cos(p2)


@njit(cache=True)
def tail_points_of(trig, P):
    """:func:`tail_points` from :func:`link_trig`'s values."""
    s1, k1, s2, k2 = trig
    a, L1, L2 = P[params.P_A_JOINT], P[params.P_L1], P[params.P_L2]
    t1x, t1y = -k1, s1
    t2x, t2y = -k2, s2
    j2x, j2y = -a + L1 * t1x, L1 * t1y
    return (-a + 0.5 * L1 * t1x, 0.5 * L1 * t1y,
            j2x + 0.5 * L2 * t2x, j2y + 0.5 * L2 * t2y,
            j2x + L2 * t2x, j2y + L2 * t2y)


@njit(cache=True)
def tail_points(th1, th2, P):
    """Body-frame link centres, joint 2 and tail tip: (c1x, c1y, c2x, c2y, tipx, tipy)."""
    return tail_points_of(link_trig(th1, th2), P)


@njit(cache=True)
def hull_points_body(TH, P):
    """Body-frame nose, CoM, joint 1, joint 2 and tail tip of every fish: (N, 5, 2) from joint angles (N, 2)."""
    n = TH.shape[0]
    out = np.zeros((n, 5, 2))
    a, L1 = P[params.P_A_JOINT], P[params.P_L1]
    for b in range(n):
        th1, th2 = TH[b, 0], TH[b, 1]
        pts = tail_points(th1, th2, P)
        out[b, 0, 0] = 0.5 * P[params.P_L_BODY]
        out[b, 2, 0] = -a
        out[b, 3, 0] = -a - L1 * math.cos(th1)
        out[b, 3, 1] = L1 * math.sin(th1)
        out[b, 4, 0] = pts[4]
        out[b, 4, 1] = pts[5]
    return out


@njit(cache=True)
def tip_lateral_velocity_of(trig, dth1, dth2, P):
    """:func:`tip_lateral_velocity` from :func:`link_trig`'s values."""
    return P[params.P_L1] * trig[1] * dth1 + P[params.P_L2] * trig[3] * (dth1 + dth2)


@njit(cache=True)
def tip_lateral_velocity(th1, th2, dth1, dth2, P):
    """Body-frame lateral velocity of the tail tip due to joint motion (y component of p_dot)."""
    return tip_lateral_velocity_of(link_trig(th1, th2), dth1, dth2, P)


@njit(cache=True)
def _link_force_of(u, v, r, cx, cy, cdx, cdy, sn, cs, area, P):
    """A link's drag (eqs. 10-12) with its angle phi given as sin phi, cos phi."""
    tx, ty = -cs, sn
    nx, ny = sn, cs
    vx = u - r * cy + cdx
    vy = v + r * cx + cdy
    vt = vx * tx + vy * ty
    vn = vx * nx + vy * ny
    k = -0.5 * P[params.P_RHO] * area
    fn = k * P[params.P_CN] * vn * abs(vn)
    ft = k * P[params.P_CT] * vt * abs(vt)
    return fn * nx + ft * tx, fn * ny + ft * ty


@njit(cache=True)
def _link_force(u, v, r, cx, cy, cdx, cdy, phi, area, P):
    return _link_force_of(u, v, r, cx, cy, cdx, cdy, math.sin(phi), math.cos(phi), area, P)


@njit(cache=True)
def link_forces(u, v, r, dth1, dth2, trig, P):
    """The links' centres and drag (eqs. 9-12) at joint rates dth, body velocity relative to the water u,
    v, r, the angles as :func:`link_trig`'s values: (c1x, c1y, c2x, c2y, f1x, f1y, f2x, f2y), body frame.
    What eq. 13 sums (:func:`tail_forces_of`) and what the joints carry (joint_load.drag_moments)."""
    s1, k1, s2, k2 = trig
    a, L1, L2 = P[params.P_A_JOINT], P[params.P_L1], P[params.P_L2]
    dp1, dp2 = dth1, dth1 + dth2
    n1x, n1y = s1, k1
    n2x, n2y = s2, k2
    t1x, t1y = -k1, s1
    t2x, t2y = -k2, s2
    c1x, c1y = -a + 0.5 * L1 * t1x, 0.5 * L1 * t1y
    c2x, c2y = -a + L1 * t1x + 0.5 * L2 * t2x, L1 * t1y + 0.5 * L2 * t2y
    c1dx, c1dy = 0.5 * L1 * n1x * dp1, 0.5 * L1 * n1y * dp1
    c2dx = L1 * n1x * dp1 + 0.5 * L2 * n2x * dp2
    c2dy = L1 * n1y * dp1 + 0.5 * L2 * n2y * dp2
    f1x, f1y = _link_force_of(u, v, r, c1x, c1y, c1dx, c1dy, s1, k1, P[params.P_AREA1], P)
    f2x, f2y = _link_force_of(u, v, r, c2x, c2y, c2dx, c2dy, s2, k2, P[params.P_AREA2], P)
    return c1x, c1y, c2x, c2y, f1x, f1y, f2x, f2y


@njit(cache=True)
def tail_forces_of(links):
    """tau_hyd = (X, Y, N) of eq. 13 from :func:`link_forces`' centres and forces."""
    c1x, c1y, c2x, c2y, f1x, f1y, f2x, f2y = links
    X = f1x + f2x
    Y = f1y + f2y
    N = (c1x * f1y - c1y * f1x) + (c2x * f2y - c2y * f2x)
    return X, Y, N


@njit(cache=True)
def tail_forces(u, v, r, th1, th2, dth1, dth2, P):
    """tau_hyd = (X, Y, N) of eq. 13 from the two links (body frame, about the CoM)."""
    return tail_forces_of(link_forces(u, v, r, dth1, dth2, link_trig(th1, th2), P))


@njit(cache=True)
def body_acceleration(u, v, r, X, Y, N, P, damping_on):
    """nu_r_dot from eq. 5 given the generalised tail force."""
    m11, m22, m33 = P[params.P_M11], P[params.P_M22], P[params.P_M33]
    cu = -m22 * v * r
    cv = m11 * u * r
    cr = (m22 - m11) * u * v
    du = dv = dr = 0.0
    if damping_on:
        du = (P[params.P_DU] + P[params.P_DUU] * abs(u)) * u
        dv = (P[params.P_DV] + P[params.P_DVV] * abs(v)) * v
        dr = (P[params.P_DR] + P[params.P_DRR] * abs(r)) * r
    return (X - cu - du) / m11, (Y - cv - dv) / m22, (N - cr - dr) / m33
