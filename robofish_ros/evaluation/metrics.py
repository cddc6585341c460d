r"""Per-episode metrics (SPEC 7) from the control-step traces of a batch of episodes.

All functions are pure: they take arrays shaped (steps, episodes) sampled at the control
period and return one value per episode. Joint-motion analysis (TD3 without CPG, Table 2's
discussion): the sine-fit R^2 of each joint over a frequency grid, and the saturation ratio
(fraction of time |theta| >= saturation_fraction x joint limit).
"""

from __future__ import annotations

import numpy as np

SINE_FIT_MIN_HZ, SINE_FIT_MAX_HZ = 0.3, 4.5  # the sine-fit frequency grid (capped at 0.9 x Nyquist)


def sine_fit_r2(theta: np.ndarray, dt: float, freqs: np.ndarray | None = None) -> float:
    r"""Best R^2 of theta(t) ~ a sin(2 pi f t) + b cos(2 pi f t) + c over a frequency grid.

    Least squares per frequency; the grid spans 0.3-4.5 Hz (below the 5 Hz Nyquist of a
    0.1 s control period). A pure sinusoid gives R^2 -> 1, a held or saturated joint ~ 0.
    """
    y = np.asarray(theta, float)
    y = y[np.isfinite(y)]
    if len(y) < 8:
        return float("nan")
    ss_tot = float(((y - y.mean()) ** 2).sum())
    if ss_tot <= 1e-12:
        return 0.0
    if freqs is None:
        freqs = np.linspace(SINE_FIT_MIN_HZ, min(SINE_FIT_MAX_HZ, 0.45 / dt), 211)
    t = np.arange(len(y)) * dt
    best = 0.0
    for f in freqs:
        X = np.stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t)], axis=1)
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        best = max(best, 1.0 - float(((y - X @ coef) ** 2).sum()) / ss_tot)
    return best


def saturation_ratio(theta: np.ndarray, limit: float, fraction: float) -> float:
    y = np.asarray(theta, float)
    y = y[np.isfinite(y)]
    return float(np.mean(np.abs(y) >= fraction * limit)) if len(y) else float("nan")


def masked_mean(x: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """Per-episode mean over the steps each episode was alive (x, alive: steps x episodes)."""
    n = alive.sum(axis=0)
    return np.where(n > 0, (np.where(alive, x, 0.0)).sum(axis=0) / np.maximum(n, 1), np.nan)
