"""``scripts/run_stack.py``: the protocol's episodes through the ROS 2 node graph, recorded and measured.

With no arguments: the first 10 episodes of the target benchmark with ``builtin:td3-target``,
every node in its own process, lockstep, on a fresh ROS_DOMAIN_ID with localhost discovery; one
line per episode, the summary (measured from the bag alone, as ``robofish bag-eval``), a
trajectory PNG, the bag and the nodes' logs in the run folder.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from pathlib import Path

from ..core.protocols import PROTOCOLS, TASK_OF
from ..nodes.episode_manager import RANGES
from .output import emit, json_safe
from .stack import APART_NODES, MAX_FISH, EventListener, Stack, StackConfig


def parse(argv):
    ap = argparse.ArgumentParser(prog="run_stack.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--protocol", default="target", type=_protocols,
                    help=f"evaluation protocol: {', '.join(PROTOCOLS)}, or several comma-separated (default target)")
    ap.add_argument("--policy", default="", help="builtin:NAME, a policy file, or pid (default: the protocol's task's "
                    "shipped TD3 policy)")
    ap.add_argument("--episodes", type=_in_range("episodes", low=1), default=10,
                    help="first N episodes of each protocol (default 10)")
    ap.add_argument("--seed", type=_in_range("seed"), default=0, help="protocol seed (default 0, the report's draw)")
    ap.add_argument("--bag", type=Path, default=None, help="bag folder to write (must not exist; default RUN/bag)")
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="rosbag2 storage (default mcap)")
    ap.add_argument("--real-time-factor", type=_in_range("real_time_factor", open_low=True), default=None, metavar="F",
                    help="pace control periods at F x real time (default: lockstep, as fast as it goes; --idle: 1)")
    ap.add_argument("--idle", action="store_true", help="bring the graph up with one open-ended episode and wait "
                    "(steer it by publishing /goal_pose); Ctrl-C ends it")
    ap.add_argument("--out", type=Path, default=None, help="run folder (default out/stack/<date-time>); must not exist")
    ap.add_argument("--stall-timeout", type=_in_range("stall_timeout"), default=10.0,
                    help="seconds without progress before the run fails")
    ap.add_argument("--namespace", default="", type=_namespace, metavar="NS",
                    help="put the whole stack in namespace NS: topics /NS/odom, ..., nodes /NS/cpg, ..., frames "
                    "NS/base_link (world stays shared); another stack may run beside it in the same ROS domain")
    ap.add_argument("--fish", type=_number(int, lambda v: 1 <= v <= MAX_FISH, f"a whole number in [1, {MAX_FISH}]"),
                    default=1, metavar="N", help="N fish in one world: node sets fish1 .. fishN, one episode manager, "
                    "one /clock; the protocol's episodes N at a time (default 1)")
    ap.add_argument("--set", action="append", default=[], type=_node_param, metavar="NODE.PARAM=VALUE",
                    help="a node parameter (YAML value), e.g. fish_dynamics.max_speed=2.0 or current_source.speed=0.3; "
                    "repeatable")
    ap.add_argument("--foxglove", nargs="?", const=8765, default=None, type=_port, metavar="PORT",
                    help="serve every topic live over the Foxglove WebSocket protocol (as foxglove_bridge) on PORT "
                    "(default 8765; 0 = any free port, named in logs/foxglove_bridge.log); see docs/foxglove.md")
    ap.add_argument("--foxglove-host", default="127.0.0.1", metavar="HOST",
                    help="address the --foxglove server listens on (default 127.0.0.1, this machine only)")
    ap.add_argument("--foxglove-publish", nargs="+", default=[], metavar="TOPIC",
                    help="with --foxglove, topics a client may publish on besides each fish's goal_pose (which it "
                    "always may): absolute names, TOPIC:pkg/msg/Type for any but a goal_pose; widens what a viewer "
                    "can send into the graph, on purpose")
    ap.add_argument("--plant", choices=("sim", "external"), default="sim",
                    help="sim: the graph simulates the fish (fish_dynamics, default); external: it drives a fish it "
                    "does not simulate, in wall-clock time (plant_interface: joint commands out on "
                    "forward_position_controller/commands, pose and joint_states in, a watchdog; docs/hardware.md)")
    ap.add_argument("--composed", action="store_true",
                    help="every node in one process on one executor (faster; the same topics, bag, parameters and "
                         "logs); default: a process each")
    ap.add_argument("--apart", action="append", default=[], choices=APART_NODES, metavar="NODE",
                    help="with --composed: run NODE (" + " or ".join(APART_NODES) + ") in a process of its own "
                    "beside the composed one, free to run on the other core (it only takes from the loop, "
                    "never paces it); repeatable")
    ap.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    a = ap.parse_args(argv)
    if a.apart and not a.composed:
        ap.error(f"--apart {a.apart[0]} needs --composed (without it every node has a process of its own)")
    if "foxglove_bridge" in a.apart and a.foxglove is None:
        ap.error("--apart foxglove_bridge needs --foxglove")
    if a.plant == "external" and a.real_time_factor not in (None, 1.0):
        ap.error("--plant external runs in wall-clock time: --real-time-factor must be 1 (or left out)")
    if a.foxglove is None and a.foxglove_host != "127.0.0.1":
        ap.error("--foxglove-host needs --foxglove")
    if a.foxglove_publish and a.foxglove is None:
        ap.error("--foxglove-publish needs --foxglove")
    from ..nodes.foxglove_bridge import client_topics
    try:
        client_topics(a.foxglove_publish)
    except ValueError as e:
        ap.error(f"--foxglove-publish {e}")
    return a


def _protocols(text):
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in PROTOCOLS]
    if not names or bad:
        raise argparse.ArgumentTypeError(f"unknown protocol(s) {bad or text!r}; choose from {', '.join(PROTOCOLS)}")
    return ",".join(names)


def _node_param(text):
    import yaml

    from ..nodes import GRAPH_NODES as GRAPH
    node, dot, rest = text.partition(".")
    name, eq, value = rest.partition("=")
    if not dot or not eq or not name or node not in GRAPH:
        raise argparse.ArgumentTypeError(f"expected NODE.PARAM=VALUE with NODE one of {', '.join(GRAPH)}, got {text!r}")
    try:
        return node, name, yaml.safe_load(value)
    except yaml.YAMLError as e:
        raise argparse.ArgumentTypeError(f"{text!r}: the value is not YAML ({e})") from None


def _number(cast, ok, need):
    """argparse type: ``cast`` the text and require ``ok`` (described by ``need``)."""
    def conv(text):
        try:
            v = cast(text)
        except ValueError:
            v = None
        if v is None or not ok(v):
            raise argparse.ArgumentTypeError(f"must be {need}, got {text!r}")
        return v
    return conv


def _in_range(parameter: str, low=None, open_low: bool = False):
    """argparse type for a flag that sets the episode manager's ``parameter``: its descriptor's range
    (``low`` narrows the lower end; ``open_low`` excludes it: 0 is the manager's 'lockstep')."""
    lo, hi = RANGES[parameter]
    lo = lo if low is None else low
    cast = int if isinstance(hi, int) else float
    text = f"a whole number in [{lo}, {hi}]" if cast is int else f"a number in {'(' if open_low else '['}{lo:g}, {hi:g}]"
    return _number(cast, lambda v: math.isfinite(v) and (lo < v if open_low else lo <= v) and v <= hi, text)


def _namespace(text):
    parts = [p for p in text.strip("/").split("/") if p]
    if text and (not parts or not all(p.replace("_", "a").isalnum() and not p[0].isdigit() for p in parts)):
        raise argparse.ArgumentTypeError(f"must be a ROS namespace (letters, digits, _, separated by /; "
                                         f"no part starting with a digit), got {text!r}")
    return "/".join(parts)


_port = _number(int, lambda v: 0 <= v <= 65535, "a TCP port 0..65535")


def _fresh_folder(p: Path, what: str) -> None:
    if p.exists() and (not p.is_dir() or any(p.iterdir())):
        raise SystemExit(f"run_stack: {what} {p} already exists; choose another (nothing is overwritten)")


def main(argv=None) -> int:
    a = parse(sys.argv[1:] if argv is None else argv)
    tasks = ["target"] if a.idle else list(dict.fromkeys(TASK_OF[p] for p in a.protocol.split(",")))
    cfg = _stack_config(a, tasks)
    if isinstance(cfg, int):  # refused before any node starts
        return cfg
    stack = Stack(cfg)
    _announce(a, cfg, stack, tasks)
    t_wall = time.monotonic()
    table = EpisodeTable(a.fish > 1)

    def on_signal(sig, _frame):
        stack.interrupted = sig

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    listener = EventListener(stack.env, table, cfg.event_topics())
    rc = 1
    try:
        stack.start()
        rc = stack.watch(listener)
    finally:
        t_stop = time.monotonic()
        stack.shutdown()
        stopped_in = time.monotonic() - t_stop
        listener.close()
        for s, h in old.items():
            signal.signal(s, h)
    wall = time.monotonic() - t_wall
    if stack.failure:
        print(f"run_stack: {stack.failure}\nrun_stack: every node stopped {stopped_in:.1f} s after the failure was seen",
              file=sys.stderr, flush=True)
    elif rc == 130:
        print("run_stack: interrupted; nodes stopped, bag finalised", file=sys.stderr, flush=True)
    return _finish(a, rc, stack, cfg.bag, cfg.run_dir, a.policy, wall, table.sim)


def _stack_config(a, tasks: list[str]) -> StackConfig | int:
    """The stack the flags ask for, or the exit code of a refusal (a policy that cannot run here, a
    run folder or bag that exists), given before any node starts."""
    from ..control import default_policy_spec, load_policy

    spec = a.policy
    direct = False
    for task in tasks:
        try:
            policy = load_policy(spec or default_policy_spec(task), task=task)
        except (ValueError, FileNotFoundError, OSError) as e:
            return _error(a, f"--policy {spec or default_policy_spec(task)}: {e}")
        direct = direct or bool(getattr(policy, "direct", False))
    run = a.out or Path("out/stack") / time.strftime("%Y%m%d-%H%M%S")
    bag = a.bag or run / "bag"
    try:
        _fresh_folder(run, "run folder")
        _fresh_folder(bag, "bag")
        run.mkdir(parents=True, exist_ok=True)
    except SystemExit as e:
        return _error(a, str(e).removeprefix("run_stack: "))
    rtf = a.real_time_factor if a.real_time_factor is not None else (1.0 if a.idle or a.plant == "external" else 0.0)
    extra: dict = {}
    for node, name, value in a.set:
        extra.setdefault(node, {})[name] = value
    return StackConfig(protocol=a.protocol, policy=spec, episodes=a.episodes, seed=a.seed, bag=bag, storage=a.storage,
                       real_time_factor=rtf, idle=a.idle, run_dir=run, stall_timeout=a.stall_timeout,
                       extra_params=extra, namespace=a.namespace, fish=a.fish, direct=direct,
                       foxglove_port=a.foxglove, foxglove_host=a.foxglove_host,
                       foxglove_publish=tuple(a.foxglove_publish), plant=a.plant, composed=a.composed,
                       apart=tuple(dict.fromkeys(a.apart)))


def _announce(a, cfg: StackConfig, stack: Stack, tasks: list[str]) -> None:
    """What runs, where, and how to reach it."""
    from ..control import default_policy_spec

    mode = "lockstep" if cfg.real_time_factor == 0 else f"real-time factor {cfg.real_time_factor:g}"
    if a.composed:
        mode += ", every node in one process" + (f" but {', '.join(cfg.apart)} (a process each)" if cfg.apart else "")
    if a.plant == "external":
        mode = "an external fish in wall-clock time (plant_interface; docs/hardware.md)"
    what = "idle (one open-ended episode)" if a.idle else f"protocol {a.protocol} seed {a.seed}, {a.episodes} episode(s)"
    if a.fish > 1 or a.namespace:
        what += f", {a.fish} fish in {', '.join(cfg.lane_namespace(lane) for lane in cfg.lanes)}"
    shown = a.policy or "per task: " + ", ".join(default_policy_spec(t) for t in tasks)
    print(f"node graph: {what}, policy {shown}, {mode}; ROS_DOMAIN_ID={stack.env['ROS_DOMAIN_ID']} "
          f"(discovery {stack.env['ROS_AUTOMATIC_DISCOVERY_RANGE'].lower()}); run folder {cfg.run_dir}", flush=True)
    if a.foxglove is not None:
        print(f"  live view: Foxglove WebSocket on ws://{a.foxglove_host}:{a.foxglove or '<free port>'} "
              f"(layout config/foxglove_layout.json; see docs/foxglove.md)", flush=True)
    if a.idle:
        ns = cfg.lane_namespace(cfg.lanes[0]).rstrip("/")
        print("  steer it from another shell (same ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE):\n"
              f"    ros2 topic pub --once {ns}/goal_pose geometry_msgs/msg/PoseStamped "
              "'{header: {frame_id: world}, pose: {position: {x: 3.0, y: 2.0}}}'\n"
              f"    ros2 topic echo {ns}/odom   |   Ctrl-C here stops the graph", flush=True)


class EpisodeTable:
    """The episode events as they come: a line per finished episode, and the simulated time summed."""

    def __init__(self, many_fish: bool):
        self.many_fish = many_fish
        self.starts: dict = {}
        self.sim = {"t": 0.0, "n": 0}

    def __call__(self, ev: dict) -> None:
        if ev.get("event") == "start" and not self.starts:
            print(f"  {'ep':>3} {'group':<16} {'target (m)':>16} {'outcome':<10} {'t (s)':>6}"
                  + ("  fish" if self.many_fish else ""), flush=True)
        if ev.get("event") == "end":
            self.sim["t"] += ev["t"]
            self.sim["n"] += 1
            st = self.starts.get(ev["episode"], {})
            tgt = st.get("scenario", {}).get("target", [math.nan, math.nan])
            print(f"  {ev['episode']:>3} {st.get('group', ''):<16} ({tgt[0]:6.2f}, {tgt[1]:6.2f}) "
                  f"{ev['outcome']:<10} {ev['t']:6.1f}" + (f"  {ev.get('fish', '')}" if self.many_fish else ""),
                  flush=True)
        elif ev.get("event") == "start":
            self.starts[ev["episode"]] = ev
        elif ev.get("event") == "goal_reached":
            print(f"  goal reached at t = {ev['t']:.1f} s", flush=True)


def _finish(a, rc, stack, bag, run, spec, wall, sim) -> int:
    from ..bag import BagError, check_bag, recover
    from ..control import default_policy_spec
    from .bag_metrics import evaluate_bag_all, plot_result
    from ..evaluation.evaluate import summary_lines

    lines, out = [], {"run_folder": str(run), "bag": str(bag), "ros_domain_id": int(stack.env["ROS_DOMAIN_ID"]),
                      "wall_time_s": wall, "simulated_s": sim["t"],
                      "real_time_factor_achieved": sim["t"] / wall if wall > 0 else None, "exit_code": rc}
    try:
        check_bag(bag)
    except BagError:
        try:
            lines.append(f"  bag recovered: {recover(bag)}")
        except BagError as e:
            lines.append(f"  bag unreadable: {e}")
    try:
        runs = evaluate_bag_all(bag)
        for name, (res, s) in runs.items():
            s["policy"] = spec or default_policy_spec(res.protocol.task)
            lines += summary_lines(s)
            if rc == 0:  # a failed or interrupted run reports at once; its bag can be plotted with bag-eval
                png = run / ("trajectories.png" if len(runs) == 1 else f"trajectories-{name}.png")
                title = f"{s['policy']}, {name}, node graph"
                lines.append(f"  figure {plot_result(res, png, title)}")
        summaries = {name: s for name, (_, s) in runs.items()}
        missing = next(iter(summaries.values()))["episodes_missing"]
        if missing:
            lines.append(f"  partial: {len(missing)} episode(s) not complete in the bag")
        (run / "summary.json").write_text(json.dumps(json_safe(summaries if len(runs) > 1 else
                                                               next(iter(summaries.values()))), indent=2))
        if len(runs) == 1:
            out.update(next(iter(summaries.values())))
        else:
            out["protocols"] = summaries
    except BagError as e:
        lines.append(f"  bag-eval: {e}")
    lines.append(f"  bag {bag} ({sim['t']:.1f} s simulated in {wall:.1f} s wall); logs {run / 'logs'}")
    emit(json_safe(out), a.json, lines)
    return rc


def _error(a, text: str) -> int:
    emit({"error": text}, a.json, [f"run_stack: {text}"])
    return 2
