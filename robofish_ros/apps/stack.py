"""Start, supervise and stop the node graph: one process per node, a recorder, a clean end.

``launch`` is not installable here, so this is a small supervisor in plain Python (what
``scripts/run_stack.py`` runs). It

* picks a fresh ``ROS_DOMAIN_ID`` (one that no other robofish_ros graph of this machine holds:
  ``files.domains``) and localhost-only discovery, unless the caller set them;
* writes one ROS 2 parameters file for all nodes (``<run>/params.yaml``, rcl's own format, keyed
  by fully qualified node names) and starts each node as ``python -m robofish_ros.nodes.NAME
  --ros-args -r __ns:=NAMESPACE --params-file ...``, its output in ``<run>/logs/NAME.log``;
* puts the whole stack in ``namespace`` (topics, nodes, the recorder's status; frames prefixed
  ``namespace/``), and with ``fish`` N > 1 runs N node sets ``fish1`` .. ``fishN`` under one
  episode manager, one recorder and one /clock;
* prints a line per finished episode (it listens to ``/episode/event``);
* stops everything within a few seconds when a node dies (naming it, with its last log lines)
  or on Ctrl-C / SIGTERM: nodes first (SIGTERM, then SIGKILL after a grace period), the recorder
  last so the bag is finalised; a bag left by a killed recorder is recovered.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ..core.protocols import TASK_OF
from ..files.domains import DomainClaim, claim_domain, lock_folder
from ..files.procs import die_with_parent, environ_set
from ..nodes import ACK_WAIT_S
from ..nodes import COMPOSED_FAILURE_PREFIX as FAILURE_PREFIX
from ..nodes import LISTENER_NODES as APART_NODES
from ..nodes import stepping_nodes
from ..nodes import VIEWER_NODES

COMPOSED = "composed"  # the one process of a composed stack (its log: logs/composed.log)
FOXGLOVE_BRIDGE = VIEWER_NODES[0]  # started beside the graph on request (StackConfig.foxglove_port)
GRACE_S = 2.0  # SIGTERM -> SIGKILL
MAX_FISH = 16  # fish in one world (each fish is five processes)
# topics a namespaced stack's recorder takes from outside its namespace (global by convention)
GLOBAL_TOPICS = ("/clock", "/tf", "/tf_static", "/diagnostics")


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log: Path

    def tail(self, n: int = 12) -> list[str]:
        try:
            with open(self.log, errors="replace") as f:
                return [ln.rstrip("\n") for ln in deque(f, maxlen=n)]
        except OSError:
            return []


@dataclass
class StackConfig:
    protocol: str = "target"
    policy: str = ""
    episodes: int = 10
    seed: int = 0
    bag: Path | None = None
    storage: str = "mcap"
    real_time_factor: float = 0.0
    idle: bool = False
    run_dir: Path = Path("out/stack")
    stall_timeout: float = 10.0
    record: bool = True
    extra_params: dict = field(default_factory=dict)  # node -> {param: value}
    namespace: str = ""  # of the whole stack ('' = the root namespace)
    fish: int = 1  # node sets of fish (> 1: fish1 .. fishN inside the namespace)
    direct: bool | None = None  # the policy drives the joints directly (no-CPG baseline); None: ask the policy
    foxglove_port: int | None = None  # serve the graph live over the Foxglove WebSocket protocol (nodes.foxglove_bridge)
    foxglove_host: str = "127.0.0.1"
    #: topics a Foxglove client may publish on besides each fish's goal_pose (TOPIC or TOPIC:TYPE, absolute)
    foxglove_publish: tuple[str, ...] = ()
    #: 'sim': fish_dynamics simulates each fish; 'external': plant_interface drives a fish outside the graph
    plant: str = "sim"
    #: every node in one process on one executor (nodes.composed) instead of a process each
    composed: bool = False
    #: with composed: these listeners (of APART_NODES) each in a process of their own beside the composed one,
    #: off its one core: they never pace the lockstep loop, only take from it (the recorder's work is ~15 %)
    apart: tuple[str, ...] = ()
    #: with composed: write where the composed process's time went to this JSON file (nodes.composed.Profile)
    profile: Path | None = None

    def is_direct(self) -> bool:
        if self.direct is None:
            from ..control import default_policy_spec, load_policy
            task = "target" if self.idle else TASK_OF[self.protocol.split(",")[0]]
            policy = load_policy(self.policy or default_policy_spec(task), task=task)
            self.direct = bool(getattr(policy, "direct", False))
        return self.direct

    @property
    def root(self) -> str:
        """The stack's namespace, absolute ('/' for the root)."""
        return "/" + self.namespace.strip("/")

    @property
    def lanes(self) -> list[str]:
        """Each fish's namespace relative to the stack's ('' when one fish shares it)."""
        return [""] if self.fish == 1 else [f"fish{j}" for j in range(1, self.fish + 1)]

    def lane_namespace(self, lane: str) -> str:
        return "/" + "/".join(p for p in (self.namespace.strip("/"), lane) if p)

    def frame_prefix(self, lane: str) -> str:
        ns = self.lane_namespace(lane).strip("/")
        return f"{ns}/" if ns else ""

    def event_topics(self) -> list[str]:
        return [self.lane_namespace(lane).rstrip("/") + "/episode/event" for lane in self.lanes]

    def __post_init__(self):
        if bad := sorted(set(self.apart) - set(APART_NODES)):
            raise ValueError(f"apart {', '.join(bad)}: only {' or '.join(APART_NODES)} may run apart (they never pace "
                             "the loop)")
        if self.apart and not self.composed:
            raise ValueError(f"apart {', '.join(self.apart)}: needs composed (without it every node has a process "
                             "of its own)")
        if FOXGLOVE_BRIDGE in self.apart and self.foxglove_port is None:
            raise ValueError(f"apart {FOXGLOVE_BRIDGE}: needs foxglove_port (no live view, no bridge)")

    def composed_processes(self) -> tuple[list[tuple[str, str, str]], list[tuple[str, str, str]]]:
        """With ``composed``: (the nodes of the composed process, those of a process each: ``apart``)."""
        specs = self.processes()
        return [s for s in specs if s[1] not in self.apart], [s for s in specs if s[1] in self.apart]

    def processes(self) -> list[tuple[str, str, str]]:
        """(key, node, namespace) of every process: the recorder, each fish's stepping nodes, the manager."""
        out = [("recorder", "recorder", self.root)] if self.record else []
        for lane in self.lanes:
            out += [(f"{lane}.{n}" if lane else n, n, self.lane_namespace(lane)) for n in stepping_nodes(self.plant)]
        out.append(("episode_manager", "episode_manager", self.root))
        if self.foxglove_port is not None:
            out.append((FOXGLOVE_BRIDGE, FOXGLOVE_BRIDGE, self.root))
        return out


