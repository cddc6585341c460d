"""Water currents V_c(t) in the world frame (paper Table 8).

A current flows *toward* the world angle ``direction``. Kinds (``layout.CURRENT_*``):

* none:      V_c = 0
* constant:  V_c = U (cos phi_c, sin phi_c)
* gust:      V_c = U (1 + k A_g sum_i exp(-(t - t_i - s)^2 / (2 sigma^2))) (cos phi_c, sin phi_c),
             two Gaussian pulses at t_1, t_2 shifted by s; peak speed U (1 + 0.8 A_g) with k = 0.8
* sine:      V_c = U (1 + a sin(2 pi f t + phi)) (cos phi_c, sin phi_c)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import layout
from . import params
@njit(cache=True)
def current_speed(cp, t, P):
    kind = int(cp[layout.CUR_KIND])
    U = cp[layout.CUR_SPEED]
    if kind == layout.CURRENT_NONE:
        return 0.0
    if kind == layout.CURRENT_CONSTANT:
        return U
    if kind == layout.CURRENT_GUST:
        # CUR_A: A_g, CUR_B: phase shift s
        sig = P[params.P_GUST_SIGMA]
        s = cp[layout.CUR_B]
        g1 = math.exp(-0.5 * ((t - P[params.P_GUST_T1] - s) / sig) ** 2)
        g2 = math.exp(-0.5 * ((t - P[params.P_GUST_T2] - s) / sig) ** 2)
        return U * (1.0 + P[params.P_GUST_PEAK_K] * cp[layout.CUR_A] * (g1 + g2))
    if kind == layout.CURRENT_SINE:
        # CUR_A: relative amplitude a, CUR_B: frequency f (Hz), CUR_C: phase (rad)
        return U * (1.0 + cp[layout.CUR_A] * math.sin(2.0 * math.pi * cp[layout.CUR_B] * t + cp[layout.CUR_C]))
    return 0.0


@njit(cache=True)
def current_velocity(cp, t, P):
    """World-frame current velocity (vx, vy) at time t."""
    s = current_speed(cp, t, P)
    d = cp[layout.CUR_DIR]
    return s * math.cos(d), s * math.sin(d)


def make(kind: str = "none", speed: float = 0.0, direction: float = 0.0, **kw) -> np.ndarray:
    """One fish's current parameter row. direction in rad (the way the water flows).

    gust: amplitude (A_g), shift (s); sine: amplitude (a), frequency (Hz), phase (rad).
    """
    row = np.zeros(layout.CURRENT_DIM)
    kinds = {"none": layout.CURRENT_NONE, "constant": layout.CURRENT_CONSTANT, "gust": layout.CURRENT_GUST,
             "sine": layout.CURRENT_SINE}
    if kind not in kinds:
        raise ValueError(f"unknown current kind {kind!r}; choose one of {sorted(kinds)}")
    if not (np.isfinite(speed) and speed >= 0.0):
        raise ValueError(f"current speed must be finite and >= 0, got {speed!r}")
    row[layout.CUR_KIND] = kinds[kind]
    row[layout.CUR_SPEED] = speed
    row[layout.CUR_DIR] = direction
    if kind == "gust":
        row[layout.CUR_A] = kw.pop("amplitude", 1.0)
        row[layout.CUR_B] = kw.pop("shift", 0.0)
    elif kind == "sine":
        row[layout.CUR_A] = kw.pop("amplitude", 0.3)
        row[layout.CUR_B] = kw.pop("frequency", 0.1)
        row[layout.CUR_C] = kw.pop("phase", 0.0)
    if kw:
        raise ValueError(f"unexpected current parameters for {kind!r}: {sorted(kw)}")
    return row


@njit(cache=True)
def _velocities(CP, T, P):
    out = np.empty((CP.shape[0], 2))
    for b in range(CP.shape[0]):
        out[b, 0], out[b, 1] = current_velocity(CP[b], T[b], P)
    return out


def velocities(CP: np.ndarray, T: np.ndarray, P: np.ndarray) -> np.ndarray:
    """(N, 2) world current velocities of a batch, each fish at its own time (one compiled loop: a
    Python loop over the fish was a tenth of a validation's time)."""
    return _velocities(np.ascontiguousarray(CP, np.float64), np.ascontiguousarray(T, np.float64).reshape(-1),
                       np.ascontiguousarray(P, np.float64))
