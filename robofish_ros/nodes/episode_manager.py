"""``episode_manager``: runs a protocol's episodes through the graph and owns simulated time.

The node is a thin wrapper: what to do when is :mod:`.schedule`'s (no ROS), what the graph looks like
:mod:`.graph_health`'s; here are the parameters, the topics and the display.

It conducts one fish or several (``fish``: the namespaces of their node sets, relative to the
manager's own; empty = one fish whose nodes share the manager's namespace). For each fish and
episode it publishes the goal (``goal_pose``), the obstacles (``obstacles``) and a start event
(``episode/event``, JSON with the full scenario and the sensor-noise seed), waits for every
stepping node of every fish to acknowledge it (``episode/ack``), then conducts the control
periods: with a fish's state of t_k in hand (``fish/state``, ``cpg/state``: the simulator's own
exact numbers) it checks the episode's end with the tasks' own pure function
(``core.observation.episode_end``) and either publishes the end event or the fish's tick
``episode/tick`` = t_k that lets period k run. Lockstep (``real_time_factor`` 0) ticks as soon as
the state is in; a real-time factor F paces ticks at t_k / F on the wall clock and counts a
period whose state came in after its deadline as late. ``/clock`` (global, one world) follows
the slowest fish still swimming. It also publishes ``markers`` and ``path`` (``display``).

Several fish swim in waves: fish j of wave w runs episode w·N + j; a wave starts when every fish
of the last one has ended, so all fish share one time offset and one ``/clock``. Each episode
is independent, so its states equal those of the same episode run alone.

With ``protocol`` '' it runs one open-ended episode per fish (``start``, ``target`` parameters)
whose target follows ``goal_pose`` — for watching and for manual use.
"""

from __future__ import annotations

import json
import time
import uuid
from collections import deque

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import MarkerArray

from ..core import observation as observation_functions
from ..core import protocols
from ..core.scenarios import Scenario
from ..core.sensor import RangeSensor
from ..core.sim import FishModel
from ..core.tasks import control_timing
from . import PLANT_NODES, STEPPING_NODES
from . import common
from . import wire
from .display import FishDisplay, obstacle_markers, pose_stamped
from .graph_health import SHARED_CHECK_S, WATCHED_RAW, GraphHealth, absolute, join_names, stalled_node
from .schedule import CPG_STATE, FISH_STATE, Episode, Lane, Schedule

# The numeric parameters' ranges: the descriptors declare them, and scripts/run_stack.py's flags
# take theirs from here (one source).
RANGES = {"seed": (0, 2**31 - 1), "episodes": (0, 100000), "real_time_factor": (0.0, 1000.0),
          "stall_timeout": (0.5, 3600.0), "startup_timeout": (1.0, 3600.0), "display_every": (0, 1000),
          "path_every": (1, 1000), "shared_graph_timeout": (0.5, 3600.0)}


def run_episodes(protocol: str, seed: int, n_episodes: int, start, target, cfg) -> list[Episode]:
    """Every episode of the run, in order: each protocol's (the first ``n_episodes``; 0: all), or with
    ``protocol`` '' the one open-ended episode from ``start`` toward ``target``."""
    if not protocol:
        sc = Scenario(start=tuple(float(v) for v in start), target=(float(target[0]), float(target[1]))).validate()
        return [Episode(0, "target", sc, "idle", 0, "idle", None)]
    out = []
    for name in protocol.split(","):
        if name not in protocols.PROTOCOLS:
            raise SystemExit(f"episode_manager: parameter protocol must be one of {protocols.PROTOCOLS} "
                             f"(comma-separated) or '', got {protocol!r}")
        p = protocols.build(name, seed, cfg)
        if n_episodes:
            p = p.head(n_episodes)
        out += [Episode(len(out) + j, p.task, sc, g, int(s), name, p.time_limit)
                for j, (sc, g, s) in enumerate(zip(p.scenarios, p.groups, p.noise_seeds))]
    return out


