"""``robofish bench graph --foxglove``: what the live view costs the lockstep graph.

The same lockstep target episodes with the recorder on, alternately without and with the live view
(the foxglove_bridge node and one WebSocket client, connected as soon as the bridge listens); the
real-time factor of each run (simulated / wall time inside episodes), what the client received, and
the bridge's CPU per control period. The bridge subscribes in ROS only to what a client watches, so
the client decides the cost: ``layout``, the topics of config/foxglove_layout.json's panels (a
person watching with the shipped layout), or ``all``, every channel (the worst case).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from .bench_graph import run_once
from .foxglove_client import CLIENT_KINDS

CLIENT_TEXT = {"layout": "1 client subscribed to the layout's topics", "all": "1 client subscribed to every topic"}


def client_kinds(choice: str) -> tuple[str, ...]:
    """``--foxglove-client``: one kind, or ``both`` (every kind)."""
    return CLIENT_KINDS if choice == "both" else (choice,)


def foxglove_comparison(episodes: int, pairs: int, clients: tuple[str, ...] = ("layout",)) -> dict:
    """Lockstep real-time factor without and with the live view (bridge + one client of each kind in
    ``clients``), runs alternating (off, then each kind) so that the load of a shared machine falls
    on all alike."""
    order = ("off", *clients)
    runs = {key: [] for key in order}
    work = Path(tempfile.mkdtemp(prefix="robofish-bench-graph-foxglove-"))
    try:
        for i in range(pairs):
            for key in order:
                runs[key].append(run_once("target", episodes, 0.0, True, work, foxglove=key != "off",
                                          foxglove_client=key if key != "off" else "", tag=f"-{i}"))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    off = [r["real_time_factor"] for r in runs["off"]]
    mean_off = sum(off) / len(off)
    result = {"real_time_factor_off": off, "mean_off": mean_off, "clients": {}}
    for kind in clients:
        on = [r["real_time_factor"] for r in runs[kind]]
        mean_on = sum(on) / len(on)
        result["clients"][kind] = {
            "real_time_factor_on": on, "mean_on": mean_on, "ratio_on_off": mean_on / mean_off,
            "subscribed_topics": runs[kind][0]["foxglove_client"]["subscribed"],
            "client": [dict(r["foxglove_client"], periods=r["periods"]) for r in runs[kind]],
            "cpu_ms_per_period_bridge": [r["cpu_ms_per_period"].get("foxglove_bridge") for r in runs[kind]]}
    return result


def foxglove_lines(fox: dict, episodes: int) -> list[str]:
    kinds = list(fox["clients"])
    lines = [f"live view (--foxglove): lockstep, {episodes} target episodes per run, runs alternating "
             f"off / {' / '.join(kinds)}:",
             "  real-time factor off     " + "  ".join(f"{v:.1f}" for v in fox["real_time_factor_off"])
             + f"   mean {fox['mean_off']:.1f} x"]
    for kind, on in fox["clients"].items():
        ratio = on["ratio_on_off"]
        lines += [
            f"  on, client {kind:<7}      " + "  ".join(f"{v:.1f}" for v in on["real_time_factor_on"])
            + f"   mean {on['mean_on']:.1f} x   on / off {ratio:.3f} ({100 * (ratio - 1):+.1f} %)   "
            f"(bridge + {CLIENT_TEXT[kind]}: {len(on['subscribed_topics'])})",
            "    client received        " + "  ".join(
                f"{c['messages']} msgs ({c['bytes'] / 2**20:.1f} MiB, /odom {c['odom_messages']} of "
                f"{c['periods']} periods)" for c in on["client"]),
            "    bridge CPU / period    " + "  ".join(f"{v:.2f}" for v in on["cpu_ms_per_period_bridge"]
                                                      if v is not None) + "  (ms)"]
    return lines
