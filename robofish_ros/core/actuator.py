r"""The joint actuator: one waterproof servo per tail joint, the same for every controller.

Every controller's joint command becomes the servo's position command c_j: the CPG's
theta_j = sat(delta_j y_j) (eq. 14), or a direct-drive command (TD3 without CPG, clipped to
``fish.joint_servo.angle_limit``). Each servo runs its own position loop with the command's rate
as feed-forward,

    w_des,j = c_j' + (c_j - theta_j) / T_loop        (T_loop = ``fish.joint_servo.time_constant``)

Torque-speed envelope (``fish.joint_actuator``): at speed w a servo delivers at most
tau_avail(w) = tau_s (1 - |w| / w_0) (stall torque tau_s, no-load speed w_0, linear between).

``envelope: 2`` (the default): the torque-limited servo, integrated with the body
(:func:`servo_torques`, called by ``integrator.body_rhs``). Its speed loop asks for the acceleration
of the commanded motion; the torque that takes is the joint's whole load (the links' drag with the
body moving, their inertia, the reaction with the body, the servo's rotor: ``joint_load.
joint_torques_moving`` + ``P_ROTOR_INERTIA``), the servo gives it within its bounds
(:func:`torque_bounds`, :func:`limit_torque`), and the links accelerate by the tail's mass matrix with
what it gave. No controller gets a torque outside the envelope. The rest of this docstring is
``envelope: 1``, the earlier speed envelope, kept as a switch:

The load is the links' drag (eqs. 10-12, ``joint_load.drag_torques``) at the servo angles and speeds,
with the body at rest in the water. Both links' velocities are linear in the joint rates, so that
drag is quadratic: the load of the rates s w is s^2 M_j(w). The largest s for which joint j stays
inside its envelope solves s^2 |M_j| + s tau_s |w_j| / w_0 = tau_s; its inverse, the demand

    rho_j = (b_j + sqrt(b_j^2 + 4 |M_j| tau_s)) / (2 tau_s),   b_j = tau_s |w_des,j| / w_0,

is <= 1 exactly when joint j can follow (rho_j = 1 on its envelope). The servos turn at

    w = w_des g(rho) / rho,   rho = (rho_1^8 + rho_2^8)^(1/8)  (a smooth max, >= both),

g the identity up to the knee q = ``speed_knee`` and a tanh approach to 1 beyond it (the form of
the joint limit, core/cpg.py): continuous in value and slope, so RK4 keeps its order, and g < 1, so
every joint stays inside its envelope. Below the knee w = w_des exactly. The pair slows together
along the commanded motion (one overloaded joint slows the other: the load of each depends on
both rates, link 2's drag loading joint 1).

The body's motion through the water is not in the actuator's load: the actuator lives on the CPG
side of the model split (core.integrator: the CPG side never reads the body, so the ROS graph's CPG
node runs it). The torque the joint sees while swimming, with the body's motion and the links'
inertia, is measured in every evaluation (:mod:`.joint_meter`), with how often it lies outside the
envelope.

State (the CPG side, ``layout.SERVO1/2``): in direct drive the servo angle theta_j itself
(theta_j' = w, c_j' = 0 for a command held over the control period: the first-order servo of before
when nothing saturates); under the CPG the servo's lag behind its command, e_j = theta_j - c_j
(e_j' = w - c_j'), which stays 0.0 exactly while the demand is below the knee, so theta_j = c_j to
the bit and eq. 14 holds as written in normal swimming. With ``envelope: 0`` nothing limits the
speed and the model is the one before the actuator, bit for bit.
"""

from __future__ import annotations

import math

from numba import njit

from . import params
from .dynamics import link_forces, link_trig
from .joint_load import drag_moments, drag_torques, load_of

SMOOTH_MAX_POWER = 8.0


@njit(cache=True)
def knee_limit(x, top, knee):
    """x up to knee x top, then a smooth approach to ``top`` (continuous value and slope; odd in x)."""
    lin = knee * top
    ax = abs(x)
    if ax <= lin:
        return x
    span = top - lin
    return math.copysign(lin + span * math.tanh((ax - lin) / span), x)


@njit(cache=True)
def demand(w_des, load, P):
    """rho_j: the factor by which joint j's demanded speed (with its drag ``load``) exceeds what the
    servo's torque-speed line allows along the same motion (1: on the envelope)."""
    stall = P[params.P_ACT_STALL]
    b = stall * abs(w_des) / P[params.P_ACT_NO_LOAD]
    return (b + math.sqrt(b * b + 4.0 * abs(load) * stall)) / (2.0 * stall)


