"""``robofish bench soak``: many lockstep episodes back to back through the node graph.

Reports what a long unattended run would suffer from: resident-memory growth of every process
between the first episode and the last (target < 20 MB), messages lost or duplicated (every
stamped topic of the loop must hold exactly one message per control period of every episode:
target 0), and the real-time factor over the first and the last tenth of the episodes (no
slow-down).
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from pathlib import Path

from .output import emit, json_safe, save_json
from .stack import Stack, StackConfig

PER_PERIOD = ("/odom", "/joint_states", "/scan")  # stamped at every state t_0 .. t_K of an episode


def _rss(stack) -> dict[str, float]:
    return {n: v["rss_mb"] for n, v in stack.process_stats().items()}


def message_audit(bag: Path, ends: list[dict]) -> dict:
    """Per topic: messages lost (an expected stamp missing) and duplicated, over every episode."""
    from ..bag import open_bag

    expected = set()
    for ev in ends:
        off, k, dt = ev["time_offset_ns"], ev["steps"], round(ev["t"] / ev["steps"] * 1e9) if ev["steps"] else 0
        expected |= {off + i * dt for i in range(k + 1)}
    out = {}
    with open_bag(bag) as b:
        for topic in PER_PERIOD:
            stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                      for _, _, m in b.messages([topic])]
            got = set(stamps)
            # the model's stamps are its accumulated t rounded to the ns: compare at the microsecond
            got_us = {round(g / 1000) for g in got}
            lost = sum(1 for e in expected if round(e / 1000) not in got_us)
            out[topic] = {"messages": len(stamps), "expected": len(expected), "lost": lost,
                          "duplicated": len(stamps) - len(got)}
    return out


def command(a) -> int:
    work = Path(tempfile.mkdtemp(prefix="robofish-soak-"))
    per = min(a.episodes, 100)
    protocol = ",".join(["target"] * math.ceil(a.episodes / per))
    cfg = StackConfig(protocol=protocol, episodes=per, bag=work / "bag", run_dir=work)
    stack = Stack(cfg)
    ends, marks = [], {}
    t0 = time.monotonic()

    def on_event(ev):
        if ev.get("event") == "start" and ev.get("episode") == 1 and "rss0" not in marks:
            marks["rss0"] = _rss(stack)
        elif ev.get("event") == "end":
            ends.append(ev)
            if len(ends) == a.episodes - 1 or len(ends) % 20 == 0:
                marks["rss1"] = _rss(stack)
            if len(ends) % 20 == 0:
                print(f"  {len(ends)} episodes, {time.monotonic() - t0:.0f} s", flush=True)

    rc = stack.run(on_event)
    try:
        if rc != 0:
            raise SystemExit(f"bench soak: the run failed ({stack.failure or rc}); logs in {work / 'logs'}")
        ends = ends[: a.episodes]
        audit = message_audit(work / "bag", ends)
    finally:
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)
    tenth = max(1, len(ends) // 10)

    def rtf(evs):
        return sum(e["t"] for e in evs) / sum(e["wall_s"] for e in evs)

    growth = {n: marks["rss1"][n] - marks["rss0"][n] for n in marks.get("rss1", {}) if n in marks.get("rss0", {})}
    r = {"episodes": len(ends), "rss_growth_mb": growth, "rss_growth_mb_max": max(growth.values()) if growth else None,
         "rss_mb_end": marks.get("rss1", {}), "messages": audit,
         "lost_messages": sum(v["lost"] for v in audit.values()),
         "duplicated_messages": sum(v["duplicated"] for v in audit.values()),
         "real_time_factor_first_tenth": rtf(ends[:tenth]), "real_time_factor_last_tenth": rtf(ends[-tenth:]),
         "wall_s": time.monotonic() - t0}
    lines = [f"soak: {r['episodes']} lockstep target episodes through the node graph, recorder on ({r['wall_s']:.0f} s)",
             "  resident memory growth, first to last episode: "
             + "  ".join(f"{n} {v:+.1f}" for n, v in sorted(growth.items())) + " MB",
             f"  messages lost {r['lost_messages']}, duplicated {r['duplicated_messages']} "
             f"(over {', '.join(PER_PERIOD)})",
             f"  real-time factor: first tenth {r['real_time_factor_first_tenth']:.1f} x, last tenth "
             f"{r['real_time_factor_last_tenth']:.1f} x"]
    save_json(a.save, r, lines)
    emit(json_safe(r), a.json, lines)
    return 0
