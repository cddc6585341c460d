"""``plant_interface``: the hardware side of the graph for a fish it does not simulate (plant in the
loop, ``run_stack.py --plant external``; docs/hardware.md). It takes ``fish_dynamics``' place: toward
the controllers it publishes what that node publishes (``odom``, ``fish/state``), from measurements;
toward the fish it speaks ros2_control's language.

* **Commands out**: the joints' position commands (rad) on ``forward_position_controller/commands``
  (std_msgs/Float64MultiArray, one value per joint, as forward_command_controller takes them) at
  ``command_rate`` Hz on the wall clock, sampled from the CPG's commands of the running period
  (``cpg/stage_commands``: the CPG knows a period's commands a period ahead), ``command_lead`` s early.
* **State in**: the pose (geometry_msgs/PoseStamped on ``pose``, as a motion-capture driver publishes
  it) and the measured ``joint_states`` (position and velocity of joint1, joint2).
* **State estimation** (core/estimator.py): the body velocities from the poses, relative to the
  water by the current source's forecast; the tail filters f_hat, A_hat, y_dot_tail from the
  measured joints.
* **Pacing**: the fish lives in wall-clock time, so this node paces the loop: the state of t_{k+1}
  goes out at t_{k+1} after the episode's first state, once period k's commands are in hand.
* **Watchdog**: a pose or joint state older than ``watchdog_timeout`` s puts the tail in its neutral
  (every joint at 0 rad), says so on the console and on /diagnostics (``watchdog_trips``,
  ``watchdog_tripped``); the commands resume when fresh measurements come back. The episode's clock
  keeps running through a blackout.
"""

from __future__ import annotations

import math
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..core import layout
from ..core.estimator import PoseEstimator, tail_filters_update
from ..core.sim import FishModel
from ..core.tasks import control_timing
from . import common, wire
from .fish_dynamics import received_array, state_array

NEUTRAL = (0.0, 0.0)  # rad: the tail straight, where a servo holds it with the least torque


# the real fish's side of its links (its position controller, its pose and joint drivers): no node of the
# graph, so a link to it is counted, not named (common.GraphNode.need)
FISH = "fish"