#: wall seconds a lane remembers a goal sample it decided: longer than a node's forward takes to arrive
GOAL_SEEN_S = 2.0
#: the goal samples a lane remembers having published itself (one per episode and per move)
OWN_GOALS_KEPT = 64


class FishLane(Lane):
    """One fish's lane of the schedule, with its topics and its display."""

    def __init__(self, mgr: "EpisodeManager", name: str):
        namespace = join_names(mgr.get_namespace(), name)
        self.goal_stamps: dict[tuple, float] = {}  # (stamp ns, x, y) -> wall time decided
        self.own_goals: deque[tuple] = deque(maxlen=OWN_GOALS_KEPT)  # the samples this node published
        # every node a link of the fish may name (common.GraphNode.need), in full: the start event carries it
        peers = {n: join_names(namespace, n) for n in mgr.nodes}
        peers.update({common.PLANT: join_names(namespace, mgr.plant), common.MANAGER: mgr.get_fully_qualified_name()})
        if mgr.recorder:
            peers[common.RECORDER] = absolute(mgr, mgr.recorder)
        super().__init__(name, namespace, [join_names(namespace, n) for n in mgr.nodes], peers)
        self.label = name or mgr.get_namespace().strip("/")

        def topic(t):
            return common.lane_topic(name, t)

        self.topic = topic
        self.event_pub = mgr.create_publisher(String, topic(common.TOPIC_EVENT), common.QOS_EVENTS)
        self.tick_pub = mgr.create_publisher(Clock, topic(common.TOPIC_TICK), common.QOS_DATA)
        self.goal_pub = mgr.create_publisher(PoseStamped, topic(common.TOPIC_GOAL), common.QOS_LATCHED)
        self.obstacle_pub = mgr.create_publisher(MarkerArray, topic(common.TOPIC_OBSTACLES), common.QOS_LATCHED)
        self.marker_pub = mgr.create_publisher(MarkerArray, topic(common.TOPIC_MARKERS), common.QOS_DISPLAY)
        self.path_pub = mgr.create_publisher(Path, topic(common.TOPIC_PATH), common.QOS_DATA)
        mgr.need(self.tick_pub, *(join_names(namespace, n) for n in ("policy", "cpg", "current_source")))
        mgr.create_subscription(String, topic(common.TOPIC_ACK), lambda m: mgr.on_ack(self, m), common.QOS_DATA)
        # the loop's outputs the manager steps by, each from one node of the fish: matched from this
        # end too (common.GraphNode.need) when that node is one the manager waits for
        for tp, key, length, source in ((common.TOPIC_FISH_STATE, FISH_STATE, wire.FISH_STATE_LEN, mgr.plant),
                                        (common.TOPIC_CPG_STATE, CPG_STATE, wire.CPG_STATE_LEN, "cpg")):
            sub = mgr.subscribe_array(topic(tp), lambda m, key=key, n=length: mgr.on_state(self, key, n, m), common.QOS_DATA)
            if source in mgr.nodes:
                mgr.need(sub, join_names(namespace, source))
        sub = mgr.create_subscription(LaserScan, topic(common.TOPIC_SCAN), lambda m: mgr.on_scan(self, m),
                                      common.QOS_DATA)
        if "range_sensor" in mgr.nodes:
            mgr.need(sub, join_names(namespace, "range_sensor"))
        mgr.create_subscription(PoseStamped, topic(common.TOPIC_GOAL), lambda m: mgr.on_goal(self, m),
                                common.QOS_INPUT)
        for t in WATCHED_RAW:
            mgr.create_subscription(Float64MultiArray, topic(t), lambda m, tp=t: self.last_raw.__setitem__(tp, m),
                                    common.QOS_DATA, raw=True)
        self.display = FishDisplay(mgr.model, mgr.sensor, mgr.half_width, mgr.goal_radius, label=name)

    def clear(self, episode) -> None:
        super().clear(episode)
        self.scan = None
        self.last_raw: dict[str, bytes] = {}

    def first_sight(self, stamp: int, x: float, y: float) -> bool:
        """True the first time a goal sample (its header stamp and position) reaches the manager within
        GOAL_SEEN_S, heard on goal_pose or forwarded by a node that heard it: each sample is decided once,
        and this node's own republished samples, which come back, are not decided again. (The same goal sent
        again later, as `ros2 topic pub` sends with a zero stamp, is a sample of its own.)"""
        now = time.monotonic()
        for key in [k for k, t in self.goal_stamps.items() if now - t > GOAL_SEEN_S]:
            del self.goal_stamps[key]
        key = (int(stamp), float(x), float(y))
        if key in self.goal_stamps or key in self.own_goals:
            return False
        self.goal_stamps[key] = now
        return True


