"""``episode_manager``: runs a protocol's episodes through the graph and owns simulated time.

For each episode it publishes the goal (``/goal_pose``), the obstacles (``/obstacles``) and a
start event (``/episode/event``, JSON with the full scenario and the sensor-noise seed), waits for
every stepping node to acknowledge it, then conducts the control periods: with the fish state of
t_k in hand (``/fish/state``, ``/cpg/state``: the simulator's own exact numbers) it checks the episode's end with the tasks' own pure
function (success, collision, time limit) and either publishes the end event or the tick
``/clock`` = t_k that lets period k run. Lockstep (``real_time_factor`` 0) ticks as soon as the
state is in; a real-time factor F paces ticks at t_k / F on the wall clock and counts a period
whose state came in after its deadline as late. It also publishes ``/markers`` (body and tail,
target, beams in the world frame; the obstacles are on the latched ``/obstacles``) and ``/path``.

With ``protocol`` '' it runs one open-ended episode (``start``, ``target`` parameters) whose
target follows ``/goal_pose`` — for watching and for manual use.
"""

from __future__ import annotations

import json
import math
import time
import uuid

import numpy as np
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import ColorRGBA, Float64MultiArray, String
from visualization_msgs.msg import Marker, MarkerArray

from ..control import default_policy_spec, load_policy
from ..core import layout as L
from ..core import observation as O
from ..core import protocols as PR
from ..core.scenarios import Scenario
from ..core.sensor import RangeSensor
from ..core.sim import FishModel
from ..core.tasks import control_timing
from . import common as C
from . import wire as W
from .range_sensor import obstacle_slots

STEPPING_NODES = ["fish_dynamics", "cpg", "current_source", "range_sensor", "policy"]


def scenario_json(sc: Scenario) -> dict:
    return {"start": [float(v) for v in sc.start], "target": [float(v) for v in sc.target],
            "circles": np.asarray(sc.circles, float).reshape(-1, 3).tolist(),
            "rects": np.asarray(sc.rects, float).reshape(-1, 5).tolist(),
            "current": np.asarray(sc.current, float).reshape(-1).tolist()}


def obstacle_markers(scenario: dict, stamp) -> list[Marker]:
    out = []
    for i, (cx, cy, r) in enumerate(scenario.get("circles", [])):
        m = Marker(ns="obstacles", id=i, type=Marker.CYLINDER, action=Marker.ADD)
        m.pose.position.x, m.pose.position.y = float(cx), float(cy)
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = 2.0 * float(r)
        m.scale.z = 0.1
        m.color = ColorRGBA(r=0.5, g=0.5, b=0.55, a=0.9)
        out.append(m)
    for i, (cx, cy, w, h, ang) in enumerate(scenario.get("rects", [])):
        m = Marker(ns="obstacles", id=100 + i, type=Marker.CUBE, action=Marker.ADD)
        m.pose.position.x, m.pose.position.y = float(cx), float(cy)
        m.pose.orientation.z, m.pose.orientation.w = math.sin(0.5 * ang), math.cos(0.5 * ang)
        m.scale.x, m.scale.y, m.scale.z = float(w), float(h), 0.1
        m.color = ColorRGBA(r=0.5, g=0.5, b=0.55, a=0.9)
        out.append(m)
    for m in out:
        m.header.frame_id = C.WORLD_FRAME
        m.header.stamp = stamp
    return out