@njit(cache=True)
def envelope_scale(th1, th2, w1, w2, P):
    """The factor (<= 1) the servos' demanded speeds w1, w2 are scaled by at joint angles th1, th2;
    exactly 1.0 below the knee, and always 1.0 with the envelope off."""
    if P[params.P_ACT_ON] == 0.0:
        return 1.0
    p, knee = SMOOTH_MAX_POWER, P[params.P_ACT_KNEE]
    # a cheap upper bound of both loads first (|F_i| <= 1/2 rho A_i max(C_N, C_T) |c_i'|^2 times the
    # longest lever): below the knee even so, the exact load cannot be above it -- same result, less work
    L1, L2 = P[params.P_L1], P[params.P_L2]
    k = 0.5 * P[params.P_RHO] * max(P[params.P_CN], P[params.P_CT])
    v1 = 0.5 * L1 * abs(w1)
    v2 = L1 * abs(w1) + 0.5 * L2 * abs(w1 + w2)
    f2 = k * P[params.P_AREA2] * v2 * v2
    b1 = demand(w1, k * P[params.P_AREA1] * v1 * v1 * 0.5 * L1 + f2 * (L1 + 0.5 * L2), P)
    b2 = demand(w2, f2 * 0.5 * L2, P)
    if (b1 ** p + b2 ** p) ** (1.0 / p) <= knee:
        return 1.0
    m1, m2 = drag_torques(0.0, 0.0, 0.0, th1, th2, w1, w2, P)
    r1, r2 = demand(w1, m1, P), demand(w2, m2, P)
    rho = (r1 ** p + r2 ** p) ** (1.0 / p)
    if rho <= knee:
        return 1.0
    return knee_limit(rho, 1.0, knee) / rho


@njit(cache=True)
def servo_rates(th1, th2, w1, w2, P):
    """(theta_1', theta_2'): the servos' speeds when their position loops ask for w1, w2."""
    k = envelope_scale(th1, th2, w1, w2, P)
    if k == 1.0:
        return w1, w2
    return w1 * k, w2 * k


@njit(cache=True)
def servos_direct(x1, x2, c1, c2, P):
    """Direct drive: (theta1, theta2, theta1', theta2') of servos at angles x holding commands c (rad)."""
    tau = P[params.P_TAU_SERVO]
    w1, w2 = servo_rates(x1, x2, (c1 - x1) / tau, (c2 - x2) / tau, P)
    return x1, x2, w1, w2


@njit(cache=True)
def servos_follow(e1, e2, c1, c2, dc1, dc2, P):
    """CPG drive: (theta1, theta2, theta1', theta2', e1', e2') of servos lagging e behind commands c
    (rates dc)."""
    tau = P[params.P_TAU_SERVO]
    th1 = c1 if e1 == 0.0 else c1 + e1  # c + 0.0 would turn a -0.0 command into +0.0
    th2 = c2 if e2 == 0.0 else c2 + e2
    w1, w2 = servo_rates(th1, th2, dc1 - e1 / tau, dc2 - e2 / tau, P)
    return th1, th2, w1, w2, w1 - dc1, w2 - dc2


# ------------------------------------------------------------------------------------------------
# envelope 2: the torque-limited servo. The servo's angle and speed are states, its torque is bounded
# by the torque-speed envelope against the whole load the joint carries (core/joint_load.py:
# the links' drag with the body moving, the links' inertia, the body's motion under them), and the
# links accelerate by what that torque leaves over. See the module docstring of the integrator
# (body_rhs) for where it sits and config/fish.yaml (joint_actuator) for the figures.

@njit(cache=True)
def torque_bounds(w, P):
    """(lo, hi): the torques a servo turning at w can give, N m. Its motor's torque-speed line bounds the
    torque that drives the motion, tau <= tau_s (1 - w / w_0) for w >= 0 (the mirror for w < 0);
    against the motion (braking) the H-bridge can reverse the voltage, and the current limit of the
    stall torque is the bound: |tau| <= tau_s always."""
    stall, x = P[params.P_ACT_STALL], w / P[params.P_ACT_NO_LOAD]
    return -stall * min(1.0, 1.0 + x), stall * min(1.0, 1.0 - x)


# below this share of the stall torque a bound's approach zone stops shrinking (a bound near zero,
# past the no-load speed, keeps a finite slope)
MIN_SPAN_SHARE = 0.1


