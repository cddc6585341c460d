r"""Per-episode metrics (SPEC 7) from the control-step traces of a batch of episodes.

All functions are pure: they take arrays shaped (steps, episodes) sampled at the control
period and return one value per episode. Joint-motion analysis (TD3 without CPG, Table 2's
discussion): the sine-fit R^2 of each joint over a frequency grid, and the saturation ratio
(fraction of time |theta| >= saturation_fraction x joint limit). Joint load: each
joint's peak and RMS angular speed, peak torque, the mean mechanical power, and the share of the
time the torque lies outside the servo's torque-speed envelope (:func:`joint_figures`).
"""

from __future__ import annotations

import math

import numpy as np

from ..core import joint_meter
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


#: the per-episode joint figures, in the order a report lists them
JOINT_KEYS = ("peak_speed_theta1_dps", "peak_speed_theta2_dps", "rms_speed_theta1_dps", "rms_speed_theta2_dps",
              "peak_torque_theta1_nm", "peak_torque_theta2_nm", "mean_power_w",
              "over_envelope_theta1", "over_envelope_theta2", "work_j", "positive_work_j")


def joint_figures(stats: np.ndarray | None, dt: float = math.nan) -> dict:
    """The episode's joint figures from its ``joint_meter`` accumulators (sampled at every RK4 step of
    ``dt`` s): peak and RMS |theta_j'| (deg/s), peak |tau_j| (N m, the joint's whole load), mean
    mechanical power tau_1 theta_1' + tau_2 theta_2' (W), the fraction of samples where tau_j lies
    outside what the servo delivers at that speed (``actuator.torque_bounds``), and the joints'
    mechanical work, the integral of |tau_1 theta_1'| + |tau_2 theta_2'| (J), and their positive work,
    of max(tau_j theta_j', 0) (J: what the servos put in; a servo braking a back-driven joint gives
    none back), each the sum of the samples times ``dt`` (rectangles at the step starts).
    NaN without stats."""
    if stats is None or stats[joint_meter.JS_SAMPLES] <= 0:
        return {k: math.nan for k in JOINT_KEYS}
    n = stats[joint_meter.JS_SAMPLES]
    return {"peak_speed_theta1_dps": math.degrees(stats[joint_meter.JS_PEAK_W1]),
            "peak_speed_theta2_dps": math.degrees(stats[joint_meter.JS_PEAK_W2]),
            "rms_speed_theta1_dps": math.degrees(math.sqrt(stats[joint_meter.JS_SUM_W1SQ] / n)),
            "rms_speed_theta2_dps": math.degrees(math.sqrt(stats[joint_meter.JS_SUM_W2SQ] / n)),
            "peak_torque_theta1_nm": float(stats[joint_meter.JS_PEAK_TAU1]),
            "peak_torque_theta2_nm": float(stats[joint_meter.JS_PEAK_TAU2]),
            "mean_power_w": float(stats[joint_meter.JS_SUM_POWER] / n),
            "over_envelope_theta1": float(stats[joint_meter.JS_OVER1] / n),
            "over_envelope_theta2": float(stats[joint_meter.JS_OVER2] / n),
            "work_j": float(stats[joint_meter.JS_SUM_ABS_POWER] * dt),
            "positive_work_j": float(stats[joint_meter.JS_SUM_POS_POWER] * dt)}
