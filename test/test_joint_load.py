"""The joint torques and the joint figures of every evaluation (core/joint_load.py), checked against
computations that do not share its moment arithmetic: virtual work with finite differences of the
model's own link geometry (``tail_points``), Lagrange's equations by finite differences, and hand
computed broadside cases."""

import math

import numpy as np
import pytest

from robofish_ros.core import layout
from robofish_ros.core import params
from robofish_ros.core.dynamics import _link_force, tail_points
from robofish_ros.core.joint_load import joint_torques
from robofish_ros.core.joint_meter import JOINT_STATS_DIM, JS_SAMPLES


def _massless(P):
    P = P.copy()
    P[params.P_LINK1_MASS] = P[params.P_LINK2_MASS] = 0.0
    return P


def _centres(th, P):
    pts = tail_points(th[0], th[1], P)
    return np.array([[pts[0], pts[1]], [pts[2], pts[3]]])


def _jacobian(th, P, h=1e-6):
    """d c_i / d theta_j by central differences of tail_points: (link i, joint j, xy)."""
    out = np.zeros((2, 2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        out[:, j] = (_centres(th + e, P) - _centres(th - e, P)) / (2 * h)
    return out


@pytest.mark.parametrize("state", [(0.35, 0.04, 0.6, 0.3, -0.4, 2.5, -3.0), (0.0, 0.0, 0.0, -0.2, 0.5, -1.0, 4.0),
                                   (-0.1, -0.2, -1.2, 0.6, 0.1, 6.0, 8.0)])
def test_drag_torque_is_minus_the_generalised_drag_force(model, state):
    """Virtual work: tau_j = -sum_i F_i . dc_i/dtheta_j, with F_i the model's own link drag (eqs. 10-12)
    at the link centres moving with c_i' = (dc_i/dtheta) theta' (both by finite differences)."""
    u, v, r, th1, th2, w1, w2 = state
    P = _massless(model.P)
    th, w = np.array([th1, th2]), np.array([w1, w2])
    Jc = _jacobian(th, P)
    c = _centres(th, P)
    tau_ref = np.zeros(2)
    for i, (phi, area) in enumerate(((th1, P[params.P_AREA1]), (th1 + th2, P[params.P_AREA2]))):
        cd = Jc[i, 0] * w[0] + Jc[i, 1] * w[1]
        f = np.array(_link_force(u, v, r, c[i, 0], c[i, 1], cd[0], cd[1], phi, area, P))
        tau_ref -= Jc[i] @ f
    tau = joint_torques(u, v, r, th1, th2, w1, w2, 0.0, 0.0, P)
    np.testing.assert_allclose(tau, tau_ref, rtol=1e-7, atol=1e-10)
    assert abs(tau[0]) > 1e-3  # a real load, not two zeros agreeing


def test_broadside_sweep_by_hand(model):
    """Body at rest, tail straight, joint 2 alone turning at w: link 2's centre moves at w L2 / 2 along
    its normal, F = 1/2 rho C_N A2 (w L2/2)^2 against it; tau_2 = F L2/2, tau_1 = F (L1 + L2/2)."""
    P = _massless(model.P)
    w = 3.0
    F = 0.5 * P[params.P_RHO] * P[params.P_CN] * P[params.P_AREA2] * (w * P[params.P_L2] / 2) ** 2
    tau1, tau2 = joint_torques(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, w, 0.0, 0.0, P)
    assert tau2 == pytest.approx(F * P[params.P_L2] / 2, rel=1e-12)
    assert tau1 == pytest.approx(F * (P[params.P_L1] + P[params.P_L2] / 2), rel=1e-12)
    # the joint drives the motion: positive power
    assert tau2 * w > 0
    # the sizing coefficients (params.sweep_load_coefficients) are the same law: tau_2 = k_2 w |w|,
    # and joint 1 sweeping a straight tail with joint 2 still: k_1 w |w|
    k1, k2 = params.sweep_load_coefficients(P)
    assert tau2 == pytest.approx(k2 * w * w, rel=1e-12)
    tau1, _ = joint_torques(0.0, 0.0, 0.0, 0.0, 0.0, -w, 0.0, 0.0, 0.0, P)
    assert tau1 == pytest.approx(-k1 * w * w, rel=1e-12)


def test_a_single_link_is_a_rod_about_its_end(model):
    """No drag, link 2 alone accelerating from rest about joint 2: tau_2 = m2 L2^2 / 3 theta_2''."""
    P = model.P.copy()
    P[params.P_CN] = P[params.P_CT] = 0.0
    m2, L2 = P[params.P_LINK2_MASS], P[params.P_L2]
    _, tau2 = joint_torques(0.0, 0.0, 0.0, 0.3, -0.2, 0.0, 0.0, 0.0, 7.0, P)
    assert tau2 == pytest.approx(m2 * L2 ** 2 / 3 * 7.0, rel=1e-12)


def test_inertia_torques_follow_lagrange(model):
    """No drag: tau = d/dt dT/dtheta' - dT/dtheta with T = sum 1/2 m_i |c_i'|^2 + 1/2 I_i phi_i'^2, every
    derivative by finite differences of tail_points along a two-joint motion."""
    P = model.P.copy()
    P[params.P_CN] = P[params.P_CT] = 0.0
    m = np.array([P[params.P_LINK1_MASS], P[params.P_LINK2_MASS]])
    inertia = m * np.array([P[params.P_L1], P[params.P_L2]]) ** 2 / 12

    def kinetic(th, w):
        Jc = _jacobian(th, P, 1e-5)
        cd = np.einsum("ijk,j->ik", Jc, w)
        phid = np.array([w[0], w[0] + w[1]])
        return 0.5 * (m * (cd ** 2).sum(axis=1)).sum() + 0.5 * (inertia * phid ** 2).sum()

    def traj(t):  # theta(t), theta'(t), theta''(t)
        a, f = np.array([0.4, 0.5]), np.array([1.7, 2.3])
        ph = np.array([0.0, -1.1])
        x = 2 * np.pi * f * t + ph
        return a * np.sin(x), a * 2 * np.pi * f * np.cos(x), -a * (2 * np.pi * f) ** 2 * np.sin(x)

    t, h, dt = 0.31, 1e-4, 1e-4
    th, w, acc = traj(t)

    def momentum(tt):
        q, qd, _ = traj(tt)
        return np.array([(kinetic(q, qd + e) - kinetic(q, qd - e)) / (2 * h) for e in np.eye(2) * h])

    ddt_p = (momentum(t + dt) - momentum(t - dt)) / (2 * dt)
    dT_dq = np.array([(kinetic(th + e, w) - kinetic(th - e, w)) / (2 * h) for e in np.eye(2) * h])
    tau_ref = ddt_p - dT_dq
    tau = joint_torques(0.0, 0.0, 0.0, th[0], th[1], w[0], w[1], acc[0], acc[1], P)
    np.testing.assert_allclose(tau, tau_ref, rtol=2e-4, atol=1e-6)
    assert np.all(np.abs(tau) > 1e-3)


def test_measured_advance_is_advance_to_the_bit_and_counts_every_step(model):
    """The evaluation's measuring integrator moves the fish exactly as the production one."""
    from robofish_ros.core import currents

    S1 = model.initial_state(3)
    S2 = S1.copy()
    T1, T2 = np.zeros(3), np.zeros(3)
    INP = np.concatenate([model.inputs(2, lam=2.0, kappa=1.2), model.inputs(1, mode=layout.MODE_DIRECT, cmd1=0.4,
                                                                            cmd2=-0.3)])
    CP = np.stack([currents.make("gust", 0.3, 2.0, amplitude=1.0, shift=-7.0)] * 3)
    J = np.zeros((3, JOINT_STATS_DIM))
    for _ in range(30):
        model.advance(S1, T1, INP, CP, 10)
        model.advance_measured(S2, T2, INP, CP, 10, J)
    assert np.array_equal(S1.view(np.int64), S2.view(np.int64)) and np.array_equal(T1, T2)
    assert np.all(J[:, JS_SAMPLES] == 300)


def test_joint_figures_of_a_steady_swim(model):
    """Straight CPG swimming (lambda 0, kappa 1): the figures are those of the joint traces sampled
    independently here (rates from the model's joint kinematics at every step)."""
    from robofish_ros.evaluation.metrics import joint_figures

    S, T = model.initial_state(1), np.zeros(1)
    INP, CP = model.inputs(1), np.zeros((1, layout.CURRENT_DIM))
    model.advance(S, T, INP, CP, 1000)
    J = np.zeros((1, JOINT_STATS_DIM))
    rates = []
    for _ in range(400):
        rates.append(model.joint_kinematics(S[0], INP[0])[2:])
        model.advance_measured(S, T, INP, CP, 1, J)
    rates = np.degrees(np.array(rates))
    fig = joint_figures(J[0])
    assert fig["peak_speed_theta1_dps"] == pytest.approx(np.abs(rates[:, 0]).max(), rel=1e-12)
    assert fig["rms_speed_theta2_dps"] == pytest.approx(math.sqrt((rates[:, 1] ** 2).mean()), rel=1e-12)
    assert 0.1 < fig["peak_torque_theta1_nm"] < 2.0 and fig["mean_power_w"] > 0.0
    assert all(math.isnan(v) for v in joint_figures(None).values())
