"""Pack the YAML configuration into the flat parameter vector the compiled kernels read.

Kernels index ``P`` with the module constants below; ``pack`` converts units (deg -> rad). It checks
no ranges: every :class:`~robofish_ros.core.config.Config` has passed the schema
(:mod:`.config_schema`, on load and on every ``override``), which owns them.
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
N_PARAMS = 47


def pack(cfg: _config.Config | None = None) -> np.ndarray:
    c = cfg if cfg is not None else _config.default()
    num = c.num
    P = np.zeros(N_PARAMS)
    g = "fish.geometry."
    P[P_L_BODY] = num(g + "body_length")
    P[P_L1] = num(g + "link1_length")
    P[P_L2] = num(g + "link2_length")
    P[P_A_JOINT] = num(g + "com_to_joint1")
    i = "fish.inertia."
    P[P_M11] = num(i + "mass") + num(i + "added_mass_surge")
    P[P_M22] = num(i + "mass") + num(i + "added_mass_sway")
    P[P_M33] = num(i + "yaw_inertia") + num(i + "added_yaw_inertia")
    d = "fish.damping."
    P[P_DU], P[P_DUU] = num(d + "surge_linear"), num(d + "surge_quadratic")
    P[P_DV], P[P_DVV] = num(d + "sway_linear"), num(d + "sway_quadratic")
    P[P_DR], P[P_DRR] = num(d + "yaw_linear"), num(d + "yaw_quadratic")
    t = "fish.tail."
    P[P_AREA1], P[P_AREA2] = num(t + "link1_area"), num(t + "link2_area")
    P[P_CN], P[P_CT] = num(t + "normal_drag_coeff"), num(t + "tangential_drag_coeff")
    P[P_RHO] = num("fish.water.density")
    P[P_JOINT_LIMIT] = math.radians(num("fish.joints.angle_limit"))
    P[P_JOINT_KNEE] = math.radians(num("fish.joints.soft_knee"))
    P[P_TAU_SERVO] = num("fish.joint_servo.time_constant")
    P[P_SERVO_LIMIT] = math.radians(num("fish.joint_servo.angle_limit"))
    o = "cpg.oscillator."
    P[P_TAU0] = num(o + "tau")
    P[P_AMP] = num(o + "amplitude_A")
    P[P_BETA] = num(o + "beta")
    P[P_W_EC], P[P_W_LC] = num(o + "w_ein_cin"), num(o + "w_lin_cin")
    P[P_W_EL], P[P_W_EM] = num(o + "w_ein_lin"), num(o + "w_ein_mn")
    P[P_W_SM] = num(o + "w_sn_mn")
    alpha = num("cpg.coupling.alpha")
    gamma = num("cpg.coupling.gamma")
    P[P_W_LR] = alpha / (alpha + gamma)  # eq. 20, excitatory LIN -> LIN
    P[P_W_RL] = -gamma / (alpha + gamma)  # eq. 20, inhibitory EIN -> LIN
    P[P_K_C] = num("cpg.coupling.k_c")
    P[P_LIN_REF] = num("cpg.coupling.lin_ref")
    delta = c["cpg.output.delta"]
    P[P_DELTA1], P[P_DELTA2] = float(delta[0]), float(delta[1])
    s = "cpg.sensory."
    P[P_TAU_RES], P[P_TAU_REC] = num(s + "tau_res"), num(s + "tau_rec")
    P[P_SN_RHO], P[P_SN_OMEGA] = num(s + "rho"), num(s + "threshold")
    P[P_TAU_YDOT] = num("cpg.estimators.tail_speed_filter_tau")
    P[P_TAU_EST] = num("cpg.estimators.beat_estimator_tau")
    P[P_TAU_MEAN] = num("cpg.estimators.tail_mean_tau")
    gu = "currents.gust."
    P[P_GUST_T1], P[P_GUST_T2] = num(gu + "pulse1_time"), num(gu + "pulse2_time")
    P[P_GUST_SIGMA] = num(gu + "pulse_width")
    P[P_GUST_PEAK_K] = num(gu + "peak_gain")
    return P
