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

:func:`joint_torques` takes the link accelerations relative to the body frame. :func:`joint_torques_moving`
is the whole load: the absolute acceleration of each link centre c_i (body-frame position p_i) in
body-frame components,

    a_i = (u' - r v, v' + r u) + r' z x p_i - r^2 p_i + 2 r z x p_i' + p_i''     (z x (x, y) = (-y, x))

and the links' absolute angular accelerations r' - phi_i'' (z sense), with the body's velocity
relative to the water standing in for its velocity over ground (exact in a uniform steady current;
a gust's own acceleration, at most ~0.1 m/s^2 on link masses of 0.17 kg, is left out). The torque-limited
servo (core/actuator.py, envelope 2) limits this torque, and the meter measures it. The tail has no
added mass in the model (quasi-steady drag only), so none is in the torque either. The link masses
(``fish.joint_actuator.link*_mass``) enter only the joints, never eq. 5 (the body treats the tail as
massless: its mass is in m).

Measured in every evaluation by :mod:`.joint_meter`; the joint servo (:mod:`.actuator`) limits its
speed against :func:`drag_torques` with the body at rest.
"""

from __future__ import annotations


from numba import njit

from . import params
from .dynamics import link_forces, link_trig


@njit(cache=True)
def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


@njit(cache=True)
def _links(trig, P):
    """The tail's geometry in the body frame at absolute link angles given as ``dynamics.link_trig``'s
    values: the link directions t_i, their normals n_i, joint 1's x (J_1 = (-a, 0)), joint 2 and the
    link centres c_i."""
    s1, k1, s2, k2 = trig
    a, L1, L2 = P[params.P_A_JOINT], P[params.P_L1], P[params.P_L2]
    t1x, t1y = -k1, s1
    t2x, t2y = -k2, s2
    n1x, n1y = s1, k1
    n2x, n2y = s2, k2
    j1x = -a
    j2x, j2y = j1x + L1 * t1x, L1 * t1y
    c1x, c1y = j1x + 0.5 * L1 * t1x, 0.5 * L1 * t1y
    c2x, c2y = j2x + 0.5 * L2 * t2x, j2y + 0.5 * L2 * t2y
    return t1x, t1y, t2x, t2y, n1x, n1y, n2x, n2y, j1x, j2x, j2y, c1x, c1y, c2x, c2y


@njit(cache=True)
def drag_moments(trig, links, P):
    """(M_1, M_2), N m, theta sense: the moments about joints 1 and 2 of the links' drag as
    ``dynamics.link_forces`` gives it (``links``), the angles as ``dynamics.link_trig``'s values."""
    a, L1 = P[params.P_A_JOINT], P[params.P_L1]
    s1, k1 = trig[0], trig[1]
    c1x, c1y, c2x, c2y, f1x, f1y, f2x, f2y = links
    j1x = -a
    j2x, j2y = j1x + L1 * -k1, L1 * s1
    m2 = _cross(c2x - j2x, c2y - j2y, f2x, f2y)
    m1 = _cross(c1x - j1x, c1y, f1x, f1y) + _cross(c2x - j1x, c2y, f2x, f2y)
    return m1, m2


@njit(cache=True)
def drag_torques(u, v, r, th1, th2, dth1, dth2, P):
    """(M_1, M_2), N m, theta sense: the moment of the links' drag (eqs. 10-12, exactly as
    ``tail_forces`` computes it) about joints 1 and 2, body velocity relative to the water u, v, r."""
    trig = link_trig(th1, th2)
    return drag_moments(trig, link_forces(u, v, r, dth1, dth2, trig, P), P)


@njit(cache=True)
def joint_torques(u, v, r, th1, th2, dth1, dth2, ddth1, ddth2, P):
    """(tau_1, tau_2), N m, in the theta sense: what joints 1 and 2 must deliver against the drag
    of eqs. 10-12 (body velocity relative to the water u, v, r) and the links' inertia, the body frame
    taken as inertial (no acceleration, no rotation: the load of the links alone)."""
    trig = link_trig(th1, th2)
    d1, d2 = drag_moments(trig, link_forces(u, v, r, dth1, dth2, trig, P), P)
    return load_of(u, v, 0.0, 0.0, 0.0, 0.0, trig, d1, d2, dth1, dth2, ddth1, ddth2, P)


@njit(cache=True)
def joint_torques_moving(u, v, r, du, dv, dr, th1, th2, dth1, dth2, ddth1, ddth2, P):
    """(tau_1, tau_2), N m, theta sense: the whole load of joints 1 and 2 -- the links' drag (body
    velocity relative to the water u, v, r), their inertia under joint accelerations ddth, and the
    body's own motion under them (accelerations du, dv, dr; module docstring)."""
    trig = link_trig(th1, th2)
    d1, d2 = drag_moments(trig, link_forces(u, v, r, dth1, dth2, trig, P), P)
    return load_of(u, v, du, dv, dr, r, trig, d1, d2, dth1, dth2, ddth1, ddth2, P)


@njit(cache=True, inline='always')
def load_of(u, v, du, dv, dr, rf, trig, d1, d2, dth1, dth2, ddth1, ddth2, P):
    """The joints' load: the drag's moments d1, d2 (:func:`drag_moments`), the links' inertia in a body
    frame moving at u, v relative to the water, accelerating at du, dv (its origin) and dr, turning at rf
    (its yaw rate r, or 0 for the links alone); the angles as ``dynamics.link_trig``'s values."""
    L1, L2 = P[params.P_L1], P[params.P_L2]
    m1, m2 = P[params.P_LINK1_MASS], P[params.P_LINK2_MASS]
    dp1, dp2 = dth1, dth1 + dth2
    ddp1, ddp2 = ddth1, ddth1 + ddth2
    t1x, t1y, t2x, t2y, n1x, n1y, n2x, n2y, j1x, j2x, j2y, c1x, c1y, c2x, c2y = _links(trig, P)
    # link-centre velocities and accelerations relative to the body frame
    v1x, v1y = 0.5 * L1 * n1x * dp1, 0.5 * L1 * n1y * dp1
    v2x = L1 * n1x * dp1 + 0.5 * L2 * n2x * dp2
    v2y = L1 * n1y * dp1 + 0.5 * L2 * n2y * dp2
    e1x = n1x * ddp1 - t1x * dp1 * dp1
    e1y = n1y * ddp1 - t1y * dp1 * dp1
    a1x, a1y = 0.5 * L1 * e1x, 0.5 * L1 * e1y
    a2x = L1 * e1x + 0.5 * L2 * (n2x * ddp2 - t2x * dp2 * dp2)
    a2y = L1 * e1y + 0.5 * L2 * (n2y * ddp2 - t2y * dp2 * dp2)
    # the frame's part: origin, angular acceleration, centripetal, Coriolis
    ox, oy = du - rf * v, dv + rf * u
    a1x += ox - dr * c1y - rf * rf * c1x - 2.0 * rf * v1y
    a1y += oy + dr * c1x - rf * rf * c1y + 2.0 * rf * v1x
    a2x += ox - dr * c2y - rf * rf * c2x - 2.0 * rf * v2y
    a2y += oy + dr * c2x - rf * rf * c2y + 2.0 * rf * v2x
    i1, i2 = m1 * L1 * L1 / 12.0, m2 * L2 * L2 / 12.0
    # absolute angular accelerations in the theta sense: phi_i'' - r'
    tau2 = d2 - m2 * _cross(c2x - j2x, c2y - j2y, a2x, a2y) + i2 * (ddp2 - dr)
    tau1 = (d1 - m1 * _cross(c1x - j1x, c1y, a1x, a1y) - m2 * _cross(c2x - j1x, c2y, a2x, a2y)
            + i1 * (ddp1 - dr) + i2 * (ddp2 - dr))
    return tau1, tau2