def ros_env() -> tuple[dict, DomainClaim | None]:
    """The environment for the graph and the claim that holds its domain: a domain of its own (claimed,
    so that no other graph started here takes it while this one runs) and localhost discovery, unless
    the caller set them (then no claim: the caller chose)."""
    env = dict(os.environ)
    claim = None
    if not env.get("ROS_DOMAIN_ID"):
        claim = claim_domain()
        env["ROS_DOMAIN_ID"] = str(claim.domain)
        if not claim.held:
            print(f"note: could not claim a ROS domain in {lock_folder()} (read-only, or every one held); "
                  f"ROS_DOMAIN_ID={claim.domain} unclaimed", file=sys.stderr, flush=True)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env, claim


def _fq(namespace: str, node: str) -> str:
    return namespace.rstrip("/") + "/" + node


def params_for(cfg: StackConfig) -> dict:
    """Every node's parameters, as one ROS 2 parameters file keyed by fully qualified node names."""
    p: dict = {}
    for _, node, ns in cfg.processes():
        prm = {"use_sim_time": True}
        if node in stepping_nodes(cfg.plant):
            lane = ns[len(cfg.root.rstrip("/")):].strip("/") if cfg.fish > 1 else ""
            prm.update(recorded=bool(cfg.record), frame_prefix=cfg.frame_prefix(lane))
        if node == "policy":
            prm["policy"] = cfg.policy
        if node == "episode_manager":
            prm.update(use_sim_time=False, recorded=bool(cfg.record), protocol="" if cfg.idle else cfg.protocol,
                       seed=cfg.seed, episodes=0 if cfg.idle else cfg.episodes, policy=cfg.policy,
                       direct=cfg.is_direct(), real_time_factor=float(cfg.real_time_factor),
                       stall_timeout=float(cfg.stall_timeout), recorder="recorder" if cfg.record else "",
                       fish=cfg.lanes, nodes=list(stepping_nodes(cfg.plant)))
            if cfg.plant == "external":  # the plant interface paces the loop on the wall clock; the rest keeps step
                prm["real_time_factor"] = 0.0
        if node == "recorder":
            odoms = [(lane + "/odom") if lane else "odom" for lane in cfg.lanes]
            prm.update(bag=str(cfg.bag), storage=cfg.storage, tf_from=",".join(odoms))
            if cfg.namespace.strip("/"):  # this stack's topics only, beside any other stack in the domain
                prm["regex"] = "^(" + "|".join([re.escape(cfg.root) + "/.*"] + [re.escape(t) for t in GLOBAL_TOPICS]) + ")$"
                # /clock is global: another stack in the domain publishes its own, and log times stamped
                # from both would interleave the episodes. Receive time, as `ros2 bag record` without
                # --use-sim-time, keeps every topic in the order it was published.
                prm["use_sim_time"] = False
        if node == FOXGLOVE_BRIDGE:
            goals = [cfg.lane_namespace(lane).rstrip("/") + "/goal_pose" for lane in cfg.lanes]
            prm.update(port=int(cfg.foxglove_port), host=cfg.foxglove_host,
                       client_publish=goals + list(cfg.foxglove_publish))
            if cfg.composed and FOXGLOVE_BRIDGE not in cfg.apart:  # a niceness is the process's: the viewer's
                prm["nice"] = 0  # would slow the whole graph down
        prm.update(cfg.extra_params.get(node, {}))
        p[_fq(ns, node)] = {"ros__parameters": prm}
    return p


