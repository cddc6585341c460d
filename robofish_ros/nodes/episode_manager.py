"""``episode_manager``: runs a protocol's episodes through the graph and owns simulated time.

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
import os
import time
import uuid

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import MarkerArray

from ..core import layout
from ..core import observation as observation_functions
from ..core import protocols
from ..core.scenarios import Scenario, obstacle_slots, scenario_json
from ..core.sensor import RangeSensor
from ..core.sim import FishModel
from ..core.tasks import control_timing
from . import STEPPING_NODES
from . import common
from . import wire
from .display import FishDisplay, obstacle_markers, pose_stamped

# The numeric parameters' ranges: the descriptors declare them, and scripts/run_stack.py's flags
# take theirs from here (one source).
RANGES = {"seed": (0, 2**31 - 1), "episodes": (0, 100000), "real_time_factor": (0.0, 1000.0),
          "stall_timeout": (0.5, 3600.0), "startup_timeout": (1.0, 3600.0), "display_every": (0, 1000),
          "path_every": (1, 1000), "shared_graph_timeout": (0.5, 3600.0)}

# The loop's other arrays, heard only to name the node that stalls (kept raw, read only then).
WATCHED_RAW = (common.TOPIC_MODULATION, common.TOPIC_JOINT_COMMANDS, common.TOPIC_FORECAST)


SHARED_CHECK_S = 0.5  # wall seconds between looks for another graph with this one's names


def join_names(*parts: str) -> str:
    """Join ROS name parts into an absolute name ('/' + non-empty parts)."""
    return "/" + "/".join(p.strip("/") for p in parts if p.strip("/"))


class FishLane:
    """One fish: its topics, its episode of the current wave, and the state of that episode."""

    def __init__(self, mgr: "EpisodeManager", name: str):
        self.name = name  # the namespace of its node set, relative to the manager ('' = the manager's own)
        self.namespace = join_names(mgr.get_namespace(), name)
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
        mgr.need(self.tick_pub, 3)  # policy, cpg, current_source
        mgr.create_subscription(String, topic(common.TOPIC_ACK), lambda m: mgr.on_ack(self, m), common.QOS_DATA)
        # the loop's outputs the manager steps by, each from one node of the fish: matched from this
        # end too (common.GraphNode.need) when that node is one the manager waits for
        for tp, cb, kind, source in ((common.TOPIC_FISH_STATE, mgr.on_fish, Float64MultiArray, "fish_dynamics"),
                                     (common.TOPIC_CPG_STATE, mgr.on_cpg, Float64MultiArray, "cpg"),
                                     (common.TOPIC_SCAN, mgr.on_scan, LaserScan, "range_sensor")):
            sub = mgr.create_subscription(kind, topic(tp), lambda m, cb=cb: cb(self, m), common.QOS_DATA)
            if source in mgr.nodes:
                mgr.need(sub, 1)
        mgr.create_subscription(PoseStamped, topic(common.TOPIC_GOAL), lambda m: mgr.on_goal(self, m),
                                common.QOS_INPUT)
        for t in WATCHED_RAW:
            mgr.create_subscription(Float64MultiArray, topic(t), lambda m, tp=t: self.last_raw.__setitem__(tp, m),
                                    common.QOS_DATA, raw=True)
        self.display = FishDisplay(mgr.model, mgr.sensor, mgr.half_width, mgr.goal_radius, label=name)
        self.node_names = [join_names(self.namespace, n) for n in mgr.nodes]
        self.clear(None)

    def clear(self, episode) -> None:
        """Ready for ``episode`` = (index, task, scenario, group, noise seed, protocol, time limit) or None."""
        self.episode = episode
        self.running = False
        self.outcome = None if episode is not None else "none"
        self.k = 0
        self.t_k = 0.0
        self.t_prev = 0.0
        self.acks: set[str] = set()
        self.fish: dict[int, list] = {}  # fish/state rows by ns of t
        self.cpg: dict[int, list] = {}   # cpg/state rows by ns of t
        self.scan = None
        self.seen: dict[str, int] = {}
        self.last_raw: dict[str, bytes] = {}
        self.tick_due = None
        self.tick_wall = None
        self.ep_ticks = 0
        self.waiting_since = time.monotonic()
        self.last_pose = None

    @property
    def index(self) -> int:
        return self.episode[0]

    @property
    def ended(self) -> bool:
        return self.outcome is not None


class EpisodeManager(common.GraphNode):
    stepping = False

    def __init__(self):
        super().__init__("episode_manager")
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
        self.episodes = self._episodes()
        names = [n.strip("/") for n in self.fish_names] or [""]
        if len(set(names)) != len(names) or (len(names) > 1 and "" in names):
            raise SystemExit(f"episode_manager: parameter fish must name distinct, non-empty namespaces "
                             f"(or be ['']), got {self.fish_names}")
        self.clock_pub = self.create_publisher(Clock, common.TOPIC_CLOCK, common.QOS_DATA)
        self.lanes = [FishLane(self, n) for n in names]
        self.phase = "discover"  # discover -> ack -> run -> (next wave) ... -> finished
        self.wave = -1
        self.waiting_since = time.monotonic()
        self.last_start_pub = 0.0
        self.last_shared_check = 0.0
        self.shared_since = None
        self.doubled: list[str] = []  # our node names that another graph also uses
        self.shared_logged = False
        self.wall0 = None
        self.clock_ns = -1
        self.late = 0
        self.ticks = 0
        self.latencies: list[float] = []
        self.sim_total = 0.0
        self.run_wall = 0.0  # wall time inside waves (acks to end), for the real-time factor
        fish = f"{len(self.lanes)} fish ({', '.join(lane.namespace for lane in self.lanes)})"
        self.get_logger().info(f"run {self.run_id}: protocol {self.protocol or '(idle)'} seed {self.seed}, "
                               f"{len(self.episodes)} episode(s), {fish}, "
                               f"{'lockstep' if self.rtf == 0 else f'real-time factor {self.rtf:g}'}")

    def join_graph(self) -> None:
        """The manager conducts the episodes; it does not take part in them."""

    def warm_up(self) -> None:
        z = np.zeros(1)
        observation_functions.hull_points_world(z, z, z, np.zeros((1, 2)), self.model.P)
        self.model.joint_angles(self.model.initial_state(1), self.model.inputs(1))

    def close(self):
        # after a finished run the last events must reach every reader (the recorder) before this
        # process is gone; after a failure a dead reader would only hold the shutdown back
        if self.phase == "finished" and self.exit_code == 0:
            self.wait_until_acknowledged(self.publishers)

    # ---------------------------------------------------------------- set-up
    def _episodes(self):
        """(task, scenario, group, noise seed, protocol, time limit) of every episode, in order."""
        if not self.protocol:
            tgt = [float(v) for v in self.idle_target]
            sc = Scenario(start=tuple(float(v) for v in self.start_pose), target=(tgt[0], tgt[1])).validate()
            return [("target", sc, "idle", 0, "idle", None)]
        out = []
        for name in self.protocol.split(","):
            if name not in protocols.PROTOCOLS:
                raise SystemExit(f"episode_manager: parameter protocol must be one of {protocols.PROTOCOLS} "
                                 f"(comma-separated) or '', got {self.protocol!r}")
            p = protocols.build(name, self.seed, self.cfg)
            if self.n_episodes:
                p = p.head(self.n_episodes)
            out += [(p.task, sc, g, int(s), name, p.time_limit) for sc, g, s in zip(p.scenarios, p.groups, p.noise_seeds)]
        return out

    @property
    def idle(self) -> bool:
        return not self.protocol

    def publish_event(self, ev: dict, lanes=None) -> None:
        text = String(data=json.dumps(ev))
        for lane in lanes if lanes is not None else self.lanes:
            lane.event_pub.publish(text)

    # ------------------------------------------------------------- the loop
    def poll(self):
        now = time.monotonic()
        if self.phase in ("discover", "ack", "run") and (now - self.last_shared_check > SHARED_CHECK_S
                                                         or self.phase == "discover"):
            self.last_shared_check = now
            if self._shared_graph(now):
                return None
        if self.phase == "discover":
            if self._discovered():
                self.next_wave()
            elif now - self.waiting_since > self.startup_timeout:
                missing = self._missing_nodes() or self.unmatched() or [self.recorder or "their topics"]
                self.fail(f"nodes not up after {self.startup_timeout:g} s: {', '.join(missing)}")
            return 0.05
        if self.phase == "ack":
            if now - self.waiting_since > self.stall_timeout:
                missing = [n for lane in self.lanes if not lane.ended
                           for n, short in zip(lane.node_names, self.nodes) if short not in lane.acks]
                self.fail(f"episode {self._episode_list()}: {' and '.join(missing)} stalled (no acknowledgement of the "
                          f"episode's start within {self.stall_timeout:g} s)")
            elif now - self.last_start_pub > 1.0:
                self.publish_starts()  # a start sent before discovery completed can be lost
            return 0.1
        if self.phase == "run":
            waits = []
            for lane in self.lanes:
                if lane.ended:
                    continue
                if lane.tick_due is not None:
                    wait = lane.tick_due - now
                    if wait <= 0:
                        self.tick(lane)
                        self.check(lane)
                        if self.phase != "run":
                            return None
                        continue
                    waits.append(wait)
                elif now - lane.waiting_since > self.stall_timeout:
                    self.fail(self._stall_text(lane))
                    return None
            return min(waits) if waits else None
        return None

    def _shared_graph(self, now: float) -> bool:
        """Fail when another graph shares this one's domain and names (its node names appear twice, for
        ``shared_graph_timeout``): their messages would mix, and the bag would measure neither. While names
        are doubled no episode starts (``_discovered``): a killed graph's nodes leave discovery when their
        lease ends, and then this one goes on."""
        names = [join_names(ns, n) for n, ns in self.get_node_names_and_namespaces()]
        ours = {self.get_fully_qualified_name(), *(n for lane in self.lanes for n in lane.node_names)}
        if self.recorder:
            ours.add(self._recorder_name())
        self.doubled = sorted(n for n in ours if names.count(n) > 1)
        if not self.doubled:
            self.shared_since = None
            return False
        self.shared_since = self.shared_since or now
        if now - self.shared_since < self.shared_timeout:
            if not self.shared_logged:
                self.shared_logged = True
                self.get_logger().warning(f"{', '.join(self.doubled)} appear twice in the graph: waiting up to "
                                          f"{self.shared_timeout:g} s for the other graph to leave before failing")
            return False
        domain = os.environ.get("ROS_DOMAIN_ID", "0")
        self.fail(f"another node graph shares ROS_DOMAIN_ID={domain} and these names: {', '.join(self.doubled)} "
                  "appear twice; the two graphs' messages would mix. Run one of them on another ROS_DOMAIN_ID or in "
                  "another namespace (run_stack.py --namespace)")
        return True

    def _graph_nodes(self) -> set[str]:
        return {join_names(ns, n) for n, ns in self.get_node_names_and_namespaces()}

    def _missing_nodes(self) -> list[str]:
        have = self._graph_nodes()
        return [n for lane in self.lanes for n in lane.node_names if n not in have]

    def _recorder_name(self) -> str:
        return self.recorder if self.recorder.startswith("/") else join_names(self.get_namespace(), self.recorder)

    def _endpoints(self, infos) -> set[str]:
        return {join_names(i.node_namespace, i.node_name) for i in infos}

    def _discovered(self) -> bool:
        if self.doubled or self._missing_nodes() or not self.ready():
            return False
        for lane in self.lanes:  # every stepping node hears the events, and the manager hears its acks
            event = self.resolve_topic_name(lane.topic(common.TOPIC_EVENT))
            ack = self.resolve_topic_name(lane.topic(common.TOPIC_ACK))
            subs = self._endpoints(self.get_subscriptions_info_by_topic(event))
            pubs = self._endpoints(self.get_publishers_info_by_topic(ack))
            if not set(lane.node_names) <= subs or not set(lane.node_names) <= pubs:
                return False
            if self.recorder:
                command = common.TOPIC_JOINT_COMMANDS if self.direct else common.TOPIC_MODULATION
                for tp in (common.TOPIC_EVENT, common.TOPIC_ODOM, common.TOPIC_JOINTS, common.TOPIC_FISH_STATE,
                           common.TOPIC_CPG_STATE, command):
                    name = self.resolve_topic_name(lane.topic(tp))
                    if self._recorder_name() not in self._endpoints(self.get_subscriptions_info_by_topic(name)):
                        return False
        if self.recorder:
            clock = self._endpoints(self.get_subscriptions_info_by_topic(common.TOPIC_CLOCK))
            return self._recorder_name() in clock
        return True

    def _stall_text(self, lane: FishLane) -> str:
        where = f" of {lane.namespace}" if len(self.lanes) > 1 else ""
        return (f"episode {lane.index}{where}: no progress for {self.stall_timeout:g} s waiting for the state of "
                f"t = {lane.t_k:.2f} s: {self.stalled_node(lane)}")

    def stalled_node(self, lane: FishLane) -> str:
        """Which node holds the fish's loop up, from the last period each of the loop's messages reached."""
        have = self._graph_nodes()
        gone = [n for n in lane.node_names if n not in have]
        if gone:
            return f"node(s) gone from the graph: {', '.join(gone)}"
        self._seen_raw(lane)
        prev, now = common.ns_of(lane.t_prev), common.ns_of(lane.t_k)
        seen = {tp: lane.seen.get(tp, -1) for tp in (common.TOPIC_FISH_STATE, common.TOPIC_CPG_STATE,
                                                     common.TOPIC_SCAN, *WATCHED_RAW)}
        cmd = max(seen[common.TOPIC_MODULATION], seen[common.TOPIC_JOINT_COMMANDS])
        at = f"t = {lane.t_prev:.2f} s"
        if seen[common.TOPIC_FISH_STATE] < prev:
            if seen[common.TOPIC_FORECAST] < prev:
                return f"current_source stalled (no current forecast for the period from {at})"
            return f"fish_dynamics stalled (no fish state of {at})"
        if seen[common.TOPIC_CPG_STATE] < prev:
            return f"cpg stalled (no joint state of {at})"
        if cmd < prev:
            if lane.episode[1] == "obstacle" and seen[common.TOPIC_SCAN] < prev:
                return f"range_sensor stalled (no scan of {at})"
            return f"policy stalled (it has the state of {at} but sent no command)"
        if seen[common.TOPIC_CPG_STATE] < now:
            return f"cpg stalled (it has the command for {at} but sent no joint kinematics)"
        if seen[common.TOPIC_FORECAST] < prev:
            return f"current_source stalled (no current forecast for the period from {at})"
        return f"fish_dynamics stalled (it has the kinematics and the current from {at} but sent no state)"

    def _seen_raw(self, lane: FishLane) -> None:
        """The period of the last command and forecast, read from their kept bytes (at a stall only)."""
        from rclpy.serialization import deserialize_message

        for topic, raw in lane.last_raw.items():
            m = deserialize_message(raw, Float64MultiArray)
            if m.layout.data_offset == 1 and len(m.data):
                lane.seen[topic] = max(lane.seen.get(topic, -1), common.ns_of(m.data[0]))

    def fail(self, text: str):
        self.get_logger().error(text)
        self.publish_event({"event": "error", "run": self.run_id, "episode": self._episode_index(),
                            "message": text})
        self.exit_code, self.done = 3, True
        self.phase = "finished"

    def _running(self) -> list[FishLane]:
        return [lane for lane in self.lanes if not lane.ended]

    def _episode_list(self) -> str:
        return ", ".join(str(lane.index) for lane in self._running()) or "-"

    def _episode_index(self):
        running = self._running()
        return running[0].index if len(self.lanes) == 1 and running else (
            self.lanes[0].index if len(self.lanes) == 1 and self.lanes[0].episode else None)

    # ------------------------------------------------------------ episodes
    def next_wave(self):
        if self.wave >= 0:  # /clock never runs backwards: the next wave starts a period after this one ended
            self.offset_ns += max(common.ns_of(lane.t_k) for lane in self.lanes if lane.episode) + \
                common.ns_of(self.period)
        self.wave += 1
        first = self.wave * len(self.lanes)
        if first >= len(self.episodes):
            self.finish()
            return
        for j, lane in enumerate(self.lanes):
            i = first + j
            lane.clear((i, *self.episodes[i]) if i < len(self.episodes) else None)
            if lane.episode is not None:
                self.announce(lane)
        self.phase = "ack"
        self.waiting_since = time.monotonic()
        self.publish_starts()

    def finish(self):
        lat = np.asarray(self.latencies) * 1e3
        done = {"event": "done", "run": self.run_id, "episodes": len(self.episodes), "fish": len(self.lanes),
                "late_periods": self.late, "periods": self.ticks, "simulated_s": self.sim_total,
                "episode_wall_s": self.run_wall,
                "period_latency_ms_p50": float(np.percentile(lat, 50)) if len(lat) else None,
                "period_latency_ms_p99": float(np.percentile(lat, 99)) if len(lat) else None}
        self.publish_event(done)
        self.get_logger().info("done " + json.dumps(done))
        self.get_logger().info(f"run {self.run_id}: {len(self.episodes)} episode(s) done")
        self.phase = "finished"
        self.done = True

    def announce(self, lane: FishLane):
        """The goal, the obstacles and the start event of the lane's episode."""
        i, task, sc, group, noise_seed, protocol, time_limit = lane.episode
        lane.max_steps = None if self.idle else control_timing(self.cfg, self.model.dt, time_limit)[2]
        lane.scenario = scenario_json(sc)
        lane.target = np.asarray(sc.target, float).reshape(1, 2)
        lane.obstacles = obstacle_slots(lane.scenario)
        lane.display.reset()
        stamp = self.stamp(0.0)
        goal = pose_stamped(*lane.scenario["target"], 0.0, stamp)
        lane.goal_pub.publish(goal)
        lane.obstacle_pub.publish(obstacle_markers(lane.scenario, stamp))
        lane.start_ev = {"event": "start", "run": self.run_id, "episode": i, "protocol": protocol,
                         "seed": self.seed, "task": task, "group": group, "noise_seed": noise_seed,
                         "direct": self.direct, "policy": self.policy_spec, "control_period": self.period,
                         "real_time_factor": self.rtf, "max_steps": lane.max_steps, "time_offset_ns": self.offset_ns,
                         "fish": lane.namespace, "scenario": lane.scenario}

    def publish_starts(self):
        self.last_start_pub = time.monotonic()
        for lane in self._running():
            if not set(self.nodes) <= lane.acks:
                lane.event_pub.publish(String(data=json.dumps(lane.start_ev)))

    def end(self, lane: FishLane, outcome: str):
        ev = {"event": "end", "run": self.run_id, "episode": lane.index, "outcome": outcome, "t": lane.t_k,
              "steps": lane.k, "time_offset_ns": self.offset_ns, "wall_s": time.monotonic() - self.wall0,
              "fish": lane.namespace}
        self.publish_event(ev, [lane])
        lane.outcome = outcome
        lane.tick_due = None
        lane.tick_wall = None
        self.sim_total += lane.t_k
        if not self._running():
            self.run_wall += time.monotonic() - self.wall0
            self.next_wave()
        else:
            self.publish_clock()

    # --------------------------------------------------------------- inputs
    def on_ack(self, lane: FishLane, msg: String):
        try:
            a = json.loads(msg.data)
        except ValueError:
            return
        if lane.episode is None or a.get("run") != self.run_id or a.get("episode") != lane.index or lane.ended:
            return
        if a.get("diverged") is not None and lane.running:
            self.end(lane, "diverged")
            return
        lane.acks.add(a.get("node", ""))
        if self.phase == "ack" and all(set(self.nodes) <= ln.acks for ln in self._running()):
            self.go()

    def go(self):
        """Every node of every fish has reset: the first ticks go out (a state sent before a node had
        reset would be lost to it)."""
        self.phase = "run"
        self.wall0 = time.monotonic()  # real-time pacing restarts with every wave
        for lane in self._running():
            lane.running = True
            lane.waiting_since = self.wall0
            self.tick(lane)

    def on_fish(self, lane: FishLane, msg: Float64MultiArray):
        self._on_state(lane, msg, common.TOPIC_FISH_STATE, lane.fish, wire.FISH_STATE_LEN)

    def on_cpg(self, lane: FishLane, msg: Float64MultiArray):
        self._on_state(lane, msg, common.TOPIC_CPG_STATE, lane.cpg, wire.CPG_STATE_LEN)

    def _on_state(self, lane: FishLane, msg, topic: str, rows: dict, length: int):
        """A state row of the fish's episode (kept by the ns of its t) and, maybe, the period's check."""
        if lane.episode is not None and not lane.ended and len(msg.data) == length:
            key = common.ns_of(msg.data[0])
            lane.seen[topic] = max(lane.seen.get(topic, -1), key)
            rows[key] = list(msg.data)
            self.check(lane)

    def on_scan(self, lane: FishLane, msg: LaserScan):
        lane.scan = msg
        lane.seen[common.TOPIC_SCAN] = max(lane.seen.get(common.TOPIC_SCAN, -1), self.rel_ns(msg.header.stamp))

    def on_goal(self, lane: FishLane, msg: PoseStamped):
        x, y = msg.pose.position.x, msg.pose.position.y
        if self.idle and lane.episode is not None and common.finite(x, y) and \
                msg.header.frame_id in common.GOAL_FRAMES and not np.allclose(lane.target[0], (x, y)):
            lane.target = np.array([[x, y]])
            lane.scenario["target"] = lane.target[0].tolist()
            self.get_logger().info(f"{lane.namespace}: new goal ({x:.2f}, {y:.2f})")
            # a goal sent once (RViz's click, `ros2 topic pub --once`: a one-shot writer sends as soon as it
            # matches its first reader) may reach this node and not the policy: passed on, latched, it
            # reaches every reader of goal_pose; this node's own copy comes back equal and is ignored
            lane.goal_pub.publish(msg)

    # ---------------------------------------------------------------- step
    def check(self, lane: FishLane):
        """With the state of t_k in hand: end the episode or schedule the tick of period k. In lockstep
        the loop does not wait for this node, so states of later periods may already be in hand."""
        while self.phase == "run" and lane.running and not lane.ended and lane.tick_due is None \
                and self._check_one(lane):
            pass

    def _check_one(self, lane: FishLane) -> bool:
        """One period; True when it ticked and the next state may already be waiting."""
        key = common.ns_of(lane.t_k)
        if key not in lane.fish or key not in lane.cpg:
            return False
        fish, cpg = lane.fish.pop(key), lane.cpg.pop(key)
        if lane.tick_wall is not None:  # tick of period k-1 -> state of t_k: one period's round trip
            self.latencies.append(time.monotonic() - lane.tick_wall)
            lane.tick_wall = None
        for rows in (lane.fish, lane.cpg):
            for old in [k for k in rows if k < key]:
                del rows[old]
        S, INP = wire.states_from_rows(np.asarray([fish]), np.asarray([cpg]), self.direct)
        x, y, psi = S[:, layout.X], S[:, layout.Y], S[:, layout.PSI]
        lane.last_pose = (x, y, psi, self.model.joint_angles(S, INP))
        task = lane.episode[1]
        d, _ = observation_functions.target_geometry(x, y, psi, lane.target)
        clear = np.full(1, np.inf)
        if task == "obstacle":
            clear = observation_functions.hull_clearance(x, y, psi, lane.last_pose[3], *lane.obstacles,
                                                         self.model.P, self.half_width)
        ends = observation_functions.episode_end(task, lane.k, lane.max_steps, d, clear, self.goal_radius, self.coll)
        outcome = observation_functions.outcome_of(*ends)
        if outcome == "success" and self.idle:
            self.publish_event({"event": "goal_reached", "run": self.run_id, "episode": lane.index, "t": lane.t_k,
                                "fish": lane.namespace}, [lane])
        elif outcome is not None:
            self.end(lane, outcome)
            return False
        now = time.monotonic()
        if self.rtf > 0:
            due = self.wall0 + lane.ep_ticks * self.period / self.rtf
            if now > due + 1e-3:
                self.late += 1
                self.count("late_periods")
            lane.tick_due = max(due, now)
            return False
        self.tick(lane)
        return True

    def tick(self, lane: FishLane):
        lane.tick_due = None
        lane.tick_pub.publish(Clock(clock=self.stamp(lane.t_k)))
        lane.tick_wall = time.monotonic()
        self.ticks += 1
        lane.ep_ticks += 1
        self.count("periods")
        if self.display_every and lane.k % self.display_every == 0 and lane.k > 0:
            self.publish_display(lane)
        lane.k += 1
        lane.t_prev = lane.t_k
        lane.t_k = self.model.period_end_time(lane.t_k, self.n_sub)
        lane.waiting_since = time.monotonic()
        self.publish_clock()

    def publish_clock(self):
        """/clock: the start of the period the slowest fish still swimming is in."""
        running = self._running()
        if not running:
            return
        t = min(lane.t_prev for lane in running)
        n = self.offset_ns + common.ns_of(t)
        if n > self.clock_ns or self.clock_ns < 0:
            self.clock_ns = n
            self.clock_pub.publish(Clock(clock=common.time_of_ns(n)))
            self.maybe_publish_diagnostics(t)

    # -------------------------------------------------------------- display
    def publish_display(self, lane: FishLane):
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
