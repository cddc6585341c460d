"""What every node of the graph shares: QoS profiles, sim-time stamps, the episode protocol,
diagnostics counters, parameter declaration with ranges, and a main loop with clean shutdown.

Time: every stamp is simulation time. Each episode's model time t starts at 0 (the gust pulses
are timed from the episode start), while ``/clock`` never runs backwards: episode i is stamped
``time_offset_ns`` (from its start event) + t. Nodes keep the exact float t of the model
themselves (accumulated as the integrators do), stamp messages with offset + t rounded to the
nanosecond, and match the messages of one control period by that nanosecond key.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import time

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from ..core import config as _config
from .links import MANAGER, PLANT, RECORDER, Links, full_name, matched_count  # noqa: F401  (nodes read them here)
from . import wire
from .wire import ns_of, timed_array_cdr  # noqa: F401  (ns_of: the key messages are matched by; in wire, which has no rclpy)

# Data of the control loop: every message counts, nothing is replayed to late joiners. The loop
# itself has one message in flight; the deep history lets readers beside it (the manager, the
# recorder) fall behind for a while without losing anything (reliable + KEEP_LAST would drop).
QOS_DATA = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
# Episode events and per-episode facts (goal, obstacles): late joiners (a recorder, `ros2 topic
# echo`) still get them.
QOS_EVENTS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
QOS_LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# What a person or a standard tool publishes to (RViz's "2D Goal Pose", `ros2 topic pub`): they
# write with the default profile (reliable, volatile, depth 10), which a TRANSIENT_LOCAL reader
# never matches. A volatile reliable reader matches volatile and transient-local writers alike.
QOS_INPUT = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# Display only: keep-last 5, so a slow viewer never holds the loop back (a keep-last writer
# overwrites its oldest sample instead of blocking); reliable, because RViz's displays subscribe
# reliable by default and a reliable reader never matches a best-effort writer.
QOS_DISPLAY = QoSProfile(depth=5, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

# Measurements of a real plant (pose, joint_states): best effort matches every writer, reliable or not
# (a motion-capture driver's sensor-data QoS, a joint_state_broadcaster's reliable default); a late
# sample is worth less than the next one.
QOS_SENSOR = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)

WORLD_FRAME = "world"  # shared by every fish: never prefixed
# the frames a goal may come in: the world frame, none (a bare `ros2 topic pub`), and RViz's default fixed frame
GOAL_FRAMES = ("", WORLD_FRAME, "map")
BODY_FRAME = "base_link"  # prefixed with the node's frame_prefix (robot_state_publisher's convention)

# Global by convention (REP 2002 / rosgraph): one world, one clock, one tf tree, one diagnostics bus.
TOPIC_CLOCK = "/clock"
TOPIC_DIAGNOSTICS = "/diagnostics"
# The fish's own topics are relative: they resolve in the node's namespace (`-r __ns:=/fish1`
# moves them to /fish1/odom, ...), and a node in the root namespace gets the plain /odom.
TOPIC_EVENT = "episode/event"
TOPIC_ACK = "episode/ack"
TOPIC_TICK = "episode/tick"
TOPIC_ODOM = "odom"
TOPIC_FISH_STATE = "fish/state"
TOPIC_JOINTS = "joint_states"
TOPIC_CPG_STATE = "cpg/state"
TOPIC_STAGE_COMMANDS = "cpg/stage_commands"
TOPIC_MODULATION = "cpg/modulation"
TOPIC_JOINT_COMMANDS = "joint_commands"
TOPIC_FORECAST = "current/forecast"
TOPIC_CURRENT = "current"
TOPIC_SCAN = "scan"
TOPIC_GOAL = "goal_pose"
TOPIC_OBSTACLES = "obstacles"
TOPIC_MARKERS = "markers"
TOPIC_PATH = "path"
# plant in the loop (nodes/plant_interface.py, docs/hardware.md): a fish the graph does not simulate.
# The pose as a motion-capture driver publishes it; the joints' position commands in ros2_control's
# convention (forward_command_controller's ``<controller>/commands``, one angle per joint, rad).
TOPIC_POSE = "pose"
TOPIC_POSITION_COMMANDS = "forward_position_controller/commands"

JOINT_NAMES = ["joint1", "joint2"]

# wall seconds a node holds an episode start for unmatched endpoints before it says which
PENDING_WARN_S = 3.0




def time_of_ns(n: int) -> Time:
    return Time(sec=n // 1_000_000_000, nanosec=n % 1_000_000_000)


def stamp_ns(st) -> int:
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def timed_array(t: float, values, dims: list[tuple[str, int]], serialized: bool = False):
    """std_msgs/Float64MultiArray with the model time t in its one padding element (``data_offset``
    = 1, ``data[0]`` = t, s since the episode start) and ``values`` laid out as ``dims`` (label, size),
    row-major. The arrays of the control loop travel this way: flat arrays (de)serialize in tens
    of microseconds where a JointTrajectory of 40 points takes about a millisecond in rclpy.
    ``serialized``: the message's CDR bytes instead (:func:`wire.timed_array_cdr`), for ``publish``."""
    if serialized:
        return timed_array_cdr(t, values, dims)
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    m = Float64MultiArray()
    stride = 1
    for _, size in dims:
        stride *= size
    out = []
    for label, size in dims:
        out.append(MultiArrayDimension(label=label, size=size, stride=stride))
        stride //= size
    m.layout.dim = out
    m.layout.data_offset = 1
    m.data = [float(t), *values]
    return m


