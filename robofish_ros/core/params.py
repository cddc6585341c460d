"""Pack the YAML configuration into the flat parameter vector the compiled kernels read.

Kernels index ``P`` with the module constants below; ``pack`` converts units (deg -> rad) and
validates ranges so that a bad config fails here with the key's name, not inside the physics.
"""

from __future__ import annotations

import math

import numpy as np

from . import config as _config

_NAMES = [
    # geometry
    "L_BODY", "L1", "L2", "A_JOINT",
    # inertia (diagonal M = M_RB + M_A)
    "M11", "M22", "M33",
    # damping
    "DU", "DUU", "DV", "DVV", "DR", "DRR",
    # tail
    "AREA1", "AREA2", "CN", "CT", "RHO",
    # servo (no-CPG baseline)
    "TAU_SERVO", "SERVO_LIMIT",
    # CPG
    "TAU0", "AMP", "BETA", "W_EC", "W_LC", "W_EL", "W_EM", "W_SM",
    "W_LR", "W_RL", "K_C", "LIN_REF", "DELTA1", "DELTA2",
    "TAU_RES", "TAU_REC", "SN_RHO", "SN_OMEGA",
    # estimators
    "TAU_YDOT", "TAU_EST", "TAU_MEAN",
    # gust shape
    "GUST_T1", "GUST_T2", "GUST_SIGMA", "GUST_PEAK_K",
]
for _i, _n in enumerate(_NAMES):
    globals()["P_" + _n] = _i
N_PARAMS = len(_NAMES)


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
    return P