class Stack:
    def __init__(self, cfg: StackConfig):
        self.cfg = cfg
        self.env, self.domain_claim = ros_env()  # held for the life of this supervisor
        self.children: dict[str, Child] = {}
        self.interrupted = 0
        self.failure: str | None = None

    # ------------------------------------------------------------ processes
    def _popen(self, cmd: list[str], **io) -> subprocess.Popen:
        """A node's process (or the composed one), its stderr with its stdout.

        A session of its own: Ctrl-C in the terminal reaches the supervisor, which stops the nodes in order;
        and a node that outlives its supervisor (killed with SIGKILL) gets SIGTERM, never runs on alone.
        The domain's claim goes with every node: a supervisor killed outright leaves it held until its last
        node has stopped (their discovery entries then leave with their lease, the episode manager waits)."""
        return subprocess.Popen(cmd, stderr=subprocess.STDOUT, env=self.env, start_new_session=True,
                                preexec_fn=die_with_parent,
                                pass_fds=self.domain_claim.fds() if self.domain_claim else (), **io)

    def spawn(self, key: str, node: str, namespace: str, params_file: Path) -> Child:
        log = self.cfg.run_dir / "logs" / f"{key}.log"
        f = open(log, "w")
        cmd = [sys.executable, "-m", f"robofish_ros.nodes.{node}", "--ros-args", "-r", f"__ns:={namespace}",
               "--params-file", str(params_file)]
        proc = self._popen(cmd, stdout=f)
        f.close()
        ch = Child(key, proc, log)
        self.children[key] = ch
        return ch

    def start(self) -> None:
        run = self.cfg.run_dir
        (run / "logs").mkdir(parents=True, exist_ok=True)
        pf = run / "params.yaml"
        tmp = pf.with_suffix(".tmp")
        tmp.write_text(yaml.safe_dump(params_for(self.cfg), sort_keys=False))
        os.replace(tmp, pf)
        if self.cfg.composed:
            inside, apart = self.cfg.composed_processes()
            for key, node, namespace in apart:  # the recorder first, as in separate processes
                self.spawn(key, node, namespace, pf)
            self.spawn_composed(pf, inside)
        else:
            for key, node, namespace in self.cfg.processes():
                self.spawn(key, node, namespace, pf)

    def spawn_composed(self, params_file: Path, specs: list[tuple[str, str, str]]) -> Child:
        """One process for the nodes of ``specs`` (nodes.composed); its output split into each node's log by logger
        name."""
        logs = self.cfg.run_dir / "logs"
        cmd = [sys.executable, "-m", "robofish_ros.nodes.composed", "--params-file", str(params_file)]
        for key, node, namespace in specs:
            cmd += ["--node", f"{key}={node}@{namespace}"]
        if self.cfg.profile is not None:
            cmd += ["--profile", str(self.cfg.profile)]
        proc = self._popen(cmd, stdout=subprocess.PIPE, text=True, errors="replace")
        loggers = {_fq(ns, node).strip("/").replace("/", "."): key for key, node, ns in specs}
        self.log_splitter = LogSplitter(proc.stdout, logs / f"{COMPOSED}.log", logs, loggers)
        ch = Child(COMPOSED, proc, logs / f"{COMPOSED}.log")
        self.children[COMPOSED] = ch
        return ch

    def stop(self, names=None, grace: float = GRACE_S, sig: int = signal.SIGTERM) -> None:
        """``sig`` (SIGTERM: stop now; SIGINT: a person's stop, after which a node first waits for its readers to
        acknowledge what it sent), then SIGKILL after ``grace`` seconds, for the named (default: all)."""
        names = [n for n in (names or self.children) if n in self.children]
        live = [self.children[n] for n in names if self.children[n].proc.poll() is None]
        for ch in live:
            _signal(ch.proc, sig)
        end = time.monotonic() + grace
        for ch in live:
            try:
                ch.proc.wait(timeout=max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal(ch.proc, signal.SIGKILL)
                ch.proc.wait()

    def shutdown(self) -> None:
        """Everything down: nodes first, the recorder last (it finalises the bag). After Ctrl-C or SIGTERM to the
        supervisor the nodes get SIGINT, and each waits (ACK_WAIT_S at most) until its readers have what it
        sent, so the bag holds the loop up to the stop; after a failure SIGTERM, and nothing waits for a reader
        that may be the dead node (it stays matched until its lease runs out)."""
        user = bool(self.interrupted)
        sig = signal.SIGINT if user else signal.SIGTERM
        if COMPOSED in self.children:  # its nodes close in that order themselves
            self.stop([COMPOSED], grace=8.0 + ACK_WAIT_S, sig=sig)
            self.log_splitter.join()
        if others := [n for n in self.children if n not in (COMPOSED, "recorder")]:
            self.stop(others, grace=GRACE_S + (ACK_WAIT_S if user else 0.0), sig=sig)
        if "recorder" in self.children:
            self.stop(["recorder"], grace=8.0)

    def process_stats(self) -> dict[str, dict]:
        """Per live node: CPU seconds so far and resident memory in MiB (psutil)."""
        import psutil

        out = {}
        for n, ch in self.children.items():
            try:
                p = psutil.Process(ch.proc.pid)
                t = p.cpu_times()
                out[n] = {"cpu_s": t.user + t.system, "rss_mb": p.memory_info().rss / 2**20}
            except psutil.Error:
                pass
        return out

    def run(self, on_event) -> int:
        """Start, watch (``on_event`` gets every episode event), shut down: the exit code."""
        listener = EventListener(self.env, on_event, self.cfg.event_topics())
        try:
            self.start()
            return self.watch(listener)
        finally:
            self.shutdown()
            listener.close()

    # --------------------------------------------------------------- watch
    def watch(self, listener) -> int:
        """Until the manager finishes, a node dies, or a signal: 0, or the failure's exit code."""
        mgr = self.children.get("episode_manager") or self.children[COMPOSED]
        while True:
            if self.interrupted:
                return 130
            listener.spin(0.05)
            for ch in self.children.values():
                rc = ch.proc.poll()
                if rc is None or ch is mgr and rc == 0:
                    continue
                if ch is not mgr and rc == 0 and listener.done:
                    continue
                how = f"was killed by signal {-rc}" if rc < 0 else f"exited with code {rc}"
                if ch.name == COMPOSED:
                    self.log_splitter.join()
                    self.failure = self.log_splitter.failure() or f"node {ch.name} {how}"
                    tail = "\n".join("    " + ln for ln in self.log_splitter.tail())
                    self.failure += f"; the composed process's last log lines ({ch.log}):\n{tail}"
                    return 1
                tail = "\n".join("    " + ln for ln in ch.tail())
                self.failure = f"node {ch.name} {how}; its last log lines ({ch.log}):\n{tail}"
                return 1
            if mgr.proc.poll() == 0:
                # the manager is done; the stepping nodes (and this listener) follow the 'done' event,
                # each once its readers have acknowledged what it sent (nodes.ACK_WAIT_S at most)
                end = time.monotonic() + 3.0 + ACK_WAIT_S
                while time.monotonic() < end and (not listener.done or any(
                        ch.proc.poll() is None for n, ch in self.children.items()
                        if n not in (*APART_NODES, "episode_manager"))):
                    listener.spin(0.05)
                return 0


class LogSplitter:
    """The composed process's output: all of it in ``composed.log``, and each line that a node's logger
    wrote (rcutils' console format ``[LEVEL] [TIME] [LOGGER]: text``, and the lines that continue it)
    in that node's own log too, as it is when the node runs alone."""

    LINE = re.compile(r"^\[[A-Z]+\] \[[0-9.]+\] \[([^\]]+)\]: ")

    def __init__(self, stream, whole: Path, folder: Path, loggers: dict[str, str]):
        import threading

        self.stream, self.loggers = stream, loggers
        self.whole = open(whole, "w")
        self.files = {key: open(folder / f"{key}.log", "w") for key in loggers.values()}
        self.last: deque[str] = deque(maxlen=40)
        self.thread = threading.Thread(target=self._pump, name="composed-logs", daemon=True)
        self.thread.start()

    def _pump(self) -> None:
        to = None
        for line in self.stream:
            self.whole.write(line)
            self.whole.flush()
            self.last.append(line.rstrip("\n"))
            m = self.LINE.match(line)
            if m:
                to = self.files.get(self.loggers.get(m.group(1), ""))
            elif line.startswith(("Traceback", FAILURE_PREFIX)):
                to = None
            if to is not None:
                to.write(line)
                to.flush()
        for f in (self.whole, *self.files.values()):
            f.close()

    def join(self, timeout: float = 5.0) -> None:
        self.thread.join(timeout)

    def tail(self, n: int = 12) -> list[str]:
        return list(self.last)[-n:]

    def failure(self) -> str | None:
        """'node KEY ...' from the composed process's last words, when a node failed."""
        for line in reversed(self.last):
            if line.startswith(FAILURE_PREFIX):
                return "node " + line[len(FAILURE_PREFIX):]
        return None


def _signal(proc, sig):
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            pass


#: the supervisors' listeners, kept alive until the process ends (EventListener.close says why)
_KEPT: list = []


class EventListener:
    """An rclpy node in the supervisor, hearing every fish's episode/event (for the per-episode lines)."""

    def __init__(self, env: dict, on_event, topics=("/episode/event",)):
        import rclpy
        from std_msgs.msg import String

        from ..nodes.common import QOS_EVENTS

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        # the listener must be on the graph's domain; the supervisor's own environment stays as it was (a
        # second Stack in this process, e.g. bench graph's runs, claims a domain of its own)
        with environ_set({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}):
            rclpy.init(context=self.ctx, args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
            self.node = rclpy.create_node("_run_stack", context=self.ctx)  # its DDS participant: read the environment
        for topic in topics:
            self.node.create_subscription(String, topic, self._cb, QOS_EVENTS)
        from rclpy.executors import SingleThreadedExecutor
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.on_event = on_event
        self.done = False
        self.seen = set()

    def _cb(self, msg):
        try:
            ev = json.loads(msg.data)
        except ValueError:
            return
        key = (ev.get("run"), ev.get("event"), ev.get("episode"))
        if ev.get("event") in ("start", "done", "error") and key in self.seen:
            return  # a start repeated while acknowledgements are missing; done and error go to every fish
        self.seen.add(key)
        if ev.get("event") == "done":
            self.done = True
        self.on_event(ev)

    def spin(self, t: float) -> None:
        self.ex.spin_once(timeout_sec=t)

    def close(self) -> None:
        """Stop listening; the node and its DDS participant are kept until the process ends, never torn down.

        Fast DDS 2.14 can deadlock deleting a DataWriter while its event thread finds a remote participant's
        lease expired (the event thread waits for a lock the deleting thread holds; the deleting thread waits
        for the event thread): a supervisor closing its listener as a killed node's lease ran out hung for
        good in a loaded test run (`gdb`: PDP::check_remote_participant_liveliness against
        DataWriterImpl::~DataWriterImpl). The supervisor holds nothing that needs tearing down, so it
        stops spinning and leaves the participant to the process's end (scripts/run_stack.py exits
        without finalisers; a process that goes on, as bench graph's, keeps one idle participant a run)."""
        self.ex.shutdown()
        _KEPT.append((self.node, self.ctx))
