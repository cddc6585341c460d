"""Runs of the node graph that the benchmarks measure: one stack of N fish through its episodes (real-time
factor, period latency, messages, CPU per node and period), and the live view's cost against none.

``run_once`` runs one stack; ``foxglove_comparison`` runs the same lockstep target episodes alternately
without and with the live view (the foxglove_bridge node and one WebSocket client, connected as soon
as the bridge listens). The bridge subscribes in ROS only to what a client watches, so the client
decides the cost: ``layout``, the topics of config/foxglove_layout.json's panels (a person watching
with the shipped layout), or ``all``, every channel (the worst case). A library of the commands
(``robofish bench graph``), never a command itself.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

from .foxglove_client import CLIENT_KINDS
from .ring_probe import RESULT_KEY as RING_KEY
from .stack import Stack, StackConfig


def _cpu(stack) -> dict[str, float]:
    return {n: v["cpu_s"] for n, v in stack.process_stats().items()}


class CpuWindow:
    """CPU per node and period, from the processes' CPU times read as the episode events arrive.

    The window runs from the end of the first wave (every fish's first episode; waves follow one
    another) to the last end, and its periods are the steps of the episodes that ended in it, so a
    reading taken late at its start cannot count periods whose CPU it missed (the first start the
    supervisor's listener hears may come late: its reader can match the manager's writer late and get
    the start from the writer's history). An end heard twice counts once: a repeat would end the window
    early and count its periods twice. An end heard as a backlog (a fish's end sooner after its previous
    one than half the episode's own wall time: a listener that matched late gets the writer's history at
    once, and a lockstep episode of a fast graph lasts a fraction of a second) closes the window; the next
    end heard live opens it anew with a reading then, its own periods not in it (the episodes running
    then began before it). With several fish the lanes' episodes overlap, so an episode in progress at
    that reading counts whole against part of its CPU: a slight underestimate, as at the first wave's
    end. A run of one wave has no such window: it is measured from the first start heard over every
    period; a window closed by a backlog and never opened again measures nothing. The wall seconds
    between the two readings come with it, so a process's share of a core (CPU per period x periods /
    wall) shows a reading that went wrong."""

    def __init__(self, fish: int, total: int, cpu, clock=time.monotonic):
        self.fish, self.total, self.cpu, self.clock = fish, total, cpu, clock
        self.ends = 0
        self.start = self.first_wave = self.last = None
        self.steps_after_first_wave = 0
        self.seen: dict[str, float] = {}  # when each snapshot was read (clock s)
        self.ended: set = set()  # the episodes whose end was heard
        self.heard: dict = {}  # when each fish's last end was heard (clock s)
        self.reopen = False  # a backlog closed the window: the next end heard live opens it

    def on_event(self, ev: dict) -> None:
        if ev.get("event") == "start" and ev.get("episode") == 0 and self.start is None:
            self.start = self.cpu()
            self.seen["start"] = self.clock()
        elif ev.get("event") == "end":
            if ev.get("episode") in self.ended:  # heard again (a reader that matched anew gets the writer's history)
                return
            self.ended.add(ev.get("episode"))
            self.ends += 1
            now, previous = self.clock(), self.heard.get(ev.get("fish"))
            self.heard[ev.get("fish")] = now
            backlog = previous is not None and now - previous < 0.5 * float(ev.get("wall_s") or 0.0)
            if self.ends > self.fish and backlog:
                self.first_wave, self.steps_after_first_wave, self.reopen = None, 0, True
            elif self.reopen:
                self.first_wave, self.seen["first_wave"], self.reopen = self.cpu(), now, False
            elif self.ends > self.fish:
                self.steps_after_first_wave += int(ev["steps"])
            if self.ends == self.fish and self.total > self.fish:
                self.first_wave = self.cpu()
                self.seen["first_wave"] = now
            if self.ends == self.total:
                self.last = self.cpu()
                self.seen["last"] = now

    def ms_per_period(self, periods: int) -> tuple[dict[str, float], int, float | None]:
        """(ms of CPU per period for each process, the periods the window holds, its wall seconds
        between the two readings: CPU per period x periods / wall is each process's share of a core).
        Nothing for a run whose last end was never heard."""
        if self.reopen:
            return {}, 0, None
        if self.first_wave is not None:
            c0, n, t0 = self.first_wave, self.steps_after_first_wave, self.seen["first_wave"]
        else:
            c0, n, t0 = self.start or {}, periods, self.seen.get("start")
        if self.last is None or t0 is None or n <= 0:
            return {}, n, None
        return {k: 1e3 * (self.last[k] - c0[k]) / n for k in self.last if k in c0}, n, self.seen["last"] - t0


def run_once(protocol: str, episodes: int, rtf: float, record: bool, workdir: Path, fish: int = 1,
             foxglove: bool = False, tag: str = "", foxglove_client: str = "layout", composed: bool = False,
             profile: bool = False, apart: tuple[str, ...] = ()) -> dict:
    """One stack of ``fish`` fish, ``episodes`` episodes each (``episodes`` x ``fish`` in all); with
    ``foxglove``, the live view on and one client subscribed to every topic (``foxglove_client``
    ``all``) or to the shipped layout's (``layout``); ``composed``: every node in one process (but those of
    ``apart``, a process each), and with ``profile`` where its time went (``profile`` in the result:
    nodes.composed.Profile)."""
    run = workdir / (f"{protocol}-{rtf:g}-{int(record)}-{fish}{f'-foxglove-{foxglove_client}' if foxglove else ''}"
                     f"{'-composed' if composed else ''}{''.join(f'-{n}-apart' for n in apart)}{tag}")
    total = episodes * fish
    cfg = StackConfig(protocol=protocol, episodes=total, seed=0, bag=run / "bag", real_time_factor=rtf,
                      run_dir=run, record=record, fish=fish, foxglove_port=0 if foxglove else None,
                      composed=composed, profile=run / "logs" / "profile.json" if composed and profile else None,
                      apart=apart)
    stack = Stack(cfg)
    marks = {}
    window = CpuWindow(fish, total, lambda: _cpu(stack))
    viewer = None
    if foxglove:  # one client, connected as soon as the bridge listens
        from .foxglove_client import Viewer, layout_topics

        if foxglove_client not in ("all", "layout"):
            raise ValueError(f"foxglove_client {foxglove_client!r}: expected 'all' or 'layout'")
        viewer = Viewer(run / "logs" / "foxglove_bridge.log",
                        topics=layout_topics() if foxglove_client == "layout" else None)

    def on_event(ev):
        window.on_event(ev)
        if ev.get("event") == "start" and ev.get("episode") == 0 and "t0" not in marks:
            marks["t0"] = time.monotonic()
        elif ev.get("event") == "done":
            marks["done"] = ev

    try:
        rc = stack.run(on_event)
    finally:
        if viewer is not None:
            viewer.close()
    if rc != 0 or "done" not in marks:
        raise RuntimeError(f"bench run failed ({stack.failure or rc}); logs in {run / 'logs'}")
    done = marks["done"]
    out = {k: done[k] for k in ("periods", "late_periods", "simulated_s", "episode_wall_s", "period_latency_ms_p50",
                                "period_latency_ms_p99")}
    out["real_time_factor"] = done["simulated_s"] / done["episode_wall_s"]  # fish-seconds per wall second
    if record:
        from ..bag import check_bag
        out["bag_messages"] = check_bag(run / "bag").message_count
        out["messages_per_s"] = out["bag_messages"] / done["episode_wall_s"]
    out["cpu_ms_per_period"], out["cpu_window_periods"], out["cpu_window_wall_s"] = window.ms_per_period(done["periods"])
    if cfg.profile is not None:
        import json

        out["profile"] = json.loads(cfg.profile.read_text())
    if viewer is not None:
        out["foxglove_client"] = _client_figures(viewer, foxglove_client, marks.get("t0", 0.0))
    return out


def _client_figures(viewer, kind: str, first_start: float) -> dict:
    """What the Foxglove client of a run subscribed to and received."""
    late = [t for t, at in viewer.subscribed_at.items() if at > first_start]
    return {"kind": kind, "subscribed": sorted(viewer.subscribed_at), "subscribes_refused": sum(viewer.refused.values()),
            "messages": viewer.messages, "bytes": viewer.bytes, "topics": len(viewer.per_topic),
            "odom_messages": viewer.per_topic.get("/odom", 0), "subscribed_after_first_episode_start": sorted(late)}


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


#: the layouts composed_comparison alternates: (composed, the nodes in a process of their own beside it)
LAYOUTS = {"separate": (False, ()), "composed": (True, ()), "composed_recorder_apart": (True, ("recorder",))}
LAYOUT_TEXT = {"separate": "separate", "composed": "composed", "composed_recorder_apart": "composed, recorder apart"}


def composed_comparison(episodes: int, pairs: int, fish: int = 1) -> dict:
    """Lockstep, recorder on: ``pairs`` rounds of separate processes, of the composed process (every
    node in one) and of the composed process with the recorder in a process of its own (``--apart
    recorder``: on the other core), alternating, each round with the rclpy ring probe taken just before
    it (the host's messaging speed in the same minutes); with ``fish`` > 1, the composed process with that
    many fish too (fish-seconds per wall second)."""
    from .ring_probe import ring_ms_per_lap

    work = Path(tempfile.mkdtemp(prefix="robofish-bench-graph-composed-"))
    runs: dict[str, list] = {key: [] for key in LAYOUTS}
    ring = []
    school = []
    try:
        for i in range(pairs):
            ring.append(ring_ms_per_lap())
            for key, (composed, apart) in LAYOUTS.items():
                runs[key].append(run_once("target", episodes, 0.0, True, work, composed=composed, apart=apart,
                                          tag=f"-{i}"))
            if fish > 1:
                school.append(run_once("target", episodes, 0.0, True, work, fish=fish, composed=True, tag=f"-{i}"))
        profiled = run_once("target", episodes, 0.0, True, work, composed=True, profile=True, tag="-profile")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    out = {"episodes": episodes, RING_KEY: ring}
    for key, rs in runs.items():
        rtf = [r["real_time_factor"] for r in rs]
        out[key] = {"real_time_factor": rtf, "mean": sum(rtf) / len(rtf),
                    "cpu_ms_per_period": [sum(r["cpu_ms_per_period"].values()) for r in rs],
                    "cpu_ms_per_period_by_process": [r["cpu_ms_per_period"] for r in rs],
                    "cpu_window_periods": [r["cpu_window_periods"] for r in rs],
                    "cpu_window_wall_s": [r["cpu_window_wall_s"] for r in rs],
                    "period_latency_ms_p50": [r["period_latency_ms_p50"] for r in rs],
                    "messages_per_s": [r["messages_per_s"] for r in rs]}
    out["ratio_composed_separate"] = out["composed"]["mean"] / out["separate"]["mean"]
    out["ratio_recorder_apart_composed"] = out["composed_recorder_apart"]["mean"] / out["composed"]["mean"]
    out["profile"] = dict(profiled["profile"], real_time_factor=profiled["real_time_factor"])
    if school:
        out["fish"] = {"fish": fish, "fish_seconds_per_wall_s": [r["real_time_factor"] for r in school],
                       "cpu_ms_per_period": [sum(r["cpu_ms_per_period"].values()) for r in school]}
    return out


def composed_lines(c: dict) -> list[str]:
    def row(values, fmt=".1f"):
        return "  ".join(format(v, fmt) for v in values)

    ring = [f"{v:.2f}" if v is not None else "-" for v in c[RING_KEY]]
    keys = [k for k in LAYOUTS if k in c]
    lines = [f"composed (--composed): lockstep, {c['episodes']} target episodes per run, recorder on, runs alternating "
             + " / ".join(LAYOUT_TEXT[k] for k in keys) + ":",
             f"  ring probe             {'  '.join(ring)}  ms per lap of 4 hops (the host's speed, before each round)"]
    for key in keys:
        r = c[key]
        lines += [f"  {LAYOUT_TEXT[key]:<24} real-time factor {row(r['real_time_factor'])}   mean {r['mean']:.1f} x",
                  f"  {'':<24} CPU per period   {row(r['cpu_ms_per_period'], '.2f')}  ms (all its processes)"]
    lines.append(f"  composed / separate    {c['ratio_composed_separate']:.3f}")
    if "ratio_recorder_apart_composed" in c:
        lines.append(f"  recorder apart / composed  {c['ratio_recorder_apart_composed']:.3f}")
    if "fish" in c:
        f = c["fish"]
        lines.append(f"  composed, {f['fish']} fish    {row(f['fish_seconds_per_wall_s'])}  fish-seconds per wall second")
    p = c["profile"]
    ms = p["ms_per_period"]
    lines += [f"  where a composed period goes (one more run, profiled: {p['real_time_factor']:.1f} x; wall ms per period):",
              f"    rclpy publish        {ms['publish']:.3f}  ({sum(p['messages_per_period'].values()):.1f} messages)",
              f"    executor             {ms['executor']:.3f}  (waiting, taking and deserialising "
              f"{sum(p['callbacks_per_period'].values()):.1f} messages, dispatching)",
              f"    node callbacks       {ms['callbacks']:.3f}  (" + ", ".join(
                  f"{k.split(' ')[0]} {v:.3f}" for k, v in p["callback_ms_per_period"].items()) + ")",
              f"    node polls           {ms['polls']:.3f}"]
    return lines
