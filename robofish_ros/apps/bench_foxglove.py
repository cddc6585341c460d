"""``robofish bench graph --foxglove``: what the live view costs the lockstep graph.

The same lockstep target episodes with the recorder on, alternately without and with the live view
(the foxglove_bridge node and one WebSocket client subscribed to every topic, connected as soon as
the bridge listens); the real-time factor of each run (simulated / wall time inside episodes), what
the client received, and the bridge's CPU per control period.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from .bench_graph import run_once


def foxglove_comparison(episodes: int, pairs: int) -> dict:
    """Lockstep real-time factor without and with the live view (bridge + one client subscribed to
    everything), runs alternating so that the load of a shared machine falls on both alike."""
    runs = {"off": [], "on": []}
    work = Path(tempfile.mkdtemp(prefix="robofish-bench-graph-foxglove-"))
    try:
        for i in range(pairs):
            for key in ("off", "on"):
                runs[key].append(run_once("target", episodes, 0.0, True, work, foxglove=key == "on", tag=f"-{i}"))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    rtf = {k: [r["real_time_factor"] for r in v] for k, v in runs.items()}
    mean = {k: sum(v) / len(v) for k, v in rtf.items()}
    return {"real_time_factor_off": rtf["off"], "real_time_factor_on": rtf["on"],
            "mean_off": mean["off"], "mean_on": mean["on"], "ratio_on_off": mean["on"] / mean["off"],
            "client": [dict(r["foxglove_client"], periods=r["periods"]) for r in runs["on"]],
            "cpu_ms_per_period_bridge": [r["cpu_ms_per_period"].get("foxglove_bridge") for r in runs["on"]]}


def foxglove_lines(fox: dict, episodes: int) -> list[str]:
    client = fox["client"]
    return [f"live view (--foxglove): lockstep, {episodes} target episodes per run, runs alternating off / on:",
            "  real-time factor off " + "  ".join(f"{v:.1f}" for v in fox["real_time_factor_off"])
            + f"   mean {fox['mean_off']:.1f} x",
            "  real-time factor on  " + "  ".join(f"{v:.1f}" for v in fox["real_time_factor_on"])
            + f"   mean {fox['mean_on']:.1f} x   (bridge + 1 client subscribed to every topic)",
            f"  on / off             {fox['ratio_on_off']:.3f}   ({100 * (fox['ratio_on_off'] - 1):+.1f} %)",
            "  client received      " + "  ".join(f"{c['messages']} msgs ({c['bytes'] / 2**20:.1f} MiB, "
                                                  f"/odom {c['odom_messages']} of {c['periods']} periods)" for c in client),
            "  bridge CPU / period  " + "  ".join(f"{v:.2f}" for v in fox["cpu_ms_per_period_bridge"] if v is not None)
            + "  (ms)"]
