"""Pack the YAML configuration into the flat parameter vector the compiled kernels read.

Kernels index ``P`` with the module constants below; ``pack`` converts units (deg -> rad) and
validates ranges so that a bad config fails here with the key's name, not inside the physics.
"""

from __future__ import annotations

import math

import numpy as np

from . import config as _config

# Indices into P, written out so that readers and linters find every name (numba reads them as constants).
# geometry
P_L_BODY = 0
P_L1 = 1
P_L2 = 2
P_A_JOINT = 3
# inertia (diagonal M = M_RB + M_A)
P_M11 = 4
P_M22 = 5
P_M33 = 6
# damping
P_DU = 7
P_DUU = 8
P_DV = 9
P_DVV = 10
P_DR = 11
P_DRR = 12
# tail
P_AREA1 = 13
P_AREA2 = 14
P_CN = 15
P_CT = 16
P_RHO = 17
# mechanical joint limit and its soft knee (both joints, both drive modes), rad
P_JOINT_LIMIT = 18
P_JOINT_KNEE = 19
# servo (no-CPG baseline)
P_TAU_SERVO = 20
P_SERVO_LIMIT = 21
# CPG
P_TAU0 = 22
P_AMP = 23
P_BETA = 24
P_W_EC = 25
P_W_LC = 26
P_W_EL = 27
P_W_EM = 28
P_W_SM = 29
P_W_LR = 30
P_W_RL = 31
P_K_C = 32
P_LIN_REF = 33
P_DELTA1 = 34
P_DELTA2 = 35
P_TAU_RES = 36
P_TAU_REC = 37
P_SN_RHO = 38
P_SN_OMEGA = 39
# estimators
P_TAU_YDOT = 40
P_TAU_EST = 41
P_TAU_MEAN = 42
# gust shape
P_GUST_T1 = 43
P_GUST_T2 = 44
P_GUST_SIGMA = 45
P_GUST_PEAK_K = 46
# joint actuator (core/actuator.py) and the joint-torque read-out (core/joint_load.py)
P_LINK1_MASS = 47
P_LINK2_MASS = 48
P_ACT_ON = 49         # 1.0: the torque-speed envelope limits the joint speeds; 0.0: nothing does
P_ACT_STALL = 50      # stall torque, N m
P_ACT_NO_LOAD = 51    # no-load speed, rad/s
P_ACT_KNEE = 52       # demand (fraction of the envelope) below which the speed is not limited at all
N_PARAMS = 53


