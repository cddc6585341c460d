"""``robofish swim``: an open-loop swim from rest at fixed lambda, kappa, with its gait metrics and figure."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..core import config as _config
from ..core import layout
from ..core.modulation import kappa_range
from ..core.openloop import gait_metrics, simulate
from .output import emit, save_figure


def swim_figure(run: dict, metrics: dict, path: str | Path, title: str = "") -> Path:
    """Trajectory, joint angles and speed of an open-loop run, as a PNG (matplotlib, headless)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, S, th = run["t"], run["states"], run["theta"]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4))
    ax[0].plot(S[:, layout.X], S[:, layout.Y], lw=1.5)
    ax[0].plot(S[0, layout.X], S[0, layout.Y], "go", label="start")
    ax[0].plot(S[-1, layout.X], S[-1, layout.Y], "rs", label="end")
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].set_xlabel("x (m)")
    ax[0].set_ylabel("y (m)")
    ax[0].set_title("trajectory (CoM)")
    ax[0].legend(loc="best")
    ax[0].grid(alpha=0.3)
    ax[1].plot(t, np.degrees(th[:, 0]), label=r"$\theta_1$")
    ax[1].plot(t, np.degrees(th[:, 1]), label=r"$\theta_2$")
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("joint angle (deg)")
    ax[1].set_xlim(t[-1] - min(5.0, t[-1]), t[-1])
    ax[1].set_title(f"CPG output: {_fmt(metrics['tail_beat_hz'], '.2f')} Hz, lag {_fmt(metrics['phase_lag_deg'], '.0f')} deg")
    ax[1].legend(loc="upper right")
    ax[1].grid(alpha=0.3)
    ax[2].plot(t, np.hypot(run["vx"], run["vy"]), lw=0.8, label="speed over ground")
    ax[2].axhline(metrics["mean_speed_mps"], color="k", ls="--", label=f"mean (2nd half) {metrics['mean_speed_mps']:.3f} m/s")
    ax[2].set_xlabel("t (s)")
    ax[2].set_ylabel("m/s")
    ax[2].set_title("speed")
    ax[2].legend(loc="lower right")
    ax[2].grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def allowed_ranges(cfg: _config.Config | None = None) -> dict:
    """The open-loop inputs a swim accepts, from config/tasks.yaml: what the tasks' modulation can command.

    lambda: |lambda| <= the largest lambda_max of the three tasks (6 here; at 6 the joints reach
    +-37 / 42 deg, at 100 they would swing through 326 deg). kappa: 1 -+ k_f tanh(1), the interval
    eq. 28 reaches with |a_f| <= 1 ([0.581, 1.419] here), rounded outwards to 3 decimals.
    """
    cfg = cfg if cfg is not None else _config.default()
    from ..core.task_names import TASKS

    keys = [f"tasks.modulation.lambda_max_{t}" for t in TASKS]
    lam_key = max(keys, key=lambda k: cfg.num(k))
    lo, hi = kappa_range(cfg.num("tasks.modulation.k_f"))
    return {"bias": (cfg.num(lam_key), lam_key),
            "freq_gain": (math.floor(lo * 1000) / 1000, math.ceil(hi * 1000) / 1000)}


def check_inputs(bias: float, freq_gain: float, cfg: _config.Config | None = None) -> None:
    r = allowed_ranges(cfg)
    lam, key = r["bias"]
    if not abs(bias) <= lam:
        raise ValueError(f"--bias {bias:g} is outside [-{lam:g}, {lam:g}]: the largest turning bias a task commands "
                         f"({key} = {lam:g} in config/tasks.yaml)")
    lo, hi = r["freq_gain"]
    if not lo <= freq_gain <= hi:
        raise ValueError(f"--freq-gain {freq_gain:g} is outside [{lo:g}, {hi:g}]: kappa = 1 + k_f tanh(a) with "
                         f"|a| <= 1 (tasks.modulation.k_f in config/tasks.yaml)")


def _fmt(v, spec):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def command(a) -> int:
    check_inputs(a.bias, a.freq_gain)  # before any work
    run = simulate(a.duration, bias=a.bias, freq_gain=a.freq_gain)
    m = gait_metrics(run)
    m.update(duration_s=a.duration, bias=a.bias, freq_gain=a.freq_gain)
    short = not m["tail_beat_hz"] > 0  # fewer than 3 tail beats in the second half: no frequency, no lag
    if short:
        m["tail_beat_hz"] = None
        m["phase_lag_deg"] = None
        m["note"] = "too short to measure the gait: fewer than 3 tail beats in the second half (swim longer, e.g. --duration 10)"
    lines = [
        f"open-loop swim: lambda = {a.bias:g}, kappa = {a.freq_gain:g}, {a.duration:g} s from rest",
        f"  mean speed (2nd half)  {m['mean_speed_mps']:.3f} m/s   (net {_fmt(m['net_speed_mps'], '.3f')} m/s)",
        f"  tail beat              {_fmt(m['tail_beat_hz'], '.3f')} Hz   (estimator f_hat {m['f_hat_hz']:.3f} Hz)",
        f"  joint amplitude        {m['joint_amplitude_deg'][0]:.1f} / {m['joint_amplitude_deg'][1]:.1f} deg"
        f"   (max |theta| {m['joint_max_abs_deg'][0]:.1f} / {m['joint_max_abs_deg'][1]:.1f} deg)",
        f"  phase lag joint 2      {_fmt(m['phase_lag_deg'], '.1f')} deg behind joint 1",
        f"  mean yaw rate          {_fmt(m['mean_yaw_rate_dps'], '.2f')} deg/s",
        f"  tail-tip amplitude     {m['A_hat_m']:.3f} m,  energy proxy {m['energy_proxy_m2ps']:.3f} m^2/s",
    ]
    if short:
        lines.append(f"  note: {m['note']}")
    if a.plot:
        p = save_figure(lambda tmp: swim_figure(run, m, tmp, title=f"open-loop swim, lambda={a.bias:g}, "
                                                f"kappa={a.freq_gain:g}"), a.plot)
        m["plot"] = str(p)
        lines.append(f"  figure                 {p}")
    emit(m, a.json, lines)
    return 0