class EpisodeManager(common.GraphNode):
    stepping = False

    def __init__(self, **options):
        super().__init__("episode_manager", **options)
        self.protocol = self.declare("protocol", "target", f"protocol: one of {', '.join(protocols.PROTOCOLS)} (or "
                                     "several, comma-separated, run one after the other), or '' for one open-ended "
                                     "episode steered by goal_pose", read_only=True)
        self.seed = self.declare("seed", 0, "protocol seed (0: the report's draw)", *RANGES["seed"], read_only=True)
        self.n_episodes = self.declare("episodes", 0, "how many of each protocol's episodes (0: all)",
                                       *RANGES["episodes"], read_only=True)
        self.policy_spec = self.declare("policy", "", "policy spec handed to the policy nodes with each episode "
                                        "('' follows the task)", read_only=True)
        self.direct = self.declare("direct", False, "the policy drives the joints directly (the no-CPG baseline): "
                                   "the cpg node plays the joint servo", read_only=True)
        self.rtf = self.declare("real_time_factor", 0.0, "0: lockstep, as fast as the graph goes; F > 0: period k "
                                "starts at t_k / F on the wall clock", *RANGES["real_time_factor"])
        self.fish_names = self.declare("fish", [""], "namespaces of the fish's node sets, relative to this node's "
                                       "(['']: one fish, its nodes beside this one)", read_only=True)
        self.nodes = self.declare("nodes", list(STEPPING_NODES), "nodes of each fish that must acknowledge every "
                                  "episode start", read_only=True)
        # the node that publishes each fish's state: the simulator, or the interface to a real fish
        self.plant = next((n for n in self.nodes if n in PLANT_NODES.values()), PLANT_NODES["sim"])
        self.recorder = self.declare("recorder", "", "name of a recorder node to wait for before the first episode "
                                     "(relative to this node's namespace, or absolute; '' = do not wait)",
                                     read_only=True)
        self.stall_timeout = self.declare("stall_timeout", 10.0, "wall seconds without progress in an episode "
                                          "before the run fails, naming what it waits for", *RANGES["stall_timeout"])
        self.shared_timeout = self.declare(
            "shared_graph_timeout", 30.0, "wall seconds this graph's node names may appear twice (another graph on "
            "this ROS domain and namespace) before the run fails; no episode starts meanwhile. Longer than DDS's "
            "lease (Fast DDS 20 s): a node killed outright stays in discovery until its lease ends",
            *RANGES["shared_graph_timeout"])
        self.startup_timeout = self.declare("startup_timeout", 180.0, "wall seconds for every node to come up "
                                            "(numba compiles its kernels on a cold cache) before the run fails",
                                            *RANGES["startup_timeout"])
        self.display_every = self.declare("display_every", 2, "publish markers every N control periods (0: never)",
                                          *RANGES["display_every"])
        self.path_every = self.declare("path_every", 5, "add a pose to path every N control periods (published "
                                       "every 2N)", *RANGES["path_every"])
        self.start_pose = self.declare("start", [0.0, 0.0, 0.0], "idle episode: start x (m), y (m), psi (rad)")
        self.idle_target = self.declare("target", [5.5, 0.0], "idle episode: first target x, y (m)")
        self.model = FishModel.from_config(self.cfg)
        self.sensor = RangeSensor.from_config(self.cfg)
        self.n_sub, self.period, _ = control_timing(self.cfg, self.model.dt)
        self.goal_radius = self.cfg.num("tasks.success.goal_radius")
        self.coll = self.cfg.num("tasks.reward_obstacle.collision_clearance")
        self.half_width = self.cfg.num("fish.geometry.body_half_width")
        self.run_id = uuid.uuid4().hex[:12]
        episodes = run_episodes(self.protocol, self.seed, self.n_episodes, self.start_pose, self.idle_target, self.cfg)
        names = [n.strip("/") for n in self.fish_names] or [""]
        if len(set(names)) != len(names) or (len(names) > 1 and "" in names):
            raise SystemExit(f"episode_manager: parameter fish must name distinct, non-empty namespaces "
                             f"(or be ['']), got {self.fish_names}")
        self.clock_pub = self.create_publisher(Clock, common.TOPIC_CLOCK, common.QOS_DATA)
        self.lanes = [FishLane(self, n) for n in names]
        self.health = GraphHealth(self, self.lanes, self.recorder, self.direct, self.shared_timeout)
        self.schedule = Schedule(
            self.run_id, episodes, self.lanes, self.nodes, self, model=self.model, n_sub=self.n_sub,
            period=self.period, max_steps_of=lambda limit: control_timing(self.cfg, self.model.dt, limit)[2],
            direct=self.direct, real_time_factor=self.rtf, stall_timeout=self.stall_timeout,
            display_every=self.display_every, goal_radius=self.goal_radius, collision_clearance=self.coll,
            half_width=self.half_width, start_fields={"seed": self.seed, "policy": self.policy_spec})
        self.waiting_since = time.monotonic()
        fish = f"{len(self.lanes)} fish ({', '.join(lane.namespace for lane in self.lanes)})"
        self.get_logger().info(f"run {self.run_id}: protocol {self.protocol or '(idle)'} seed {self.seed}, "
                               f"{len(episodes)} episode(s), {fish}, "
                               f"{'lockstep' if self.rtf == 0 else f'real-time factor {self.rtf:g}'}")

    def join_graph(self) -> None:
        """The manager conducts the episodes; it does not take part in them."""

    def peer_names(self) -> dict[str, str]:
        """The manager's links name its fish's nodes in full; the recorder is the one it waits for."""
        return {common.RECORDER: absolute(self, self.recorder)} if self.recorder else {}

    def warm_up(self) -> None:
        z = np.zeros(1)
        observation_functions.hull_points_world(z, z, z, np.zeros((1, 2)), self.model.P)
        self.model.joint_angles(self.model.initial_state(1), self.model.inputs(1))

    def close(self):
        # after a finished run the last events must reach every reader (the recorder) before this
        # process is gone, and after Ctrl-C what was sent up to the stop; after a failure a dead reader
        # would only hold the shutdown back
        if self.interrupted and self.exit_code == 0:
            s = self.schedule
            # where the run stood, for the person who stopped it (and the count a bag of it must hold)
            where = "; ".join(f"fish {lane.namespace}: episode {lane.index}, t = {lane.t_prev:.1f} s"
                              for lane in s.lanes if lane.episode is not None and not lane.ended)
            self.get_logger().info(f"interrupted in phase {s.phase}: {s.ticks} ticks sent" + (f"; {where}" if where else ""))
        if (self.schedule.phase == "finished" or self.interrupted) and self.exit_code == 0:
            self.wait_until_acknowledged(self.publishers, self.ack_seconds())

    # ---------------------------------------------------------------- set-up
    @property
    def idle(self) -> bool:
        return not self.protocol

    # ------------------------------------------------------------- the loop
    def poll(self):
        now = time.monotonic()
        phase = self.schedule.phase
        if phase in ("discover", "ack", "run") and (now - self.health.last_check > SHARED_CHECK_S or phase == "discover"):
            self.health.last_check = now
            text = self.health.shared_graph(now)
            if text is not None:
                self.fail(text)
                return None
        if phase == "discover":
            if self.health.discovered():
                self.schedule.start(now)
            elif now - self.waiting_since > self.startup_timeout:
                missing = self.health.missing_nodes() or self.unmatched() or [self.recorder or "their topics"]
                self.fail(f"nodes not up after {self.startup_timeout:g} s: {', '.join(missing)}")
            return 0.05
        return self.schedule.poll(now)

    # ------------------------------------------------ what the schedule does (schedule.Outputs)
    def announce(self, lane: FishLane):
        """The goal and the obstacles of the lane's episode."""
        lane.display.reset()
        self.offset_ns = self.schedule.offset_ns
        if lane.held_goal is not None:
            self.get_logger().info(f"{lane.namespace}: the episode starts at the goal sent before it "
                                   f"({lane.held_goal[0]:.2f}, {lane.held_goal[1]:.2f})")
        stamp = self.stamp(0.0)
        self.publish_goal(lane, *lane.scenario["target"], stamp)
        lane.obstacle_pub.publish(obstacle_markers(lane.scenario, stamp))

    def publish_goal(self, lane: FishLane, x: float, y: float, stamp):
        """The lane's goal on goal_pose (latched), marked as decided: it comes back to this node, and through
        the nodes that hear it, and is not a goal of anyone else's."""
        lane.own_goals.append((common.stamp_ns(stamp), float(x), float(y)))  # however late it comes back
        lane.goal_pub.publish(pose_stamped(x, y, 0.0, stamp))

    def send_start(self, lane: FishLane):
        lane.event_pub.publish(String(data=json.dumps(lane.start_ev)))

    def event(self, ev: dict, lane: FishLane | None):
        text = String(data=json.dumps(ev))
        for ln in [lane] if lane is not None else self.lanes:
            ln.event_pub.publish(text)
        if ev["event"] in ("done", "error"):  # the run's last counters on /diagnostics, whatever the throttle
            self._next_diag_ns = 0
            self.maybe_publish_diagnostics(0.0)
        if ev["event"] == "done":
            self.get_logger().info("done " + json.dumps(ev))
            self.get_logger().info(f"run {self.run_id}: {ev['episodes']} episode(s) done")
            self.done = True

    def tick(self, lane: FishLane, t: float):
        lane.tick_pub.publish(wire.clock_cdr(self.stamp_ns(t)))  # as CDR bytes (wire)
        self.counters["periods"] = self.schedule.ticks + 1

    def clock(self, ns: int, t: float):
        self.clock_pub.publish(wire.clock_cdr(ns))
        if self.schedule.late:
            self.counters["late_periods"] = self.schedule.late
        self.maybe_publish_diagnostics(t)

    def fail(self, text: str):
        self.get_logger().error(text)
        self.event(self.schedule.error_event(text), None)
        self.exit_code, self.done = 3, True
        self.schedule.phase = "finished"

    def stalled(self, lane: FishLane) -> str:
        """Which node holds the fish's loop up, from the last period each of the loop's messages reached."""
        have = self.health.graph_nodes()
        gone = [n for n in lane.node_names if n not in have]
        if not gone:
            self._seen_raw(lane)
        return stalled_node(lane.seen, lane.t_prev, lane.t_k, lane.episode.task, gone, self.plant)

    def _seen_raw(self, lane: FishLane) -> None:
        """The period of the last command and forecast, read from their kept bytes (at a stall only; bytes that are
        no Float64MultiArray tell nothing)."""
        for topic, raw in lane.last_raw.items():
            try:
                m = wire.float64_multi_array(raw)
            except ValueError:
                continue
            if m.layout.data_offset == 1 and len(m.data):
                lane.seen[topic] = max(lane.seen.get(topic, -1), common.ns_of(m.data[0]))

    # --------------------------------------------------------------- inputs
    def on_ack(self, lane: FishLane, msg: String):
        try:
            a = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(a, dict) and "goal" in a:  # a goal a node heard on goal_pose (common.GraphNode.forward_goal)
            try:
                (x, y), stamp = (float(v) for v in a["goal"]), int(a.get("stamp", 0))
            except (TypeError, ValueError):
                return
            if lane.first_sight(stamp, x, y):
                self.take_goal(lane, x, y, f"{a.get('node', '?')} heard it")
            return
        self.schedule.on_ack(lane, a, time.monotonic())

    def on_state(self, lane: FishLane, key: str, length: int, msg: Float64MultiArray):
        if len(msg.data) == length:
            self.schedule.on_state(lane, key, msg.data, time.monotonic())

    def on_scan(self, lane: FishLane, msg: LaserScan):
        lane.scan = msg
        lane.seen[common.TOPIC_SCAN] = max(lane.seen.get(common.TOPIC_SCAN, -1), self.rel_ns(msg.header.stamp))

    def on_goal(self, lane: FishLane, msg: PoseStamped):
        x, y = msg.pose.position.x, msg.pose.position.y
        if not lane.first_sight(common.stamp_ns(msg.header.stamp), x, y):
            return  # forwarded already by a node that heard it first
        topic = self.resolve_topic_name(lane.topic(common.TOPIC_GOAL))
        if msg.header.frame_id not in common.GOAL_FRAMES:
            self.reject("goal", f"{topic}: goal in frame {msg.header.frame_id!r} refused: goals are in "
                        f"{common.WORLD_FRAME!r} (or 'map', or no frame)")
            return
        if not common.finite(x, y):
            self.reject("goal", f"{topic}: goal ({x}, {y}) refused: not finite")
            return
        self.take_goal(lane, x, y, "")

    def take_goal(self, lane: FishLane, x: float, y: float, via: str):
        """A checked goal, heard here or forwarded by a node (``via``): the schedule decides; a moved target
        goes to the fish's nodes as a goal event (one writer, so in order) and, latched, on goal_pose."""
        topic = self.resolve_topic_name(lane.topic(common.TOPIC_GOAL))
        via = f" ({via})" if via else ""
        what = self.schedule.on_goal(lane, x, y)
        if what == "refused":
            self.reject("goal", f"{topic}: goal ({x:.2f}, {y:.2f}){via} refused: protocol {self.protocol!r} owns the "
                        "goal (an --idle stack takes goals)")
        elif what == "held":
            self.get_logger().info(f"{topic}: goal ({x:.2f}, {y:.2f}){via} held until the episode starts")
        elif what == "moved":
            self.get_logger().info(f"{lane.namespace}: new goal ({x:.2f}, {y:.2f}){via}")
            self.event(self.schedule.goal_event(lane), lane)
            # latched: a reader that missed the click (a one-shot writer sends at its first match), RViz's
            # goal display, a late joiner, gets it; this node's own copy comes back equal and is ignored
            self.publish_goal(lane, x, y, self.stamp(lane.t_prev))

    # -------------------------------------------------------------- display
    def display(self, lane: FishLane):
        stamp = self.stamp(lane.t_k)
        scan = lane.scan
        ranges = scan.ranges if scan is not None and self.rel_ns(scan.header.stamp) == common.ns_of(lane.t_k) else None
        lane.marker_pub.publish(lane.display.update(lane.last_pose, lane.target, ranges, stamp))
        if lane.k % self.path_every == 0:
            lane.display.add_to_path(lane.last_pose, stamp)
        if lane.k % (2 * self.path_every) == 0:
            lane.path_pub.publish(lane.display.path)


def main(args=None):
    raise SystemExit(common.run(EpisodeManager, args))


if __name__ == "__main__":
    main()
