r"""Policy action -> CPG modulation (paper eqs. 24-29).

Tasks 1-2 (eq. 26): lambda_k = sat(lambda_max a_k, lambda_{k-1} - dlambda_max, lambda_{k-1} + dlambda_max)
Task 3 (eqs. 27-28): lambda_k as above with lambda_max tanh(a_lambda); kappa_k = 1 + k_f tanh(a_f).
kappa then divides tau, tau_res, tau_rec inside the CPG (eq. 29). Arrays broadcast over fish.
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
