r"""Policy action -> CPG modulation (paper eqs. 24-29).

Tasks 1-2 (eq. 26): lambda_k = sat(lambda_max a_k, lambda_{k-1} - dlambda_max, lambda_{k-1} + dlambda_max)
Task 3 (eqs. 27-28): lambda_k as above with lambda_max tanh(a_lambda); kappa_k = 1 + k_f tanh(a_f).
kappa then divides tau, tau_res, tau_rec inside the CPG (eq. 29). Arrays broadcast over fish.

Beyond the paper, a target or obstacle policy may also modulate the frequency (``frequency=True``,
the ``td3-kappa`` learner): lambda_k by eq. 26, the task's own, and kappa_k by eq. 28, as station
keeping does. The paper fixes kappa = 1 there, which caps the CPG fish's speed.
"""

from __future__ import annotations

import numpy as np


def rate_limited(target, lam_prev, dlam_max):
    return np.clip(target, lam_prev - dlam_max, lam_prev + dlam_max)


def bias_from_action(a, lam_prev, lam_max, dlam_max):
    """Eq. 26: a in [-1, 1] (clipped) -> lambda_k."""
    return rate_limited(lam_max * np.clip(a, -1.0, 1.0), lam_prev, dlam_max)


def station_modulation(a_lam, a_f, lam_prev, lam_max, dlam_max, k_f):
    """Eqs. 27-28 -> (lambda_k, kappa_k)."""
    lam = rate_limited(lam_max * np.tanh(np.clip(a_lam, -1.0, 1.0)), lam_prev, dlam_max)
    kappa = 1.0 + k_f * np.tanh(np.clip(a_f, -1.0, 1.0))
    return lam, kappa


def kappa_range(k_f):
    """The kappa interval reachable with actions in [-1, 1]."""
    return 1.0 - k_f * np.tanh(1.0), 1.0 + k_f * np.tanh(1.0)


def modulate(task: str, direct: bool, a, lam_prev, lam_max, dlam_max, k_f, servo_limit, frequency: bool = False):
    """Actions (N, act_dim) -> CPG or servo inputs: (lambda, kappa, cmd1, cmd2), each (N,).

    Direct drive (TD3 without CPG): joint commands servo_limit * clip(a, -1, 1), lambda stays 0;
    station keeping: eqs. 27-28; target and obstacle tasks: eq. 26 with kappa = 1, or with
    ``frequency`` kappa = 1 + k_f tanh(a[:, 1]) (eq. 28).
    """
    a = np.asarray(a, dtype=np.float64)
    n = a.shape[0]
    kappa = np.ones(n)
    cmd1 = np.zeros(n)
    cmd2 = np.zeros(n)
    if direct:
        cmd1 = servo_limit * np.clip(a[:, 0], -1, 1)
        cmd2 = servo_limit * np.clip(a[:, 1], -1, 1)
        lam = np.asarray(lam_prev, dtype=np.float64).copy()
    elif task == "station":
        lam, kappa = station_modulation(a[:, 0], a[:, 1], lam_prev, lam_max, dlam_max, k_f)
    else:
        lam = bias_from_action(a[:, 0], lam_prev, lam_max, dlam_max)
        if frequency:
            kappa = 1.0 + k_f * np.tanh(np.clip(a[:, 1], -1.0, 1.0))
    return lam, kappa, cmd1, cmd2
