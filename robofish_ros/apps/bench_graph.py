"""``robofish bench graph``: how fast the node graph runs, and where a control period's time goes.

Lockstep: ``--episodes`` target episodes through every node with the recorder on; the real-time
factor is simulated time over the wall time spent inside episodes (start-up excluded), the period
latency is the wall time from the tick of period k to the state of t_{k+1} at the manager (one
round trip of the loop), ``messages_per_s`` the bag's messages over that wall time. Real time: one
episode paced at factor 1, ``deadline_miss_rate`` = periods whose state came after their deadline.
CPU per node and period is read from the processes (psutil) between the first start and the last
end, so it says which node costs what. ``--fish N`` also runs N = 2, 4, ... up to N fish in one
world (each fish ``--episodes`` episodes, in waves) and reports the aggregate real-time factor:
fish-seconds simulated per wall second.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

from .output import emit, json_safe, save_json
from .graph_runs import run_once


def command(a) -> int:
    if getattr(a, "foxglove_client", None) and not getattr(a, "foxglove", 0):
        print(f"robofish bench graph: --foxglove-client {a.foxglove_client} needs --foxglove PAIRS", file=sys.stderr)
        return 2
    work = Path(tempfile.mkdtemp(prefix="robofish-bench-graph-"))
    t0 = time.monotonic()
    try:
        lock = run_once("target", a.episodes, 0.0, True, work)
        rt = run_once("target", a.rt_episodes, 1.0, True, work) if a.rt_episodes else None
        counts = [n for n in (2, 4, 8, 16) if n <= a.fish] + ([a.fish] if a.fish not in (1, 2, 4, 8, 16) else [])
        school = {n: run_once("target", a.episodes, 0.0, True, work, fish=n) for n in sorted(set(counts))}
    finally:
        shutil.rmtree(work, ignore_errors=True)
    r = {"episodes": a.episodes, "real_time_factor": lock["real_time_factor"],
         "period_latency_ms_p50": lock["period_latency_ms_p50"], "period_latency_ms_p99": lock["period_latency_ms_p99"],
         "messages_per_s": lock["messages_per_s"], "periods": lock["periods"],
         "cpu_ms_per_period": lock["cpu_ms_per_period"], "wall_s": time.monotonic() - t0}
    if school:
        r["fish"] = {"1": {"real_time_factor": lock["real_time_factor"], "periods": lock["periods"]},
                     **{str(n): {"real_time_factor": v["real_time_factor"], "periods": v["periods"],
                                 "cpu_ms_per_period": v["cpu_ms_per_period"]} for n, v in school.items()}}
    if rt is not None:
        r.update(deadline_miss_rate=rt["late_periods"] / max(rt["periods"], 1), realtime_periods=rt["periods"],
                 realtime_late_periods=rt["late_periods"], realtime_factor_achieved=rt["real_time_factor"])
    lines = [f"node graph, lockstep, {a.episodes} target episodes, recorder on ({lock['periods']} control periods):",
             f"  real-time factor     {r['real_time_factor']:.1f} x   (simulated / wall inside episodes)",
             f"  period latency       p50 {r['period_latency_ms_p50']:.2f} ms   p99 {r['period_latency_ms_p99']:.2f} ms",
             f"  messages             {r['messages_per_s']:.0f} / s recorded",
             "  CPU per period       " + "  ".join(f"{n} {v:.2f}" for n, v in
                                                   sorted(r["cpu_ms_per_period"].items(), key=lambda kv: -kv[1]))
             + "  (ms)"]
    for n, v in (r.get("fish") or {}).items():
        lines.append(f"  {n:>2} fish in one world: {v['real_time_factor']:.1f} fish-seconds per wall second "
                     f"({a.episodes} episodes each, {v['periods']} periods)")
    if rt is not None:
        lines.append(f"real time, factor 1, {a.rt_episodes} episode(s): deadline misses {rt['late_periods']} / "
                     f"{rt['periods']} = {100 * r['deadline_miss_rate']:.2f} %")
    if getattr(a, "foxglove", 0):  # the live view's cost: runs with and without it
        from .graph_runs import client_kinds, foxglove_comparison, foxglove_lines

        r["foxglove"] = foxglove_comparison(a.episodes, a.foxglove,
                                            client_kinds(getattr(a, "foxglove_client", None) or "layout"))
        lines += foxglove_lines(r["foxglove"], a.episodes)
    if getattr(a, "composed", 0):  # every node in one process against a process each
        from .graph_runs import composed_comparison, composed_lines

        r["composed"] = composed_comparison(a.episodes, a.composed, a.fish)
        lines += composed_lines(r["composed"])
    save_json(a.save, r, lines)
    emit(json_safe(r), a.json, lines)
    return 0
