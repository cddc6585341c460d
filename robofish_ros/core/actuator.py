r"""The joint actuator: one waterproof servo per tail joint, the same for every controller.

Every controller's joint command becomes the servo's position command c_j: the CPG's
theta_j = sat(delta_j y_j) (eq. 14), or a direct-drive command (TD3 without CPG, clipped to
``fish.joint_servo.angle_limit``). The servo runs its own position loop with the command's rate
as feed-forward,

    w_des = c_j' + (c_j - theta_j) / T_loop        (T_loop = ``fish.joint_servo.time_constant``)

and turns at w = speed_limit(w_des): the torque-speed envelope of the servo (stall torque tau_s,
no-load speed w_0, linear between: tau_avail(w) = tau_s (1 - |w| / w_0)) against the load the
joint feels from its own motion, the links' drag k_j w |w| when swept broadside through still
water (``params.sweep_load_coefficients``, from eqs. 10-12), meet at the loaded top speed w*_j:
k_j w*^2 = tau_s (1 - w* / w_0). Faster the servo cannot turn that load. The limit is the identity
up to a knee (``speed_knee`` x w*) and approaches w* with a tanh beyond it, continuous in value
and slope (the form of the joint limit, core/cpg.py), so RK4 keeps its order:

    |w_des| <= q w*:  w = w_des;   else  w = sign(w_des) (q w* + (1 - q) w* tanh((|w_des| - q w*) / ((1 - q) w*)))

The load is the still-water sweep because the actuator lives on the CPG side of the model split
(core.integrator: the CPG side never reads the body, so the ROS graph's CPG node runs it); the
torque the joint really sees while swimming, with the body's motion through the water, is
measured by :mod:`.joint_load` in every evaluation (and how often it lies outside the envelope).

State (the CPG side, ``layout.SERVO1/2``): in direct drive the servo angle theta_j itself
(theta_j' = w, with c_j' = 0 for a command held over the control period: exactly the
first-order servo of before when nothing saturates); under the CPG the servo's lag behind its
command, e_j = theta_j - c_j (e_j' = w - c_j'), which is 0.0 exactly while the limit is not
reached, so theta_j = c_j to the bit and eq. 14 holds as written in normal swimming. With the
envelope off (``envelope: 0``) w* is infinite and the model is today's, bit for bit.
"""

from __future__ import annotations

import math

from numba import njit

from . import params as PP


@njit(cache=True)
def speed_limit(w_des, top, knee):
    """The speed (rad/s) the servo turns at when its position loop asks for w_des: w_des below
    knee x top, a smooth approach to the loaded top speed ``top`` above (inf: no limit)."""
    lin = knee * top
    aw = abs(w_des)
    if aw <= lin:
        return w_des
    span = top - lin
    return math.copysign(lin + span * math.tanh((aw - lin) / span), w_des)


@njit(cache=True)
def servo_direct(x, cmd, joint, P):
    """Direct drive: (theta, theta') of a servo at angle x holding the command cmd (rad)."""
    top = P[PP.P_ACT_TOP1] if joint == 0 else P[PP.P_ACT_TOP2]
    return x, speed_limit((cmd - x) / P[PP.P_TAU_SERVO], top, P[PP.P_ACT_KNEE])


@njit(cache=True)
def servo_follow(lag, c, dc, joint, P):
    """CPG drive: (theta, theta', lag') of a servo lagging ``lag`` behind the command c (rate dc)."""
    top = P[PP.P_ACT_TOP1] if joint == 0 else P[PP.P_ACT_TOP2]
    w = speed_limit(dc - lag / P[PP.P_TAU_SERVO], top, P[PP.P_ACT_KNEE])
    th = c if lag == 0.0 else c + lag  # c + 0.0 would turn a -0.0 command into +0.0
    return th, w, w - dc