def pack(cfg: _config.Config | None = None) -> np.ndarray:
    c = cfg if cfg is not None else _config.default()
    pos = lambda k: c.num(k, lo=1e-12)  # noqa: E731 - strictly positive
    nonneg = lambda k: c.num(k, lo=0.0)  # noqa: E731
    P = np.zeros(N_PARAMS)
    g = "fish.geometry."
    P[P_L_BODY] = pos(g + "body_length")
    P[P_L1] = pos(g + "link1_length")
    P[P_L2] = pos(g + "link2_length")
    P[P_A_JOINT] = nonneg(g + "com_to_joint1")
    i = "fish.inertia."
    P[P_M11] = pos(i + "mass") + nonneg(i + "added_mass_surge")
    P[P_M22] = pos(i + "mass") + nonneg(i + "added_mass_sway")
    P[P_M33] = pos(i + "yaw_inertia") + nonneg(i + "added_yaw_inertia")
    d = "fish.damping."
    P[P_DU], P[P_DUU] = nonneg(d + "surge_linear"), nonneg(d + "surge_quadratic")
    P[P_DV], P[P_DVV] = nonneg(d + "sway_linear"), nonneg(d + "sway_quadratic")
    P[P_DR], P[P_DRR] = nonneg(d + "yaw_linear"), nonneg(d + "yaw_quadratic")
    t = "fish.tail."
    P[P_AREA1], P[P_AREA2] = nonneg(t + "link1_area"), nonneg(t + "link2_area")
    P[P_CN], P[P_CT] = nonneg(t + "normal_drag_coeff"), nonneg(t + "tangential_drag_coeff")
    P[P_RHO] = pos("fish.water.density")
    P[P_JOINT_LIMIT] = math.radians(pos("fish.joints.angle_limit"))
    P[P_JOINT_KNEE] = math.radians(pos("fish.joints.soft_knee"))
    if not P[P_JOINT_KNEE] < P[P_JOINT_LIMIT]:  # load() refuses this already; an override() may not have
        raise _config.ConfigError("config key 'fish.joints.soft_knee' must be below 'fish.joints.angle_limit'")
    P[P_TAU_SERVO] = pos("fish.joint_servo.time_constant")
    P[P_SERVO_LIMIT] = math.radians(pos("fish.joint_servo.angle_limit"))
    o = "cpg.oscillator."
    P[P_TAU0] = pos(o + "tau")
    P[P_AMP] = pos(o + "amplitude_A")
    P[P_BETA] = nonneg(o + "beta")
    P[P_W_EC], P[P_W_LC] = nonneg(o + "w_ein_cin"), nonneg(o + "w_lin_cin")
    P[P_W_EL], P[P_W_EM] = nonneg(o + "w_ein_lin"), nonneg(o + "w_ein_mn")
    P[P_W_SM] = nonneg(o + "w_sn_mn")
    alpha = c.num("cpg.coupling.alpha", lo=1e-9, hi=1.0)
    gamma = c.num("cpg.coupling.gamma", lo=1e-9, hi=1.0)
    P[P_W_LR] = alpha / (alpha + gamma)  # eq. 20, excitatory LIN -> LIN
    P[P_W_RL] = -gamma / (alpha + gamma)  # eq. 20, inhibitory EIN -> LIN
    P[P_K_C] = nonneg("cpg.coupling.k_c")
    P[P_LIN_REF] = pos("cpg.coupling.lin_ref")
    delta = c["cpg.output.delta"]
    if not (isinstance(delta, list) and len(delta) == 2):
        raise _config.ConfigError(f"config key 'cpg.output.delta' must be a list of 2 numbers, got {delta!r}")
    P[P_DELTA1], P[P_DELTA2] = float(delta[0]), float(delta[1])
    s = "cpg.sensory."
    P[P_TAU_RES], P[P_TAU_REC] = pos(s + "tau_res"), pos(s + "tau_rec")
    P[P_SN_RHO], P[P_SN_OMEGA] = nonneg(s + "rho"), nonneg(s + "threshold")
    P[P_TAU_YDOT] = pos("cpg.estimators.tail_speed_filter_tau")
    P[P_TAU_EST] = pos("cpg.estimators.beat_estimator_tau")
    P[P_TAU_MEAN] = pos("cpg.estimators.tail_mean_tau")
    gu = "currents.gust."
    P[P_GUST_T1], P[P_GUST_T2] = nonneg(gu + "pulse1_time"), nonneg(gu + "pulse2_time")
    P[P_GUST_SIGMA] = pos(gu + "pulse_width")
    P[P_GUST_PEAK_K] = nonneg(gu + "peak_gain")
    _pack_actuator(c, P)
    return P


def sweep_load_coefficients(P: np.ndarray) -> tuple[float, float]:
    """(k_1, k_2), N m s^2: the drag moment k_j w |w| of the links beyond joint j swept broadside at
    w rad/s through still water, tail straight and the other joint still (eqs. 10-12 with
    u = v = r = 0; the tangential drag does no work broadside). Sizing figures for one joint alone
    (the servo, core/actuator.py, takes the load of both joints' motion)."""
    half_rho_cn = 0.5 * P[P_RHO] * P[P_CN]
    l1, l2 = P[P_L1], P[P_L2]
    k1 = half_rho_cn * (P[P_AREA1] * (0.5 * l1) ** 3 + P[P_AREA2] * (l1 + 0.5 * l2) ** 3)
    k2 = half_rho_cn * P[P_AREA2] * (0.5 * l2) ** 3
    return k1, k2


def loaded_top_speed(k: float, stall: float, no_load: float) -> float:
    """The speed (rad/s) where the servo's torque-speed line tau = stall (1 - w / no_load) meets a
    sweep load k w^2: the root of k w^2 + (stall / no_load) w - stall = 0 (stable form)."""
    b = stall / no_load
    return 2.0 * stall / (b + math.sqrt(b * b + 4.0 * k * stall))


def _pack_actuator(c: _config.Config, P: np.ndarray) -> None:
    a = "fish.joint_actuator."
    P[P_LINK1_MASS], P[P_LINK2_MASS] = c.num(a + "link1_mass", lo=0.0), c.num(a + "link2_mass", lo=0.0)
    P[P_ACT_STALL] = c.num(a + "stall_torque", lo=1e-9)
    P[P_ACT_NO_LOAD] = math.radians(c.num(a + "no_load_speed", lo=1e-9))
    P[P_ACT_KNEE] = c.num(a + "speed_knee", lo=0.0, hi=0.999)
    on = c[a + "envelope"]
    if isinstance(on, bool) or on not in (0, 1):
        raise _config.ConfigError(f"config key '{a}envelope' must be 0 (off: no speed limit) or 1 (on), got {on!r}")
    P[P_ACT_ON] = float(on)
