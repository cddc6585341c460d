"""Open-loop swimming: hold (lambda, kappa) from rest and measure the gait.

Used by ``robofish swim``, the calibration benchmarks and the tests; all read-outs come from
the same batched model the tasks use.
"""

from __future__ import annotations

import math

import numpy as np

from . import config as _config
from . import layout
from .currents import velocities
from .sim import FishModel


def simulate(duration: float, bias: float = 0.0, freq_gain: float = 1.0, cfg: _config.Config | None = None,
             current: np.ndarray | None = None, start=(0.0, 0.0, 0.0)) -> dict:
    """Time series of one fish swimming open loop, sampled every physics step."""
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (freq_gain > 0 and math.isfinite(freq_gain)):
        raise ValueError(f"freq_gain (kappa) must be > 0, got {freq_gain!r}")
    if not math.isfinite(bias):
        raise ValueError(f"bias (lambda) must be finite, got {bias!r}")
    m = FishModel.from_config(cfg)
    n = int(round(duration / m.dt))
    S = m.initial_state(1, *start)
    T = np.zeros(1)
    INP = m.inputs(1, lam=bias, kappa=freq_gain)
    CP = np.zeros((1, layout.CURRENT_DIM)) if current is None else np.asarray(current, float).reshape(1, -1)
    states = np.empty((n + 1, layout.STATE_DIM))
    theta = np.empty((n + 1, 2))
    states[0] = S[0]
    theta[0] = m.joint_angles(S)[0]
    for k in range(n):
        m.advance(S, T, INP, CP, 1)
        states[k + 1] = S[0]
        theta[k + 1] = m.joint_angles(S)[0]
    t = np.arange(n + 1) * m.dt
    cur = velocities(np.repeat(CP, len(t), axis=0), t, m.P)
    c, s = np.cos(states[:, layout.PSI]), np.sin(states[:, layout.PSI])
    vx = c * states[:, layout.U] - s * states[:, layout.V] + cur[:, 0]
    vy = s * states[:, layout.U] + c * states[:, layout.V] + cur[:, 1]
    return {"t": t, "states": states, "theta": theta, "vx": vx, "vy": vy, "model": m}


def gait_metrics(run: dict) -> dict:
    """Figures over the second half of the run (steady gait)."""
    t, S, th = run["t"], run["states"], run["theta"]
    h = len(t) // 2
    speed = np.hypot(run["vx"][h:], run["vy"][h:])
    th1 = th[h:, 0] - th[h:, 0].mean()
    up = np.flatnonzero((th1[:-1] < 0) & (th1[1:] >= 0))
    f = (len(up) - 1) / (t[h + up[-1]] - t[h + up[0]]) if len(up) >= 3 else 0.0
    amp = 0.5 * (th[h:].max(axis=0) - th[h:].min(axis=0))
    lag = float("nan")
    if f > 0:
        w = 2 * math.pi * f
        ph = [np.angle(np.sum((x - x.mean()) * np.exp(-1j * w * t[h:]))) for x in th[h:].T]
        lag = math.degrees((ph[0] - ph[1] + math.pi) % (2 * math.pi) - math.pi)  # > 0: joint 2 behind joint 1
    m = run["model"]
    # least-squares slope: the head yaws ~10 deg each beat, so end points alone would be biased
    yaw = np.polyfit(t[h:], S[h:, layout.PSI], 1)[0]
    return {
        "mean_speed_mps": float(speed.mean()),
        "net_speed_mps": float(np.hypot(S[-1, layout.X] - S[h, layout.X],
                                        S[-1, layout.Y] - S[h, layout.Y]) / (t[-1] - t[h])),
        "tail_beat_hz": float(f),
        "joint_amplitude_deg": [float(math.degrees(a)) for a in amp],
        "joint_max_abs_deg": [float(math.degrees(a)) for a in np.abs(th[h:]).max(axis=0)],
        "joint_mean_deg": [float(math.degrees(a)) for a in th[h:].mean(axis=0)],
        "phase_lag_deg": float(lag),
        "mean_yaw_rate_dps": float(math.degrees(yaw)),
        "f_hat_hz": float(m.beat_frequency(S[-1:])[0]),
        "A_hat_m": float(m.beat_amplitude(S[-1:])[0]),
        "energy_proxy_m2ps": float(S[-1, layout.ENERGY]),
        "path_length_m": float(S[-1, layout.PATH]),
    }


def turn_time(angle_deg: float, bias: float, settle: float = 10.0, cfg: _config.Config | None = None,
              limit: float = 60.0) -> float:
    """Seconds to turn by ``angle_deg`` once the bias ``bias`` is applied to a fish that has swum
    straight (lambda = 0, kappa = 1) for ``settle`` s; nan if not reached within ``limit`` s."""
    m = FishModel.from_config(cfg)
    S = m.initial_state(1)
    T = np.zeros(1)
    CP = np.zeros((1, layout.CURRENT_DIM))
    m.advance(S, T, m.inputs(1), CP, int(round(settle / m.dt)))
    INP = m.inputs(1, lam=bias)
    prev, turned = S[0, layout.PSI], 0.0
    for k in range(1, int(round(limit / m.dt)) + 1):
        m.advance(S, T, INP, CP, 1)
        turned += (S[0, layout.PSI] - prev + math.pi) % (2 * math.pi) - math.pi
        prev = S[0, layout.PSI]
        if abs(turned) >= math.radians(angle_deg):
            return k * m.dt
    return float("nan")
