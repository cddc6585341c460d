"""``robofish bench plant``: the graph driving a fish it does not simulate, through a lossy, late link.

The stack runs with ``--plant external`` (nodes/plant_interface.py) against a separate process,
``fish_plant`` (the project's model free-running in real time behind a real fish's topics, with the
link's latency, jitter, loss and a motion-capture blackout). The protocol's first N episodes run
in wall-clock time; each is judged by the episode manager from the estimated state, as on a real
fish. Beside it, the same episodes in-process (lockstep, the simulator): ``lockstep_success_rate``.
``--sweep-latency-ms`` repeats the run at several latencies and plots success and arrival against
latency (real-time episodes are slow: a few per point).
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .output import emit, json_safe, save_json
from .stack import Stack, StackConfig

TRIP_LINE = "watchdog: no fresh pose or joint state"  # nodes/plant_interface.py, once per trip


def plant_run(protocol: str, episodes: int, latency: float, jitter: float, loss: float, blackout: float,
              blackout_at: float, seed: int, work: Path, policy: str = "") -> dict:
    """One stack with an external plant: per-episode outcomes, arrival, watchdog trips."""
    run = work / f"plant-{latency * 1e3:g}ms"
    cfg = StackConfig(protocol=protocol, policy=policy, episodes=episodes, seed=seed, bag=run / "bag", run_dir=run,
                      plant="external", real_time_factor=1.0, stall_timeout=30.0)
    stack = Stack(cfg)
    run.mkdir(parents=True, exist_ok=True)
    (run / "logs").mkdir(exist_ok=True)
    plant_log = run / "logs" / "fish_plant.log"
    args = [f"latency:={latency}", f"jitter:={jitter}", f"loss:={loss}", f"blackout:={blackout}",
            f"blackout_at:={blackout_at}", f"link_seed:={seed}"]
    with open(plant_log, "w") as log:
        plant = subprocess.Popen([sys.executable, "-m", "robofish_ros.nodes.fish_plant", "--ros-args",
                                  *[x for p in args for x in ("-p", p)]], env=stack.env, stdout=log,
                                 stderr=subprocess.STDOUT, start_new_session=True)
    ends = []
    t0 = time.monotonic()

    def on_event(ev):
        if ev.get("event") == "end":
            ends.append(ev)
            print(f"  latency {latency * 1e3:g} ms: episode {ev['episode']} {ev['outcome']} at t = {ev['t']:.1f} s",
                  flush=True)

    try:
        rc = stack.run(on_event)
    finally:
        plant.terminate()
        try:
            plant.wait(10)
        except subprocess.TimeoutExpired:
            plant.kill()
    if rc != 0:
        raise SystemExit(f"bench plant: the run failed ({stack.failure or f'exit {rc}'}); logs in {run / 'logs'}")
    interface_log = (run / "logs" / "plant_interface.log").read_text(errors="replace")
    ok = [e for e in ends if e["outcome"] == "success"]
    return {"latency_ms": latency * 1e3, "jitter_ms": jitter * 1e3, "loss": loss, "blackout_s": blackout,
            "episodes": len(ends), "success_rate": len(ok) / len(ends) if ends else math.nan,
            "arrival_time_mean_s": sum(e["t"] for e in ok) / len(ok) if ok else math.nan,
            "watchdog_trips": interface_log.count(TRIP_LINE),
            "outcomes": [{"episode": e["episode"], "outcome": e["outcome"], "t": e["t"]} for e in ends],
            "wall_s": time.monotonic() - t0}


def lockstep(protocol: str, episodes: int, seed: int, policy: str = "") -> dict:
    """The same episodes in-process, the simulator's own fish."""
    from ..control import default_policy_spec
    from ..core.protocols import TASK_OF
    from ..evaluation.evaluate import evaluate

    res, s = evaluate(protocol, policy or default_policy_spec(TASK_OF[protocol]), episodes=episodes, seed=seed)
    return {"lockstep_success_rate": s["success_rate"], "lockstep_arrival_time_mean_s": s.get("arrival_time_mean_s")}


def plot_sweep(points: list[dict], ref: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lat = [p["latency_ms"] for p in points]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    a1.plot(lat, [100 * p["success_rate"] for p in points], "o-", label="plant in the loop")
    a1.axhline(100 * ref["lockstep_success_rate"], color="0.5", ls="--", label="lockstep (simulator)")
    a1.set_xlabel("one-way latency (ms)")
    a1.set_ylabel("success (%)")
    a1.set_ylim(-5, 105)
    a2.plot(lat, [p["arrival_time_mean_s"] for p in points], "o-", label="plant in the loop")
    if ref.get("lockstep_arrival_time_mean_s") is not None:
        a2.axhline(ref["lockstep_arrival_time_mean_s"], color="0.5", ls="--", label="lockstep (simulator)")
    a2.set_xlabel("one-way latency (ms)")
    a2.set_ylabel("mean arrival time of successes (s)")
    n = points[0]["episodes"]
    fig.suptitle(f"TD3-CPG on an external fish: {n} target episodes per point, jitter {points[0]['jitter_ms']:g} ms, "
                 f"loss {100 * points[0]['loss']:g} %")
    a2.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def command(a) -> int:
    work = Path(tempfile.mkdtemp(prefix="robofish-plant-")) if a.keep is None else a.keep
    t0 = time.monotonic()
    try:
        runs = [plant_run(a.protocol, a.episodes, lat * 1e-3, a.jitter_ms * 1e-3, a.loss, a.blackout_s,
                          a.blackout_at_s, a.seed, work, a.policy)
                for lat in [a.latency_ms, *[v for v in a.sweep_latency_ms if v != a.latency_ms]]]
    finally:
        if a.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    ref = lockstep(a.protocol, a.episodes, a.seed, a.policy)
    r = {**runs[0], **ref, "protocol": a.protocol, "seed": a.seed,
         "policy": a.policy or "the task's shipped policy", "wall_s": time.monotonic() - t0}
    lines = [f"bench plant: {a.protocol}, first {a.episodes} episode(s), an external fish behind a link of "
             f"{a.latency_ms:g} +- {a.jitter_ms:g} ms each way, {100 * a.loss:g} % loss, {a.blackout_s:g} s blackout",
             f"  plant in the loop: success {100 * r['success_rate']:.0f} %, mean arrival {r['arrival_time_mean_s']:.2f} s, "
             f"watchdog trips {r['watchdog_trips']}",
             f"  lockstep (simulator): success {100 * r['lockstep_success_rate']:.0f} %, mean arrival "
             f"{r['lockstep_arrival_time_mean_s']:.2f} s"]
    if len(runs) > 1:
        pts = sorted(runs, key=lambda p: p["latency_ms"])
        r["sweep"] = [{k: p[k] for k in ("latency_ms", "episodes", "success_rate", "arrival_time_mean_s",
                                          "watchdog_trips")} for p in pts]
        for p in pts:
            lines.append(f"  latency {p['latency_ms']:5g} ms: success {100 * p['success_rate']:3.0f} %, arrival "
                         f"{p['arrival_time_mean_s']:.2f} s, watchdog trips {p['watchdog_trips']}")
        if a.plot:
            r["plot"] = str(plot_sweep(pts, ref, Path(a.plot)))
            lines.append(f"  figure {r['plot']}")
    save_json(a.save, r, lines)
    emit(json_safe(r), a.json, lines)
    return 0
