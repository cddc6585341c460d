"""``policy``: the task observation (eqs. 30-31), the policy, and the modulation (eqs. 26-28).

With every input of t_k in hand — ``odom``, ``fish/state`` (f_hat, A_hat, y_dot_tail from the tail
filters, and the measured joint angles for the hull clearance) and, for the obstacle task, ``scan`` — and, in real-time mode, the tick of period k
(``episode/tick`` = t_k), it checks the episode's end with the tasks' own function (the manager reaches
the same verdict from the same numbers and publishes it; in lockstep the loop runs
policy -> cpg -> fish_dynamics -> policy, three hops, with the manager beside it), builds the observation with the same pure functions as the environments
(``core.observation``), asks the policy (``control.load_policy``: ``builtin:NAME``, a file, or
``pid``) and publishes ``cpg/modulation`` ``[lambda_k, kappa_k]`` (or ``joint_commands`` for
the no-CPG baseline). The target comes with the episode and follows ``goal_pose`` (RViz's
"2D Goal Pose" and ``ros2 topic pub`` alike: the subscription is volatile, so default-QoS writers
match); a goal farther than ``max_goal_distance`` or in another frame is rejected. Topic names
are relative (they move with the node's namespace).
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64MultiArray

from ..control import default_policy_spec, load_policy
from ..core import layout
from ..core import observation
from ..core import params
from ..core.modulation import modulate
from ..core.scenarios import obstacle_slots
from ..core.sensor import RangeSensor
from ..core.sim import FishModel
from . import common
from . import wire


class PolicyNode(common.GraphNode):
    def __init__(self, **options):
        super().__init__("policy", **options)
        self.spec = self.declare("policy", "", "policy: builtin:NAME, a policy file, or pid; '' follows the task "
                                 "of each episode (builtin:td3-target, td3-obstacle, td3-station)")
        self.wait_scan = self.declare("wait_for_scan", True, "lockstep: wait for the scan of t_k (obstacle task); "
                                      "false: use the latest scan")
        self.max_goal = self.declare("max_goal_distance", 50.0, "goals farther than this from the fish (m) are "
                                     "rejected", lo=0.0, hi=1e4)
        self.model = FishModel.from_config(self.cfg)
        self.sensor = RangeSensor.from_config(self.cfg)
        self.scales = observation.Scales.from_config(self.cfg)
        self.servo_limit = float(self.model.P[params.P_SERVO_LIMIT])
        self.half_width = self.cfg.num("fish.geometry.body_half_width")
        self._policies: dict[tuple, object] = {}
        self.pol = None
        self.task = "target"
        self.direct = False
        self.active = False
        self.target = np.zeros((1, 2))
        self.obst = obstacle_slots({})
        self.lam = np.zeros(1)
        self.cmd1 = np.zeros(1)
        self.tick = -1
        self.acted = -1
        self.odom = self.fish = self.scan = None
        self._t_exact = None
        self.mod_pub = self.create_publisher(Float64MultiArray, common.TOPIC_MODULATION, common.QOS_DATA)
        self.cmd_pub = self.create_publisher(Float64MultiArray, common.TOPIC_JOINT_COMMANDS, common.QOS_DATA)
        self.need(self.mod_pub, "cpg")
        self.need(self.cmd_pub, "cpg")
        self.need(self.create_subscription(Clock, common.TOPIC_TICK, self.on_tick, common.QOS_DATA), common.MANAGER)
        # raw: the eight numbers it needs are read from the CDR bytes (wire.odometry_fields), and a
        # scan is deserialized only in the obstacle task, where the observation uses it
        self.need(self.create_subscription(Odometry, common.TOPIC_ODOM, self.on_odom, common.QOS_DATA, raw=True),
                  common.PLANT)
        self.need(self.subscribe_array(common.TOPIC_FISH_STATE, self.on_fish, common.QOS_DATA), common.PLANT)
        self.need(self.create_subscription(LaserScan, common.TOPIC_SCAN, self.on_scan, common.QOS_DATA, raw=True),
                  "range_sensor")
        self.create_subscription(PoseStamped, common.TOPIC_GOAL, self.on_goal, common.QOS_INPUT)
        self.idle = False  # the episode is an open-ended one that follows goal_pose (protocol 'idle')
        self.held_goals: list[tuple[float, float, int]] = []  # goals heard before the first episode: x, y, stamp
        if self.spec:  # fail at start, not at the first episode
            self._load(self.spec, None, False)

    def warm_up(self):
        z = np.zeros(1)  # numba: compile or load now, not in the first period
        observation.hull_points_world(z, z, z, np.zeros((1, 2)), self.model.P)
        observation.hull_clearance(z, z, z, np.zeros((1, 2)), *obstacle_slots({"circles": [[2.0, 0.0, 0.5]]}),
                                   self.model.P, self.half_width)
        self.model.joint_angles(self.model.initial_state(1), self.model.inputs(1))
        if not self._policies:  # '' follows the task: the shipped actors share one kernel
            self._load(default_policy_spec("target"), "target", False)
        for policy in self._policies.values():  # the actor's kernel
            if getattr(policy, "obs_dim", None):
                policy.act(np.zeros((1, policy.obs_dim)), {})

    # ------------------------------------------------------------------ episode
    def _load(self, spec, task, direct):
        key = (spec, task, direct)
        if key not in self._policies:
            try:
                self._policies[key] = load_policy(spec, task=task, cfg=self.cfg)
            except (ValueError, FileNotFoundError, OSError) as e:
                raise SystemExit(f"policy: cannot load {spec!r}: {e}") from None
        return self._policies[key]

    def start_episode(self, ev):
        self.task = ev["task"]
        self.direct = bool(ev.get("direct", False))
        spec = self.spec or ev.get("policy") or default_policy_spec(self.task, direct=self.direct)
        try:
            self.pol = self._load(spec, self.task, self.direct)
        except SystemExit as e:
            self.get_logger().error(str(e))
            self.exit_code, self.done = 2, True
            return
        if bool(getattr(self.pol, "direct", False)) != self.direct:
            self.get_logger().error(f"policy {spec} is {'direct drive' if self.pol.direct else 'CPG'}; the episode is "
                                    f"{'direct drive' if self.direct else 'CPG'}")
            self.exit_code, self.done = 2, True
            return
        self.pol.reset(1)
        self.lam_max = self.cfg.num(f"tasks.modulation.lambda_max_{self.task}")
        self.dlam_max = self.cfg.num("tasks.modulation.dlambda_max")
        self.k_f = self.cfg.num("tasks.modulation.k_f")
        sc = ev["scenario"]
        self.target = np.asarray(sc["target"], float).reshape(1, 2)
        self.idle = ev.get("protocol") == "idle"
        held, self.held_goals = self.held_goals, []
        for x, y, stamp in held:  # heard before the episode, perhaps by this node alone: the manager decides
            self.forward_goal(x, y, stamp)
        self.obst = obstacle_slots(sc)
        self.lam = np.zeros(1)
        self.cmd1 = np.zeros(1)
        self.tick = self.acted = -1
        self.steps = 0
        self.gate = float(ev.get("real_time_factor") or 0.0) > 0.0  # real time: wait for the paced tick
        self.max_steps = ev.get("max_steps")
        self.goal_radius = self.cfg.num("tasks.success.goal_radius")
        self.coll = self.cfg.num("tasks.reward_obstacle.collision_clearance")
        self.odom = self.fish = self.scan = None
        self.active = True

    def end_episode(self, ev):
        self.active = False

    # ------------------------------------------------------------------- inputs
    def on_tick(self, msg):
        self.tick = self.rel_ns(msg.clock)
        self.try_act()

    def on_odom(self, raw: bytes):
        try:
            f = wire.odometry_fields(raw)
        except ValueError as e:  # (odometry_fields turns a message cut short into one)
            self.reject("odom", f"{common.TOPIC_ODOM}: unreadable Odometry ({e})")
            return
        if not common.finite(*f[1:]):
            self.reject("odom", f"{common.TOPIC_ODOM}: non-finite pose or twist {f[1:]}")
            return
        self.odom = f
        self.try_act()

    def on_fish(self, msg):
        if len(msg.data) != wire.FISH_STATE_LEN or not np.isfinite(msg.data).all():
            self.reject("fish_state", f"{common.TOPIC_FISH_STATE}: expected {wire.FISH_STATE_LEN} finite values")
            return
        self.fish = msg
        self.try_act()

    def on_scan(self, raw: bytes):
        if self.task != "obstacle":
            return
        from rclpy.serialization import deserialize_message

        try:
            msg = deserialize_message(raw, LaserScan)
        except RuntimeError as e:  # bytes that are no LaserScan (a raw subscription takes what is sent)
            self.reject("scan", f"{common.TOPIC_SCAN}: unreadable LaserScan ({e})")
            return
        r = np.asarray(msg.ranges, float)
        if len(r) != self.sensor.beams or not np.isfinite(r).all():
            self.reject("scan", f"{common.TOPIC_SCAN}: expected {self.sensor.beams} finite ranges, got {len(r)}")
            return
        self.scan = msg
        self.try_act()

    def on_goal(self, msg: PoseStamped):
        g = (msg.pose.position.x, msg.pose.position.y)
        if msg.header.frame_id not in common.GOAL_FRAMES:
            self.reject("goal", f"{common.TOPIC_GOAL}: frame {msg.header.frame_id!r} is not {common.WORLD_FRAME!r}; goal ignored")
            return
        here = (self.odom[1], self.odom[2]) if self.odom else (0.0, 0.0)
        if not common.finite(*g) or math.hypot(g[0] - here[0], g[1] - here[1]) > self.max_goal:
            self.reject("goal", f"{common.TOPIC_GOAL}: goal {g} is not finite or farther than {self.max_goal:g} m; ignored")
            return
        # the episode manager decides (a one-shot writer sends at its first matched reader, which may be this node
        # alone); a moved target comes back as a goal event. The header's stamp names the sample to the manager,
        # which may have heard it itself
        stamp = common.stamp_ns(msg.header.stamp)
        if self.episode is None:  # before the first episode: held, handed on when it starts
            self.held_goals.append((g[0], g[1], stamp))
            self.get_logger().debug(f"{common.TOPIC_GOAL}: goal ({g[0]:.2f}, {g[1]:.2f}) held until the episode starts")
            return
        self.forward_goal(g[0], g[1], stamp)

    def on_goal_event(self, ev):
        key = (ev.get("run"), ev.get("episode"))
        e, pending = self.episode or {}, self._pending_start or {}
        if key == (e.get("run"), e.get("episode")) and self.idle:
            self.target = np.asarray(ev["target"], float).reshape(1, 2)
            self.count("goals")
        elif key == (pending.get("run"), pending.get("episode")):  # moved while this node waits to start it
            pending["scenario"]["target"] = list(ev["target"])

    # --------------------------------------------------------------------- act
    def try_act(self):
        if not self.active or self.odom is None:
            return
        t = self.odom[0] - self.offset_ns
        if t == self.acted or (self.gate and self.tick != t):
            return
        if self.fish is None or common.ns_of(self.fish.data[0]) != t:
            return
        obstacle = self.task == "obstacle"
        if obstacle and (self.scan is None or (self.wait_scan and self.rel_ns(self.scan.header.stamp) != t)):
            return
        self.acted = t
        self._t_exact = float(self.fish.data[0])  # the model's t_k, exactly as the plant (and the CPG) hold it
        self.act(obstacle)

    def act(self, obstacle: bool):
        _, px, py, qz, qw, vx, vy, wz = self.odom
        x, y, psi = np.array([px]), np.array([py]), np.array([2.0 * math.atan2(qz, qw)])
        r = np.array([wz])
        ug = np.array([[vx, vy]])
        row = np.asarray(self.fish.data, float)[None, :]
        S, _ = wire.states_from_rows(row, None, self.direct)
        d, e = observation.target_geometry(x, y, psi, self.target)
        joints = np.ascontiguousarray(wire.joints_of(row)[:, :2])
        clear = np.full(1, np.inf)
        if obstacle:
            clear = observation.hull_clearance(x, y, psi, joints, *self.obst, self.model.P, self.half_width)
        if self.max_steps is not None:  # (the open-ended episode has no end)
            if observation.outcome_of(*observation.episode_end(self.task, self.steps, self.max_steps, d, clear, self.goal_radius,
                                           self.coll)):
                return  # the episode is over: the manager says so on episode/event
        lam_slot = observation.lambda_slot(self.direct, self.lam, self.cmd1, self.lam_max, self.servo_limit)
        obs = observation.base_observation(ug, r, psi, d, e, self.model.beat_frequency(S), self.model.beat_amplitude(S),
                                 S[:, layout.YDOT_LP], lam_slot, self.scales)
        if obstacle:
            beams = np.asarray(self.scan.ranges, float)[None, :]
            obs = np.concatenate([obs, observation.obstacle_features(beams, clear, self.sensor.offsets, self.sensor.max_range)],
                                 axis=1)
        a = np.asarray(self.pol.act(obs, {"heading_error": e, "r": r}), dtype=np.float64).reshape(1, -1)
        if not np.isfinite(a).all():
            self.get_logger().error(f"policy returned non-finite actions {a.tolist()}; holding the last command")
            self.count("nonfinite_actions")
            a = np.zeros_like(a)
        lam, kappa, cmd1, cmd2 = modulate(self.task, self.direct, a, self.lam, self.lam_max, self.dlam_max, self.k_f,
                                          self.servo_limit, bool(getattr(self.pol, "frequency", False)))
        self.lam, self.cmd1 = lam, cmd1
        self.steps += 1
        t = self.acted * 1e-9 if self._t_exact is None else self._t_exact
        if self.direct:
            self.cmd_pub.publish(common.timed_array(t, [cmd1[0], cmd2[0]], [("theta1_cmd,theta2_cmd (rad)", 2)],
                                                   serialized=True))
        else:
            self.mod_pub.publish(common.timed_array(t, [lam[0], kappa[0]], [("lambda,kappa", 2)], serialized=True))
        self.count("actions")
        self.maybe_publish_diagnostics(self.acted * 1e-9)


def main(args=None):
    raise SystemExit(common.run(PolicyNode, args))


if __name__ == "__main__":
    main()