class PlantInterface(common.GraphNode):
    hardware_id = "robofish_external_fish"  # a fish outside the graph, not the simulator
    def __init__(self, **options):
        super().__init__("plant_interface", **options)
        self.model = FishModel.from_config(self.cfg)
        self.n_sub, self.period, _ = control_timing(self.cfg, self.model.dt)
        self.rate = self.declare("command_rate", 50.0, "joint position commands per second on the wall clock (a "
                                 "servo bus runs at 50-100 Hz)", lo=5.0, hi=1000.0, read_only=True)
        self.lead = self.declare("command_lead", 0.0, "s: each command is sent this early (the CPG's commands of a "
                                 "period are known when it starts: a link's latency can be made up)", lo=0.0,
                                 hi=self.period, read_only=True)
        self.timeout = self.declare("watchdog_timeout", 3 * self.period, "s: a pose or joint state older than this "
                                    "puts the tail in its neutral until fresh ones come", lo=0.02, hi=10.0)
        self.window = self.declare("estimator_window", 0.15, "s of poses the velocity estimate fits a line through",
                                   lo=0.02, hi=2.0, read_only=True)
        self.max_speed = self.declare("max_speed", 5.0, "a body speed above this (m/s) counts as diverged",
                                      lo=0.1, hi=100.0)
        self.pose = PoseEstimator(self.window, jump_speed=2.0 * self.max_speed)
        self.cmd_pub = self.create_publisher(Float64MultiArray, common.TOPIC_POSITION_COMMANDS, common.QOS_INPUT)
        self.odom_pub = self.create_publisher(Odometry, common.TOPIC_ODOM, common.QOS_DATA)
        self.state_pub = self.create_publisher(Float64MultiArray, common.TOPIC_FISH_STATE, common.QOS_DATA)
        self.need(self.cmd_pub, FISH)
        self.need(self.odom_pub, "policy")
        self.need(self.state_pub, common.MANAGER, "range_sensor", "current_source", "policy")
        self.need(self.create_subscription(PoseStamped, common.TOPIC_POSE, self.on_pose, common.QOS_SENSOR), FISH)
        self.need(self.create_subscription(JointState, common.TOPIC_JOINTS, self.on_joints, common.QOS_SENSOR), FISH)
        self.need(self.subscribe_array(common.TOPIC_STAGE_COMMANDS, self.on_stage_commands, common.QOS_DATA), "cpg")
        self.need(self.subscribe_array(common.TOPIC_FORECAST, self.on_forecast, common.QOS_DATA), "current_source")
        self.dims = [MultiArrayDimension(label=",".join(common.JOINT_NAMES) + " (rad)", size=2, stride=2)]
        self.k, self.t = -1, 0.0
        self.got_forecast = False
        self.measured_from = -math.inf
        self.pose_rx = self.joint_rx = -math.inf  # monotonic receipt time of the newest measurement
        self.joints = np.zeros(4)
        self.joint_t: float | None = None
        self.tripped = False
        self.trip_since = 0.0
        self.counters["watchdog_trips"] = 0
        self.counters["watchdog_tripped"] = 0

    def warm_up(self):
        s = self.model.initial_state(1)[0]
        tail_filters_update(s, 0.1, -0.1, 0.5, 0.5, 0.01, self.model.P)
        self.model.ground_velocity_body(s[None, :], np.zeros((1, 2)))

    # ------------------------------------------------------------------ episode
    def start_episode(self, ev):
        self.S = self.model.initial_state(1, *(float(v) for v in ev["scenario"]["start"]))[0]
        self.t, self.k = 0.0, 0
        self.t_next = self.model.period_end_time(0.0, self.n_sub)  # the time of the next state to send
        self.wall0: float | None = None
        self.periods: list[tuple[float, float, np.ndarray]] = []  # (t_k, t_k+1, K) in hand
        self.current = np.zeros(2)
        self.got_forecast = False
        self.last_cmd = NEUTRAL
        self.next_cmd = 0.0
        self.pose_rx = self.joint_rx = -math.inf  # only measurements of this episode count
        # the fish's stamps are its system clock's (a motion-capture driver's, synchronised by PTP or chrony
        # with this machine's): what was measured before this start is of the last episode
        self.measured_from = time.time()
        self.pose.clear()
        self.joint_t = None

    def end_episode(self, ev):
        self.k = -1
        # between episodes the tail rests straight (the fish holds its last command otherwise)
        self.cmd_pub.publish(Float64MultiArray(data=[float(v) for v in NEUTRAL]))

    def describe(self) -> str:
        return (f"{super().describe()}; period {self.k} at t = {self.t:.2f} s, watchdog "
                f"{'tripped' if self.tripped else 'ok'}, pose {self.age(self.pose_rx):.2f} s old")

    # ------------------------------------------------------------------- inputs
    def on_pose(self, msg: PoseStamped):
        q, p = msg.pose.orientation, msg.pose.position
        if msg.header.frame_id not in common.GOAL_FRAMES or not common.finite(p.x, p.y, q.z, q.w):
            self.reject("pose", f"{common.TOPIC_POSE}: a pose in frame {msg.header.frame_id!r} (the world's is "
                        f"{common.WORLD_FRAME!r}) or not finite: ignored")
            return
        t = common.stamp_ns(msg.header.stamp) * 1e-9
        if t < self.measured_from:  # measured before this episode started (still in flight when the fish was placed)
            self.count("poses_before_start")
            return
        psi = 2.0 * math.atan2(q.z, q.w)  # yaw of a pose in the plane
        if self.pose.add(t, p.x, p.y, psi):
            self.pose_rx = time.monotonic()
        else:
            self.count("stale_poses")  # no newer than the last one (a reordering link)

    def on_joints(self, msg: JointState):
        try:
            idx = [list(msg.name).index(n) for n in common.JOINT_NAMES]
            th = [float(msg.position[i]) for i in idx]
            w = [float(msg.velocity[i]) for i in idx] if len(msg.velocity) else [0.0, 0.0]
        except (ValueError, IndexError):
            self.reject("joint_states", f"{common.TOPIC_JOINTS}: expected the positions (and velocities) of "
                        f"{', '.join(common.JOINT_NAMES)}, got names {list(msg.name)}")
            return
        if not common.finite(*th, *w):
            self.reject("joint_states", f"{common.TOPIC_JOINTS}: non-finite joint state")
            return
        t = common.stamp_ns(msg.header.stamp) * 1e-9
        if t < self.measured_from:
            return
        if self.joint_t is not None and not t > self.joint_t:
            self.count("stale_joint_states")
            return
        if self.k >= 0 and self.joint_t is not None:  # the filters advance over the last sample's interval, held
            j = self.joints
            tail_filters_update(self.S, j[0], j[1], j[2], j[3], min(t - self.joint_t, self.timeout), self.model.P)
        self.joint_t = t
        self.joints = np.array([*th, *w])
        self.joint_rx = time.monotonic()

    def on_stage_commands(self, msg: Float64MultiArray):
        if self.k < 0:
            return
        got = received_array(self, msg, (4 * self.n_sub + 1, layout.CMD_DIM), "cpg_stage_commands",
                             common.TOPIC_STAGE_COMMANDS)
        if got is None:
            return
        t0 = got[0]
        self.periods = [p for p in self.periods if p[1] > t0 - self.period] + [
            (t0, self.model.period_end_time(t0, self.n_sub), got[1])]

    def on_forecast(self, msg: Float64MultiArray):
        if self.k < 0:
            return
        got = received_array(self, msg, (2 * self.n_sub + 1, 2), "current_forecast", common.TOPIC_FORECAST)
        if got is None:
            return
        self.current = got[1][0]
        self.got_forecast = True

    # ------------------------------------------------------------ the wall clock
    def age(self, rx: float) -> float:
        return time.monotonic() - rx

    def poll(self) -> float | None:
        wait = super().poll()
        if self.k < 0:
            return wait
        now = time.monotonic()
        if self.wall0 is None:  # the first state goes out once the go came (the forecast of t_0) and the fish spoke
            # three poses in a row without a jump: none still in flight from before the fish was placed
            if self.got_forecast and len(self.pose.samples) >= 3 and self.joint_t is not None:
                self.wall0 = now
                self.next_cmd = now
                self.publish_state()
            return 0.002
        self.watchdog(now)
        if now >= self.next_cmd:
            self.send_command(now)
            self.next_cmd += 1.0 / self.rate
            if self.next_cmd < now:  # a descheduled process: no burst of stale commands
                self.next_cmd = now + 1.0 / self.rate
        due = self.wall0 + self.t_next
        if now >= due and any(common.ns_of(p[0]) == common.ns_of(self.t) for p in self.periods):
            if now > due + self.period:
                self.count("late_states")
            self.t, self.k = self.t_next, self.k + 1
            self.t_next = self.model.period_end_time(self.t, self.n_sub)
            self.publish_state()
        nxt = min(self.next_cmd, due) - time.monotonic()
        return max(0.0, min(nxt, 0.01)) if wait is None else min(wait, max(0.0, nxt))

    def watchdog(self, now: float) -> None:
        age = max(now - self.pose_rx, now - self.joint_rx)
        if not self.tripped and age > self.timeout:
            self.tripped, self.trip_since = True, now
            self.count("watchdog_trips")
            self.counters["watchdog_tripped"] = 1
            self.get_logger().warning(f"watchdog: no fresh pose or joint state for {age:.2f} s (limit "
                                      f"{self.timeout:g} s): tail to neutral until they come back")
            self._next_diag_ns = 0
            self.maybe_publish_diagnostics(self.t)
        elif self.tripped and age <= self.timeout:
            self.tripped = False
            self.counters["watchdog_tripped"] = 0
            self.get_logger().info(f"watchdog: measurements back after {now - self.trip_since:.2f} s: commands resume")
            self._next_diag_ns = 0
            self.maybe_publish_diagnostics(self.t)

    def send_command(self, now: float) -> None:
        cmd = NEUTRAL if self.tripped else wire.command_at(self.periods, now - self.wall0 + self.lead, self.model.dt,
                                                        self.n_sub, self.last_cmd)
        if not self.tripped:
            self.last_cmd = cmd
        self.cmd_pub.publish(Float64MultiArray(data=[float(cmd[0]), float(cmd[1])]))
        self.count("commands")

    # ------------------------------------------------------------------ outputs
    def publish_state(self):
        t, S = self.t, self.S
        _, x, y, psi = self.pose.last
        u, v, r = self.pose.velocity()
        S[layout.X], S[layout.Y], S[layout.PSI], S[layout.R], S[layout.PATH] = x, y, psi, r, self.pose.path
        c, s = math.cos(psi), math.sin(psi)
        cx, cy = (float(self.current[0]), float(self.current[1]))
        # velocity relative to the water: over ground minus the current seen in the body frame
        S[layout.U], S[layout.V] = u - (c * cx + s * cy), v - (-s * cx + c * cy)
        if not (np.isfinite(S).all() and math.hypot(u, v) <= self.max_speed):
            self.count("diverged")
            self.get_logger().error(f"estimated state out of bounds at t = {t:.2f} s: speed {math.hypot(u, v):.2f} m/s")
            self.k = -1
            self.report_diverged(t)
            return
        self.odom_pub.publish(common.odometry(self.stamp(t), self.frame(common.BODY_FRAME), x, y, psi, (u, v), r))
        self.state_pub.publish(state_array(t, S, self.joints, serialized=True))
        self.count("periods")
        self.counters["pose_age_ms"] = int(1000 * self.age(self.pose_rx))
        self.maybe_publish_diagnostics(t)


def main(args=None):
    raise SystemExit(common.run(PlantInterface, args))


if __name__ == "__main__":
    main()