class EpisodeManager(C.GraphNode):
    stepping = False

    def close(self):
        # after a finished run the last events must reach every reader (the recorder) before this
        # process is gone; after a failure a dead reader would only hold the shutdown back
        if self.phase == "finished" and self.exit_code == 0:
            from rclpy.duration import Duration
            self.event_pub.wait_for_all_acked(Duration(seconds=2))

    def __init__(self):
        super().__init__("episode_manager")
        self.protocol = self.declare("protocol", "target", f"protocol: one of {', '.join(PR.PROTOCOLS)} (or several, "
                                     "comma-separated, run one after the other), or '' for "
                                     "one open-ended episode steered by /goal_pose", read_only=True)
        self.seed = self.declare("seed", 0, "protocol seed (0: the report's draw)", lo=0, hi=2**31 - 1, read_only=True)
        self.n_episodes = self.declare("episodes", 0, "how many of each protocol's episodes (0: all)", lo=0,
                                       hi=100000, read_only=True)
        self.policy_spec = self.declare("policy", "", "policy spec, to tell CPG from direct-drive episodes "
                                        "('' follows the task)", read_only=True)
        self.rtf = self.declare("real_time_factor", 0.0, "0: lockstep, as fast as the graph goes; F > 0: period k "
                                "starts at t_k / F on the wall clock", lo=0.0, hi=1000.0)
        self.nodes = self.declare("nodes", list(STEPPING_NODES), "nodes that must acknowledge every episode start",
                                  read_only=True)
        self.recorder = self.declare("recorder", "", "name of a recorder node to wait for before the first episode "
                                     "('' = do not wait)", read_only=True)
        self.stall_timeout = self.declare("stall_timeout", 10.0, "wall seconds without progress before the run "
                                          "fails, naming what it waits for", lo=0.5, hi=3600.0)
        self.display_every = self.declare("display_every", 2, "publish /markers every N control periods (0: never)",
                                          lo=0, hi=1000)
        self.path_every = self.declare("path_every", 5, "add a pose to /path every N control periods (published "
                                       "every 2N)", lo=1, hi=1000)
        self.start_pose = self.declare("start", [0.0, 0.0, 0.0], "idle episode: start x (m), y (m), psi (rad)")
        self.idle_target = self.declare("target", [5.5, 0.0], "idle episode: first target x, y (m)")
        self.model = FishModel.from_config(self.cfg)
        self.sensor = RangeSensor.from_config(self.cfg)
        self.n_sub, self.period, self.max_steps = control_timing(self.cfg, self.model.dt)
        self.goal_radius = self.cfg.num("tasks.success.goal_radius", lo=0.0)
        self.coll = self.cfg.num("tasks.reward_obstacle.collision_clearance")
        self.half_width = self.cfg.num("fish.geometry.body_half_width", lo=0.0)
        self.run_id = uuid.uuid4().hex[:12]
        self.episodes = self._episodes()
        self.direct = self._direct()

        self.clock_pub = self.create_publisher(Clock, C.TOPIC_CLOCK, C.QOS_DATA)
        self.event_pub = self.create_publisher(String, C.TOPIC_EVENT, C.QOS_EVENTS)
        self.goal_pub = self.create_publisher(PoseStamped, C.TOPIC_GOAL, C.QOS_LATCHED)
        self.obst_pub = self.create_publisher(MarkerArray, C.TOPIC_OBSTACLES, C.QOS_LATCHED)
        self.marker_pub = self.create_publisher(MarkerArray, C.TOPIC_MARKERS, C.QOS_DISPLAY)
        self.path_pub = self.create_publisher(Path, C.TOPIC_PATH, C.QOS_DATA)
        self.need(self.clock_pub, 2)  # policy, current_source
        z = np.zeros(1)
        O.hull_points_world(z, z, z, np.zeros((1, 2)), self.model.P)  # numba: compile or load now
        self.model.joint_angles(self.model.initial_state(1), self.model.inputs(1))
        self.create_subscription(String, C.TOPIC_ACK, self.on_ack, C.QOS_DATA)
        self.create_subscription(Float64MultiArray, C.TOPIC_FISH_STATE, self.on_fish, C.QOS_DATA)
        self.create_subscription(Float64MultiArray, C.TOPIC_CPG_STATE, self.on_cpg, C.QOS_DATA)
        self.create_subscription(LaserScan, C.TOPIC_SCAN, self.on_scan, C.QOS_DATA)
        # the loop's other arrays, only to name the node that stalls: kept raw, read only then
        self.last_raw: dict[str, bytes] = {}
        for topic in (C.TOPIC_MODULATION, C.TOPIC_JOINT_COMMANDS, C.TOPIC_FORECAST):
            self.create_subscription(Float64MultiArray, topic, lambda m, tp=topic: self.last_raw.__setitem__(tp, m),
                                     C.QOS_DATA, raw=True)
        self.seen = {}
        self.create_subscription(PoseStamped, C.TOPIC_GOAL, self.on_goal, C.QOS_LATCHED)

        self.phase = "discover"  # discover -> ack -> run -> (next episode) ... -> finished
        self.ep = -1
        self.k = 0
        self.acks: set[str] = set()
        self.fish: dict[int, list] = {}  # /fish/state rows by ns of t
        self.cpg: dict[int, list] = {}   # /cpg/state rows by ns of t
        self.scan = None
        self.waiting_since = time.monotonic()
        self.last_start_pub = 0.0
        self.tick_due = None
        self.wall0 = None
        self.late = 0
        self.ticks = 0
        self.latencies: list[float] = []
        self._tick_wall = None
        self.sim_total = 0.0
        self.run_wall = 0.0  # wall time inside episodes (acks to end), for the real-time factor
        self.path = Path()
        self.path.header.frame_id = C.WORLD_FRAME
        self.get_logger().info(f"run {self.run_id}: protocol {self.protocol or '(idle)'} seed {self.seed}, "
                               f"{len(self.episodes)} episode(s), "
                               f"{'lockstep' if self.rtf == 0 else f'real-time factor {self.rtf:g}'}")

    # ---------------------------------------------------------------- set-up
    def _episodes(self):
        if not self.protocol:
            tgt = [float(v) for v in self.idle_target]
            sc = Scenario(start=tuple(float(v) for v in self.start_pose), target=(tgt[0], tgt[1])).validate()
            return [("target", sc, "idle", 0, "idle", None)]
        out = []
        for name in self.protocol.split(","):
            if name not in PR.PROTOCOLS:
                raise SystemExit(f"episode_manager: parameter protocol must be one of {PR.PROTOCOLS} (comma-separated) "
                                 f"or '', got {self.protocol!r}")
            p = PR.build(name, self.seed, self.cfg)
            if self.n_episodes:
                p = p.head(self.n_episodes)
            out += [(p.task, sc, g, int(s), name, p.time_limit) for sc, g, s in zip(p.scenarios, p.groups, p.noise_seeds)]
        return out

    def _direct(self) -> bool:
        task = self.episodes[0][0] if self.episodes else "target"
        spec = self.policy_spec or default_policy_spec(task)
        try:
            return bool(getattr(load_policy(spec, cfg=self.cfg), "direct", False))
        except (ValueError, FileNotFoundError, OSError) as e:
            raise SystemExit(f"episode_manager: cannot read policy {spec!r}: {e}") from None

    @property
    def idle(self) -> bool:
        return not self.protocol

    # ------------------------------------------------------------- the loop
    def poll(self):
        super().poll()
        now = time.monotonic()
        if self.phase == "discover":
            if self._discovered():
                self.next_episode()
            elif now - self.waiting_since > self.stall_timeout:
                self.fail(f"nodes not up after {self.stall_timeout:g} s: {', '.join(self._missing_nodes()) or self.recorder}")
            return 0.05
        if self.phase == "ack":
            if now - self.waiting_since > self.stall_timeout:
                missing = sorted(set(self.nodes) - self.acks)
                self.fail(f"episode {self.ep}: {' and '.join(missing)} stalled (no acknowledgement of the episode's "
                          f"start within {self.stall_timeout:g} s)")
            elif now - self.last_start_pub > 1.0:
                self.publish_start()  # a start sent before discovery completed can be lost
            return 0.1
        if self.phase == "run":
            if self.tick_due is not None:
                wait = self.tick_due - now
                if wait <= 0:
                    self.tick()
                    self.check()
                    return None
                return wait
            if now - self.waiting_since > self.stall_timeout:
                self.fail(self._stall_text())
        return None

    def _graph_nodes(self) -> set[str]:
        return set(self.get_node_names())

    def _missing_nodes(self) -> list[str]:
        have = self._graph_nodes()
        return [n for n in self.nodes if n not in have]

    def _discovered(self) -> bool:
        if self._missing_nodes() or not self.ready():
            return False
        # every stepping node hears the events, and the manager hears its acks
        subs = {i.node_name for i in self.get_subscriptions_info_by_topic(C.TOPIC_EVENT)}
        pubs = {i.node_name for i in self.get_publishers_info_by_topic(C.TOPIC_ACK)}
        if not set(self.nodes) <= subs or not set(self.nodes) <= pubs:
            return False
        if self.recorder:
            topics = [C.TOPIC_EVENT, C.TOPIC_ODOM, C.TOPIC_JOINTS, C.TOPIC_CLOCK, C.TOPIC_FISH_STATE,
                      C.TOPIC_CPG_STATE, C.TOPIC_MODULATION if not self.direct else C.TOPIC_JOINT_COMMANDS]
            for tp in topics:
                if self.recorder not in {i.node_name for i in self.get_subscriptions_info_by_topic(tp)}:
                    return False
        return True

    def _stall_text(self) -> str:
        return (f"episode {self.ep}: no progress for {self.stall_timeout:g} s waiting for the state of "
                f"t = {self.t_k:.2f} s: {self.stalled_node()}")

    def stalled_node(self) -> str:
        """Which node holds the loop up, from the last period each of the loop's messages reached."""
        gone = self._missing_nodes()
        if gone:
            return f"node(s) gone from the graph: {', '.join(gone)}"
        self._seen_raw()
        prev, now = C.ns_of(self.t_prev), C.ns_of(self.t_k)
        seen = {tp: self.seen.get(tp, -1) for tp in (C.TOPIC_FISH_STATE, C.TOPIC_CPG_STATE, C.TOPIC_SCAN, C.TOPIC_FORECAST,
                                                     C.TOPIC_MODULATION, C.TOPIC_JOINT_COMMANDS)}
        cmd = max(seen[C.TOPIC_MODULATION], seen[C.TOPIC_JOINT_COMMANDS])
        at = f"t = {self.t_prev:.2f} s"
        if seen[C.TOPIC_FISH_STATE] < prev:
            if seen[C.TOPIC_FORECAST] < prev:
                return f"current_source stalled (no current forecast for the period from {at})"
            return f"fish_dynamics stalled (no fish state of {at})"
        if seen[C.TOPIC_CPG_STATE] < prev:
            return f"cpg stalled (no joint state of {at})"
        if cmd < prev:
            if self.task == "obstacle" and seen[C.TOPIC_SCAN] < prev:
                return f"range_sensor stalled (no scan of {at})"
            return f"policy stalled (it has the state of {at} but sent no command)"
        if seen[C.TOPIC_CPG_STATE] < now:
            return f"cpg stalled (it has the command for {at} but sent no joint kinematics)"
        if seen[C.TOPIC_FORECAST] < prev:
            return f"current_source stalled (no current forecast for the period from {at})"
        return f"fish_dynamics stalled (it has the kinematics and the current from {at} but sent no state)"

    def _seen_raw(self) -> None:
        """The period of the last command and forecast, read from their kept bytes (at a stall only)."""
        from rclpy.serialization import deserialize_message

        for topic, raw in self.last_raw.items():
            m = deserialize_message(raw, Float64MultiArray)
            if m.layout.data_offset == 1 and len(m.data):
                self.seen[topic] = max(self.seen.get(topic, -1), C.ns_of(m.data[0]))

    def fail(self, text: str):
        self.get_logger().error(text)
        self.event_pub.publish(String(data=json.dumps({"event": "error", "run": self.run_id, "episode": self.ep,
                                                       "message": text})))
        self.exit_code, self.done = 3, True
        self.phase = "finished"

    # ------------------------------------------------------------ episodes
    def next_episode(self):
        self.ep += 1
        if self.ep >= len(self.episodes):
            lat = np.asarray(self.latencies) * 1e3
            done = {"event": "done", "run": self.run_id, "episodes": len(self.episodes), "late_periods": self.late,
                    "periods": self.ticks, "simulated_s": self.sim_total, "episode_wall_s": self.run_wall,
                    "period_latency_ms_p50": float(np.percentile(lat, 50)) if len(lat) else None,
                    "period_latency_ms_p99": float(np.percentile(lat, 99)) if len(lat) else None}
            self.event_pub.publish(String(data=json.dumps(done)))
            self.get_logger().info("done " + json.dumps(done))
            self.get_logger().info(f"run {self.run_id}: {len(self.episodes)} episode(s) done")
            self.phase = "finished"
            self.done = True
            return
        task, sc, group, noise_seed, protocol, time_limit = self.episodes[self.ep]
        self.task = task
        self.max_steps = control_timing(self.cfg, self.model.dt, time_limit)[2]
        self.scenario = scenario_json(sc)
        self.target = np.asarray(sc.target, float).reshape(1, 2)
        self.obst = obstacle_slots(self.scenario)
        if self.ep > 0:  # /clock never runs backwards: the next episode starts a period after this one ended
            self.offset_ns += C.ns_of(self.t_k) + C.ns_of(self.period)
        self.k = 0
        self.t_k = 0.0
        self.t_prev = 0.0
        self.seen = {}
        self.last_raw = {}
        self.acks = set()
        self.fish.clear()
        self.cpg.clear()
        self.min_clear = math.inf
        self.path.poses = []
        self.make_display()
        now_stamp = self.stamp(0.0)
        goal = PoseStamped()
        goal.header.frame_id = C.WORLD_FRAME
        goal.header.stamp = now_stamp
        goal.pose.position.x, goal.pose.position.y = self.scenario["target"]
        goal.pose.orientation.w = 1.0
        self.goal_pub.publish(goal)
        clear = [Marker(ns="obstacles", action=Marker.DELETEALL)]
        clear[0].header.frame_id = C.WORLD_FRAME
        self.obst_pub.publish(MarkerArray(markers=clear + obstacle_markers(self.scenario, now_stamp)))
        self.start_ev = {"event": "start", "run": self.run_id, "episode": self.ep, "protocol": protocol,
                         "seed": self.seed, "task": task, "group": group, "noise_seed": noise_seed,
                         "direct": self.direct, "policy": self.policy_spec, "control_period": self.period,
                         "real_time_factor": self.rtf,
                         "max_steps": self.max_steps if not self.idle else None, "time_offset_ns": self.offset_ns,
                         "scenario": self.scenario}
        self.phase = "ack"
        self.waiting_since = time.monotonic()
        self.publish_start()

    def publish_start(self):
        self.last_start_pub = time.monotonic()
        self.event_pub.publish(String(data=json.dumps(self.start_ev)))

    def end(self, outcome: str):
        ev = {"event": "end", "run": self.run_id, "episode": self.ep, "outcome": outcome, "t": self.t_k,
              "steps": self.k, "time_offset_ns": self.offset_ns, "wall_s": time.monotonic() - self.wall0}
        self.event_pub.publish(String(data=json.dumps(ev)))
        self.tick_due = None
        self._tick_wall = None
        self.sim_total += self.t_k
        self.run_wall += time.monotonic() - self.wall0
        self.next_episode()

    # --------------------------------------------------------------- inputs
    def on_ack(self, msg: String):
        try:
            a = json.loads(msg.data)
        except ValueError:
            return
        if a.get("run") != self.run_id or a.get("episode") != self.ep:
            return
        if a.get("diverged") is not None and self.phase == "run":
            self.end("diverged")
            return
        self.acks.add(a.get("node", ""))
        if self.phase == "ack" and set(self.nodes) <= self.acks:
            self.phase = "run"
            self.waiting_since = time.monotonic()
            self.wall0 = time.monotonic()  # real-time pacing restarts with every episode
            self.ep_ticks = 0
            # the first tick is the go: every node has reset, the state of t_0 may now go out (a state
            # sent before a node had reset would be lost to it)
            self.tick_due = self.wall0
            self.tick()

    def on_fish(self, msg: Float64MultiArray):
        if self.phase in ("run", "ack") and len(msg.data) == W.FISH_STATE_LEN:
            key = C.ns_of(msg.data[0])
            self.seen[C.TOPIC_FISH_STATE] = max(self.seen.get(C.TOPIC_FISH_STATE, -1), key)
            self.fish[key] = list(msg.data)
            self.check()

    def on_cpg(self, msg: Float64MultiArray):
        if self.phase in ("run", "ack") and len(msg.data) == W.CPG_STATE_LEN:
            key = C.ns_of(msg.data[0])
            self.seen[C.TOPIC_CPG_STATE] = max(self.seen.get(C.TOPIC_CPG_STATE, -1), key)
            self.cpg[key] = list(msg.data)
            self.check()

    def on_scan(self, msg: LaserScan):
        self.scan = msg
        self._saw(C.TOPIC_SCAN, msg)

    def _saw(self, topic, msg):
        self.seen[topic] = max(self.seen.get(topic, -1), self.rel_ns(msg.header.stamp))

    def on_goal(self, msg: PoseStamped):
        if self.idle and C.finite(msg.pose.position.x, msg.pose.position.y):
            self.target = np.array([[msg.pose.position.x, msg.pose.position.y]])
            self.scenario["target"] = self.target[0].tolist()
            self.get_logger().info(f"new goal ({msg.pose.position.x:.2f}, {msg.pose.position.y:.2f})")

    # ---------------------------------------------------------------- step
    def check(self):
        """With the state of t_k in hand: end the episode or schedule the tick of period k. In lockstep
        the loop does not wait for this node, so states of later periods may already be in hand."""
        while self.phase == "run" and self.tick_due is None and self._check_one():
            pass

    def _check_one(self) -> bool:
        """One period; True when it ticked and the next state may already be waiting."""
        key = C.ns_of(self.t_k)
        if key not in self.fish or key not in self.cpg:
            return False
        fish, cpg = self.fish.pop(key), self.cpg.pop(key)
        if self._tick_wall is not None:  # tick of period k-1 -> state of t_k: one period's round trip
            self.latencies.append(time.monotonic() - self._tick_wall)
            self._tick_wall = None
        for d in (self.fish, self.cpg):
            for old in [k for k in d if k < key]:
                del d[old]
        S, INP = W.states_from_rows(np.asarray([fish]), np.asarray([cpg]), self.direct)
        x, y, psi = S[:, L.X], S[:, L.Y], S[:, L.PSI]
        self.last_pose = (x, y, psi, self.model.joint_angles(S, INP))
        # k >= 1 here (the first tick went out with the go): the tasks check the end after a step, never at the reset
        d, _ = O.target_geometry(x, y, psi, self.target)
        clear = np.full(1, np.inf)
        if self.task == "obstacle":
            clear = O.hull_clearance(x, y, psi, self.last_pose[3], *self.obst, self.model.P, self.half_width)
        success, collision = O.episode_events(self.task, d, clear, self.goal_radius, self.coll)
        if collision[0]:
            self.end("collision")
            return False
        if success[0]:
            if not self.idle:
                self.end("success")
                return False
            self.event_pub.publish(String(data=json.dumps({"event": "goal_reached", "run": self.run_id,
                                                           "episode": self.ep, "t": self.t_k})))
        if not self.idle and self.k >= self.max_steps:
            self.end("timeout")
            return False
        now = time.monotonic()
        if self.rtf > 0:
            due = self.wall0 + self.ep_ticks * self.period / self.rtf
            if now > due + 1e-3:
                self.late += 1
                self.count("late_periods")
            self.tick_due = max(due, now)
            return False
        self.tick()
        return True

    def tick(self):
        self.tick_due = None
        self.clock_pub.publish(Clock(clock=self.stamp(self.t_k)))
        self._tick_wall = time.monotonic()
        self.ticks += 1
        self.ep_ticks += 1
        self.count("periods")
        self.maybe_publish_diagnostics(self.t_k)
        if self.display_every and self.k % self.display_every == 0 and self.k > 0:
            self.publish_display()
        self.k += 1
        self.t_prev = self.t_k
        self.t_k = self.model.period_end_time(self.t_k, self.n_sub)
        self.waiting_since = time.monotonic()

    # -------------------------------------------------------------- display
    def make_display(self):
        """The episode's display markers, built once and updated in place every period (building and
        serializing a fresh MarkerArray costs ~0.5 ms in rclpy)."""
        def marker(ns, kind, color, n_points=0):
            m = Marker(ns=ns, id=0, type=kind, action=Marker.ADD, color=color)
            m.header.frame_id = C.WORLD_FRAME
            m.pose.orientation.w = 1.0
            m.points = [Point() for _ in range(n_points)]
            return m

        body = marker("fish", Marker.LINE_STRIP, ColorRGBA(r=1.0, g=0.45, b=0.1, a=1.0), 4)
        body.scale.x = 2 * self.half_width
        tgt = marker("target", Marker.CYLINDER, ColorRGBA(r=0.1, g=0.8, b=0.2, a=0.8))
        tgt.scale.x = tgt.scale.y = 2 * self.goal_radius
        tgt.scale.z = 0.05
        beams = marker("beams", Marker.LINE_LIST, ColorRGBA(r=0.2, g=0.5, b=1.0, a=0.6), 2 * self.sensor.beams)
        beams.scale.x = 0.005
        self.display = MarkerArray(markers=[body, tgt, beams])

    def publish_display(self):
        x, y, psi, joints = self.last_pose
        st = self.stamp(self.t_k)
        body, tgt, beams = self.display.markers
        h = O.hull_points_world(x, y, psi, joints, self.model.P)[0]  # nose, CoM, joint 1, joint 2, tip
        for pt, (px, py) in zip(body.points, h[[0, 2, 3, 4]].tolist()):
            pt.x, pt.y = px, py
        tgt.pose.position.x, tgt.pose.position.y = self.target[0].tolist()
        if self.scan is not None and self.rel_ns(self.scan.header.stamp) == C.ns_of(self.t_k):
            ox, oy = self.sensor.origin(x[0], y[0], psi[0])
            ang = psi[0] + self.sensor.offsets
            r = np.asarray(self.scan.ranges, float)
            ends = np.stack([ox + r * np.cos(ang), oy + r * np.sin(ang)], axis=1).tolist()
            for j, (ex, ey) in enumerate(ends):
                a, b = beams.points[2 * j], beams.points[2 * j + 1]
                a.x, a.y = float(ox), float(oy)
                b.x, b.y = ex, ey
        for m in self.display.markers:
            m.header.stamp = st
        self.marker_pub.publish(self.display)
        if self.k % self.path_every == 0:
            ps = PoseStamped()
            ps.header.frame_id = C.WORLD_FRAME
            ps.header.stamp = st
            ps.pose.position.x, ps.pose.position.y = float(x[0]), float(y[0])
            ps.pose.orientation.z, ps.pose.orientation.w = math.sin(0.5 * psi[0]), math.cos(0.5 * psi[0])
            self.path.poses.append(ps)
        if self.k % (2 * self.path_every) == 0:
            self.path.header.stamp = st
            self.path_pub.publish(self.path)

def main(args=None):
    raise SystemExit(C.run(EpisodeManager, args))


if __name__ == "__main__":
    main()