def odometry(stamp, child_frame: str, x: float, y: float, psi: float, ug, r: float):
    """nav_msgs/Odometry of a fish: world pose, body-frame velocity over ground ``ug`` (m/s), yaw rate r."""
    from nav_msgs.msg import Odometry

    o = Odometry()
    o.header.stamp = stamp
    o.header.frame_id = WORLD_FRAME
    o.child_frame_id = child_frame
    o.pose.pose.position.x = float(x)
    o.pose.pose.position.y = float(y)
    o.pose.pose.orientation.z = math.sin(0.5 * psi)
    o.pose.pose.orientation.w = math.cos(0.5 * psi)
    o.twist.twist.linear.x = float(ug[0])
    o.twist.twist.linear.y = float(ug[1])
    o.twist.twist.angular.z = float(r)
    return o


def finite(*vals) -> bool:
    return all(math.isfinite(float(v)) for v in vals)


def lane_topic(lane: str, topic: str) -> str:
    """The topic of one fish: ``topic`` itself for the node's own fish (lane ''), else ``lane/topic``
    (relative still, so a manager in a namespace keeps its fish inside it)."""
    return f"{lane}/{topic}" if lane and not topic.startswith("/") else topic


class GraphNode(Links, Node):
    """Base class: config, episode events (start/end + ack), counters on /diagnostics, parameters.

    A node joins the episode protocol (subscribes to the events, offers its acknowledgements) only
    after :meth:`warm_up`: the manager sees a node whose numba kernels are still compiling as not
    yet up, so a cold cache costs start-up time, never a stall verdict."""

    stepping = True  # acknowledges episode starts (the manager waits for every stepping node)
    hardware_id = "robofish_sim"  # what its /diagnostics status says it speaks for (the simulated fish)

    def __init__(self, name: str, **options):
        # options: rclpy Node's keywords; the composed process gives each node its own ``cli_args``
        # (namespace, parameters file) as a separate process gets them on its command line
        super().__init__(name, **options)
        cdir = self.declare("config_dir", "", "folder of the project's YAML config ('' = $ROBOFISH_CONFIG or the package's)",
                            read_only=True)
        try:
            self.cfg = _config.load(cdir) if cdir else _config.default()
        except _config.ConfigError as e:
            raise SystemExit(f"{name}: {e}") from None
        self.recorded = self.declare("recorded", False, "a recorder records this run: every publisher of the loop "
                                     "waits for it to match before an episode starts", read_only=True)
        self.frame_prefix = self.declare("frame_prefix", "", "prefix of this fish's frames (robot_state_publisher's "
                                         "convention: 'fish1/' gives fish1/base_link); the world frame is shared",
                                         read_only=True)
        self.counters: dict[str, int] = {}
        self.offset_ns = 0
        self._needs: list = []
        self._pending_start: dict | None = None
        self._pending_since = 0.0
        self.episode: dict | None = None
        self.done = False
        self.exit_code = 0
        #: stopped by SIGINT (Ctrl-C: a person's stop) before the run finished (set by the main loop before
        #: :meth:`close`, which then waits for the readers as after a finished run); SIGTERM stops at once
        self.interrupted = False
        #: time.monotonic() by which :meth:`close` stops waiting for readers (None: ACK_WAIT_S from then); the
        #: composed process gives all its nodes one
        self.ack_deadline: float | None = None
        self.joined = False
        self._diag_pub = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, QOS_DATA)
        self._next_diag_ns = 0

    def subscribe_array(self, topic: str, callback, qos):
        """A std_msgs/Float64MultiArray reader of the loop: ``callback`` gets the message read from its bytes
        (:func:`wire.float64_multi_array`: ``layout`` and ``data`` as rclpy's object has them, ``data`` a
        float64 numpy array, in a third of the time); bytes that are no such message are counted as
        ``rejected_NAME`` (NAME: the topic as given, its slashes as underscores: ``fish/state`` ->
        ``rejected_fish_state``, as the readers name their other rejections) and never reach it. The
        subscription (for :meth:`need`)."""
        from std_msgs.msg import Float64MultiArray

        key = topic.strip("/").replace("/", "_")

        def on_bytes(data: bytes) -> None:
            try:
                msg = wire.float64_multi_array(data)
            except ValueError as e:
                self.reject(key, f"{topic}: unreadable Float64MultiArray: {e}")
                return
            callback(msg)

        return self.create_subscription(Float64MultiArray, topic, on_bytes, qos, raw=True)

    def join_graph(self) -> None:
        """Take part in the episode protocol: hear the events, offer acknowledgements (after warm_up)."""
        if self.stepping:
            self._ack_pub = self.create_publisher(String, TOPIC_ACK, QoSProfile(
                depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE))
        self.create_subscription(String, TOPIC_EVENT, self._on_event, QOS_EVENTS)
        self.joined = True

    def frame(self, name: str) -> str:
        """This fish's frame ``name`` with the node's frame prefix."""
        return self.frame_prefix + name

    # ------------------------------------------------------------------ parameters
    def declare(self, name, default, description, lo=None, hi=None, read_only=False, step=0):
        """Declare a parameter with a descriptor (and a range for numbers); returns its value."""
        d = ParameterDescriptor(description=description, read_only=read_only)
        given = self._parameter_overrides.get(name)
        if isinstance(default, float) and given is not None and given.type_ == Parameter.Type.INTEGER:
            # `-p max_speed:=3` (or run_stack --set, a params file) parses 3 as an integer, which rclpy
            # refuses for a float parameter: a whole number is a float here
            self._parameter_overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))
        if lo is not None and isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=float(step))]
        elif lo is not None and isinstance(default, int) and not isinstance(default, bool):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=int(step))]
        return self.declare_parameter(name, default, d).value

    # --------------------------------------------------------------------- episodes
    def _on_event(self, msg: String) -> None:
        try:
            ev = json.loads(msg.data)
            kind = ev["event"]
        except (ValueError, KeyError, TypeError):
            self.reject("episode_event", f"unreadable episode event on {TOPIC_EVENT}: {msg.data[:80]!r}")
            return
        if kind == "start":
            cur = self.episode or {}
            if (cur.get("run"), cur.get("episode")) == (ev.get("run"), ev.get("episode")):
                # the manager repeats a start whose acknowledgements it misses: acknowledge again,
                # never reset an episode that may already be running
                if self.stepping:
                    self._ack_pub.publish(String(data=json.dumps({"node": self.get_name(), "episode": ev["episode"],
                                                                  "run": ev.get("run", "")})))
                return
            pending = self._pending_start or {}
            if (pending.get("run"), pending.get("episode")) != (ev.get("run"), ev.get("episode")):
                # (a start sent again while this node waits keeps the wait's age, so its warning does come)
                self._pending_since = time.monotonic()
            self._pending_start = ev
            self._try_start()
        elif kind == "end":
            self.end_episode(ev)
        elif kind == "error":
            # the run failed (a stall names a node): what this node holds goes into its log, so the
            # failure can be read from the logs of the run alone
            self.get_logger().warning(f"at the run's error: {self.describe()}")
        elif kind == "done":
            self.all_done(ev)
        elif kind == "goal":
            self.on_goal_event(ev)

    def describe(self) -> str:
        """One line of this node's state for a failure report: its episode, counters and links."""
        ev = self.episode or {}
        names = self.peer_names()
        links = ", ".join(self.link_wait(e, peers, names) or f"{e.topic_name} (matched)" for e, peers in self._needs)
        return (f"episode {ev.get('episode')} of run {ev.get('run')}, pending start {self._pending_start is not None}, "
                f"counters {dict(sorted(self.counters.items()))}, links: {links}")

    def report_diverged(self, t: float) -> None:
        """Tell the manager this episode's state left its bounds (it ends the episode as diverged)."""
        ev = self.episode or {}
        self._ack_pub.publish(String(data=json.dumps({"node": self.get_name(), "episode": ev.get("episode"),
                                                      "run": ev.get("run", ""), "diverged": t})))

    def _try_start(self) -> None:
        ev = self._pending_start
        if ev is None:
            return
        waiting = self.unmatched()
        if waiting:
            if time.monotonic() - self._pending_since > PENDING_WARN_S:
                self.get_logger().warning(f"episode {ev.get('episode')} not acknowledged yet, links still waiting: "
                                          f"{', '.join(waiting)}", throttle_duration_sec=5.0)
            return
        self._pending_start = None
        self.episode = ev
        self.offset_ns = int(ev.get("time_offset_ns", 0))
        self._next_diag_ns = 0
        self.start_episode(ev)
        if self.stepping:
            self._ack_pub.publish(String(data=json.dumps({"node": self.get_name(), "episode": ev["episode"],
                                                          "run": ev.get("run", "")})))

    def start_episode(self, ev: dict) -> None:  # overridden by stepping nodes
        pass

    def on_goal_event(self, ev: dict) -> None:
        """The episode manager moved the idle episode's target (episode/event ``goal``)."""

    def forward_goal(self, x: float, y: float, stamp: int) -> None:
        """A goal this node heard on goal_pose, handed to the episode manager, which decides (a one-shot
        writer sends at its first matched reader, which may be this node alone). ``stamp``: the sample's
        header stamp (ns), with x and y what names the sample to the manager, which may have heard it too."""
        ev = self.episode or {}
        self._ack_pub.publish(String(data=json.dumps({"node": self.get_name(), "episode": ev.get("episode"),
                                                      "run": ev.get("run", ""), "goal": [float(x), float(y)],
                                                      "stamp": int(stamp)})))

    def end_episode(self, ev: dict) -> None:
        pass

    def all_done(self, ev: dict) -> None:
        """The run is over: a stepping node leaves its loop."""
        self.done = True

    # ------------------------------------------------------------------------ time
    def stamp_ns(self, t: float) -> int:
        """The stamp of model time t (s since the episode start), in ns (what the messages written as bytes carry)."""
        return self.offset_ns + ns_of(t)

    def stamp(self, t: float) -> Time:
        """The stamp of model time t (s since the episode start)."""
        return time_of_ns(self.stamp_ns(t))

    def rel_ns(self, st) -> int:
        """A stamp -> ns since the episode start (the key periods are matched by)."""
        return stamp_ns(st) - self.offset_ns

    # ------------------------------------------------------------------ diagnostics
    def count(self, key: str, n: int = 1) -> None:
        self.counters[key] = self.counters.get(key, 0) + n

    def reject(self, key: str, text: str) -> None:
        """A bad input: counted on /diagnostics, warned about at most every 2 s, never acted on."""
        self.count("rejected_" + key)
        self.get_logger().warning(text, throttle_duration_sec=2.0)

    def maybe_publish_diagnostics(self, t: float) -> None:
        """Counters once per simulated second (and at t = 0)."""
        n = ns_of(t)
        if n < self._next_diag_ns:
            return
        self._next_diag_ns = n + 1_000_000_000
        bad = any(k.startswith(("rejected_", "late_", "missed_")) and v for k, v in self.counters.items())
        level = DiagnosticStatus.WARN if bad else DiagnosticStatus.OK  # (bytes of one byte, as rclpy has a `byte`)
        self._diag_pub.publish(wire.diagnostic_array_cdr(  # as CDR bytes (rclpy's conversion: tens of us)
            self.stamp_ns(t), level[0], self.get_fully_qualified_name(),
            "inputs rejected or late (see values)" if bad else "ok", self.hardware_id,
            [(k, str(v)) for k, v in sorted(self.counters.items())]))

    def warm_up(self) -> None:
        """Run the node's numerical path once before any episode (numba compiles or loads its
        kernels here, not seconds into the first period)."""

    def poll(self) -> float | None:
        """Called by the main loop between callbacks; returns the longest it may wait (s) or None."""
        if self._pending_start is not None:
            self._try_start()
            return 0.01
        return None

    def close(self) -> None:
        # after a finished run, and after Ctrl-C (the bag of an interrupted run holds what the loop
        # sent up to the stop), what this node sent last must reach its readers (the recorder) before
        # the process is gone
        if (self.done or self.interrupted) and self.exit_code == 0:
            self.wait_until_acknowledged(self.publishers, self.ack_seconds())

    def ack_seconds(self) -> float | None:
        """What is left of :attr:`ack_deadline` (None: none set)."""
        return None if self.ack_deadline is None else max(0.0, self.ack_deadline - time.monotonic())


