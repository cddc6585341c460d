"""``robofish tune-pid``: choose PID-CPG gains by grid search, as such gains are chosen.

Every (Kp, Ki, Kd) on the grid runs the target benchmark's distribution under a *tuning* seed
(default 200, never a report seed) in one batch; gains are ranked by success rate, then by mean
arrival time. The paper's gains (1.65, 0.07, 0.25) are on the default grid so their rank shows.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..core import config as _config
from ..files.rundir import claim
from .output import emit, interrupt_code, json_safe
from .pid_search import _protocol, grid_search, rank, write

__all__ = ["command", "grid_search", "rank", "write"]


def _fmt(v, spec):
    return "-" if v is None or not math.isfinite(v) else format(v, spec)


def command(a) -> int:
    cfg = _config.default()
    _protocol(a.seed, a.episodes, cfg)  # --episodes checked before any work
    total = len(a.kp) * len(a.ki) * len(a.kd)
    rd = claim(a.out, "tune-pid", force=a.force) if a.out else None
    rows: list[dict] = []
    lines = list(rd.notes) if rd else []
    interrupted, code, status = None, 0, "failed"
    try:
        try:
            grid_search(a.kp, a.ki, a.kd, seed=a.seed, episodes=a.episodes, cfg=cfg, progress=not a.no_progress,
                        rows=rows)
        except KeyboardInterrupt as e:
            code, interrupted = interrupt_code(e)
            rank(rows)
            lines.append(f"tune-pid: interrupted ({interrupted}) after {len(rows)} of {total} gain sets"
                         + ("; the finished ones are ranked below" if rows else "; nothing written"))
        res = {"grid_size": total, "done": len(rows), "seed": a.seed, "interrupted": interrupted}
        if rows:
            paper = next((r for r in rows if (r["kp"], r["ki"], r["kd"]) == (1.65, 0.07, 0.25)), None)
            b = rows[0]
            lines += [f"tune-pid: {len(rows)} gain sets on the target distribution (seed {a.seed})",
                      f"  best   Kp {b['kp']:g} Ki {b['ki']:g} Kd {b['kd']:g}: success {100 * b['success_rate']:.0f} %, "
                      f"arrival {_fmt(b['arrival_time_mean_s'], '.2f')} s"]
            if paper:
                lines.append(f"  paper  Kp 1.65 Ki 0.07 Kd 0.25: success {100 * paper['success_rate']:.0f} %, "
                             f"rank {paper['rank']}")
            res.update(best=b, paper_gains=paper)
            if a.out:
                files = write(rows, Path(a.out))
                lines.append("  wrote " + ", ".join(str(f) for f in files))
                res["files"] = [str(f) for f in files]
        if interrupted:
            res["error"] = f"interrupted ({interrupted}) after {len(rows)} of {total} gain sets"
        status = "interrupted" if interrupted else "finished"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        if rd is not None:
            rd.release(status)
    emit(json_safe(res), a.json, lines)
    return code
