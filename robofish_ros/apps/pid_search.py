"""PID-CPG gains by grid search, as such gains are chosen (``robofish tune-pid`` and the report run it).

Every (Kp, Ki, Kd) on the grid runs the target benchmark's distribution under a *tuning* seed
(default 200, never a report seed) in one batch; gains are ranked by success rate, then by mean
arrival time. A library of the commands, never a command itself.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..control import PIDCPGPolicy, PIDConfig
from ..control.pid import DEFAULT_GRID
from ..core import config as _config
from ..core import protocols
from ..evaluation import runner
from ..files.atomic import atomic_write
from .output import save_figure


def _protocol(seed, episodes, cfg):
    pr = protocols.build("target", seed, cfg)
    if episodes is not None:
        if not 1 <= episodes <= len(pr):
            raise ValueError(f"--episodes {episodes}: the target distribution has {len(pr)} episodes (allowed 1 to "
                             f"{len(pr)})")
        pr = pr.head(episodes)
    return pr


def rank(rows: list[dict]) -> list[dict]:
    """Sort by success rate, then mean arrival time; number the ranks."""
    rows.sort(key=lambda r: (-r["success_rate"], r["arrival_time_mean_s"] if math.isfinite(r["arrival_time_mean_s"])
                             else math.inf))
    for k, r in enumerate(rows, 1):
        r["rank"] = k
    return rows


def grid_search(kp=DEFAULT_GRID["kp"], ki=DEFAULT_GRID["ki"], kd=DEFAULT_GRID["kd"], seed: int = 200,
                episodes: int | None = None, cfg: _config.Config | None = None, progress: bool = True,
                rows: list | None = None) -> list[dict]:
    """Every gain set of the grid, ranked. ``rows``: a list to fill as gain sets finish (kept on Ctrl-C)."""
    cfg = cfg if cfg is not None else _config.default()
    pr = _protocol(seed, episodes, cfg)
    rows = [] if rows is None else rows
    combos = list(itertools.product(kp, ki, kd))
    for p, i, d in tqdm(combos, desc="tune-pid", unit="gains", disable=not progress):
        s = runner.summarize(runner.run(PIDCPGPolicy(cfg, PIDConfig(kp=p, ki=i, kd=d)), pr, cfg), cfg)
        rows.append({"kp": p, "ki": i, "kd": d, "success_rate": s["success_rate"],
                     "arrival_time_mean_s": s["arrival_time_mean_s"], "path_stretch_mean": s["path_stretch_mean"]})
    return rank(rows)


def write(rows: list[dict], out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(rows[0].keys()))
    w.writeheader()
    w.writerows(rows)
    data = buf.getvalue().encode()
    atomic_write(out / "tune_pid.csv", lambda f: f.write(data))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    best_ki = rows[0]["ki"]
    kps = sorted({r["kp"] for r in rows})
    kds = sorted({r["kd"] for r in rows})
    grid = np.full((len(kds), len(kps)), np.nan)
    for r in rows:
        if r["ki"] == best_ki:
            grid[kds.index(r["kd"]), kps.index(r["kp"])] = 100 * r["success_rate"]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    im = ax.imshow(grid, origin="lower", cmap="viridis", vmin=0, vmax=100, aspect="auto")
    ax.set_xticks(range(len(kps)), [f"{v:g}" for v in kps])
    ax.set_yticks(range(len(kds)), [f"{v:g}" for v in kds])
    for (y, x), v in np.ndenumerate(grid):
        if np.isfinite(v):
            ax.text(x, y, f"{v:.0f}", ha="center", va="center", color="w" if v < 60 else "k", fontsize=8)
    ax.set_xlabel("Kp")
    ax.set_ylabel("Kd")
    ax.set_title(f"PID-CPG success (%) on the target distribution, Ki = {best_ki:g}")
    fig.colorbar(im, ax=ax, label="success %")
    fig.tight_layout()
    png = save_figure(lambda p: fig.savefig(p, dpi=120), out / "tune_pid.png")
    plt.close(fig)
    return [out / "tune_pid.csv", png]