def executor():
    """rclpy's EventsExecutor (ROBOFISH_EXECUTOR=single: the SingleThreadedExecutor)."""
    if os.environ.get("ROBOFISH_EXECUTOR", "events") == "events":
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:  # pragma: no cover - older rclpy
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def run(node_cls, args=None) -> int:
    """rclpy.init, spin until the node is done or SIGINT/SIGTERM, shut down cleanly; the exit code.

    Never raises out of a callback (an EventsExecutor that saw SystemExit inside spin() was seen to
    keep spinning and ignore SIGTERM): callbacks set ``node.done`` and this loop leaves.
    """
    from rclpy.executors import ExternalShutdownException

    stop = {"sig": 0}

    def on_signal(sig, _frame):
        stop["sig"] = sig

    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    code = 0
    try:
        node = node_cls()
        if isinstance(node, GraphNode) and not node.done:
            node.warm_up()
            node.join_graph()
        ex = executor()
        ex.add_node(node)
        while rclpy.ok() and not node.done and not stop["sig"]:
            wait = node.poll()
            ex.spin_once(timeout_sec=0.1 if wait is None else max(0.0, min(wait, 0.1)))
        code = node.exit_code
        node.interrupted = stop["sig"] == signal.SIGINT and not node.done
        drain = getattr(node, "drain", None)
        if drain is not None:
            drain(ex)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as e:
        print(e, file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            try:
                node.close()
            finally:
                node.destroy_node()
        rclpy.try_shutdown()
    if stop["sig"] and code == 0:
        code = 0  # asked to stop: a clean shutdown is a success for a node
    return code