@njit(cache=True)
def limit_torque(tau, w, P):
    """The torque the servo gives when its loop asks for ``tau`` at speed w: tau itself while it is
    within ``speed_knee`` of either bound (:func:`torque_bounds`), a smooth approach to the bound
    beyond (continuous value and slope, so RK4 keeps its order; never past it)."""
    lo, hi = torque_bounds(w, P)
    stall, keep = P[params.P_ACT_STALL], 1.0 - P[params.P_ACT_KNEE]
    span = keep * max(hi, MIN_SPAN_SHARE * stall)
    start = hi - span
    # (min / max: far out, tanh is 1.0 and start + span may round a bit past the bound)
    if tau > start:
        return min(start + span * math.tanh((tau - start) / span), hi)
    span = keep * max(-lo, MIN_SPAN_SHARE * stall)
    start = lo + span
    if tau < start:
        return max(start - span * math.tanh((start - tau) / span), lo)
    return tau


@njit(cache=True)
def servo_torques(u, v, r, du, dv, dr, th1, th2, w1, w2, c1, c2, dc1, dc2, ddc1, ddc2, P):
    """The torque-limited servos at joint angles th and speeds w, commanded c (rates dc, ddc), the body
    moving at u, v, r (relative to the water) with accelerations du, dv, dr:
    (tau1, tau2, acc1, acc2, saturated). The loop asks for the acceleration

        a_des,j = c_j'' + (w_des,j - w_j) / T_v,   w_des,j = c_j' + (c_j - th_j) / T_p

    (position loop T_p = ``joint_servo.time_constant``, speed loop T_v = ``joint_servo.speed_time_constant``),
    i.e. the torque tau_req = joint_torques_moving(a_des) + J_r a_des (core/joint_load.py; J_r its rotor
    and gears at the joint, ``P_ROTOR_INERTIA``); each servo gives
    ``limit_torque(tau_req_j, w_j)``, and the links accelerate by the mass matrix M of the tail:
    acc = a_des + M^-1 (tau - tau_req). Below the knee acc = a_des exactly (and a servo on its command,
    th = c, w = c', keeps to it to the bit)."""
    trig = link_trig(th1, th2)
    drag = drag_moments(trig, link_forces(u, v, r, w1, w2, trig, P), P)
    return servo_torques_of(u, v, du, dv, dr, r, trig, drag, th1, th2, w1, w2, c1, c2, dc1, dc2, ddc1, ddc2, P)


@njit(cache=True, inline='always')
def servo_torques_of(u, v, du, dv, dr, r, trig, drag, th1, th2, w1, w2, c1, c2, dc1, dc2, ddc1, ddc2, P):
    """:func:`servo_torques` with the links' trigonometry (``dynamics.link_trig``) and their drag's moments
    about the joints (``joint_load.drag_moments``) at these angles and speeds given: what body_rhs has
    computed for the tail's forces already."""
    tp, tv = P[params.P_TAU_SERVO], P[params.P_TAU_SERVO_SPEED]
    a1 = ddc1 + ((dc1 - (th1 - c1) / tp) - w1) / tv
    a2 = ddc2 + ((dc2 - (th2 - c2) / tp) - w2) / tv
    jr = P[params.P_ROTOR_INERTIA]
    q1, q2 = load_of(u, v, du, dv, dr, r, trig, drag[0], drag[1], w1, w2, a1, a2, P)
    q1 += jr * a1
    q2 += jr * a2
    t1, t2 = limit_torque(q1, w1, P), limit_torque(q2, w2, P)
    if t1 == q1 and t2 == q2:
        return t1, t2, a1, a2, False
    b1, b2 = _accelerations_given(trig, t1 - q1, t2 - q2, P)
    return t1, t2, a1 + b1, a2 + b2, True


@njit(cache=True)
def _accelerations_given(trig, r1, r2, P):
    """M^-1 (r1, r2): what the links' accelerations gain when the servos give r more torque than their
    loops asked for, M the tail's mass matrix with the rotors (a saturated servo; out of the inlined
    hot path of :func:`servo_torques_of`)."""
    jr = P[params.P_ROTOR_INERTIA]
    # M's columns: the torques of unit accelerations with every velocity zero (drag and the velocity
    # terms vanish exactly there), the rotors on the diagonal
    d1, d2 = drag_moments(trig, link_forces(0.0, 0.0, 0.0, 0.0, 0.0, trig, P), P)
    m11, m21 = load_of(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, trig, d1, d2, 0.0, 0.0, 1.0, 0.0, P)
    m12, m22 = load_of(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, trig, d1, d2, 0.0, 0.0, 0.0, 1.0, P)
    m11 += jr
    m22 += jr
    det = m11 * m22 - m12 * m21
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m21 * r1) / det
