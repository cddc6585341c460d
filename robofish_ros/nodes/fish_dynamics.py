"""``fish_dynamics``: the plant. The joint servos (core/actuator.py), the rigid body of the fish
(eqs. 1-13) they drive through the water and its current, and the tail filters that read the servo
angles -- the hardware side of ros2_control: it takes joint commands and reports the joint state.

Each control period k it takes the controller's joint commands at the RK4 stages
(``/cpg/stage_commands``, of t_k) and the current at the half-step times
(``/current/forecast``, of t_k), integrates the plant side of the model
(``FishModel.body_period``, the function the environments step through) and publishes the fish at
t_{k+1}: ``/odom`` (world pose, body-frame velocity over ground), ``/joint_states`` (the servo angles
and speeds) and ``/fish/state`` (``wire.fish_row``: x, y, psi unwrapped, velocities relative to the
water, path length, the servo states, the tail filters and the energy integral, then the measured
joint state).
"""

from __future__ import annotations

import math

import numpy as np
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..core import layout
from ..core.integrator import FLAGS_ALL
from ..core.sim import FishModel
from ..core.tasks import control_timing
from . import common
from . import wire



FISH_STATE_DIMS = [("x,y,psi,u_r,v_r,r,path_length,servo[7],filters[6],energy (core.layout.BODY_SIDE),"
                    + ",".join(wire.FISH_JOINTS), wire.FISH_STATE_LEN - 1)]


def state_array(t: float, S: np.ndarray, joints, serialized: bool = False) -> Float64MultiArray | bytes:
    """/fish/state at t (wire.fish_row); its CDR bytes when ``serialized`` (common.timed_array)."""
    return common.timed_array(t, wire.fish_row(S, joints), FISH_STATE_DIMS, serialized)


def array_of(msg: Float64MultiArray, shape: tuple) -> tuple[float, np.ndarray] | None:
    """A timed array (common.timed_array) -> (t, values reshaped), or None if it has another shape."""
    d = np.asarray(msg.data, dtype=np.float64)
    if msg.layout.data_offset != 1 or d.size != 1 + math.prod(shape):
        return None
    return float(d[0]), d[1:].reshape(shape)


def received_array(node: common.GraphNode, msg: Float64MultiArray, shape: tuple, key: str, topic: str):
    """A timed array of the loop (``array_of``) that is finite and of ``shape``, or None after counting it as
    rejected (``rejected_KEY``) and saying what was expected."""
    got = array_of(msg, shape)
    if got is None or not np.isfinite(got[1]).all():
        node.reject(key, f"{topic}: expected t + {' x '.join(map(str, shape))} finite values, got {len(msg.data)} values")
        return None
    return got


class FishDynamics(common.GraphNode):
    def __init__(self, **options):
        super().__init__("fish_dynamics", **options)
        self.model = FishModel.from_config(self.cfg)
        self.n_sub = control_timing(self.cfg, self.model.dt)[0]
        self.flags = self.declare("physics_flags", FLAGS_ALL, "bit 0 damping, bit 1 tail forces, bit 2 current "
                                  "(7 = full model; others for invariant checks)", lo=0, hi=7, read_only=True)
        self.max_speed = self.declare("max_speed", 5.0, "a body speed above this (m/s) counts as diverged",
                                      lo=0.1, hi=100.0)
        self.S = self.model.initial_state(1)[0]
        self.t = 0.0
        self.k = -1  # period index of the state held; -1: no episode
        self.K: dict[int, np.ndarray] = {}
        self.F: dict[int, np.ndarray] = {}
        self.mode = layout.MODE_CPG
        self.joints = np.zeros(4)  # the servos' (theta1, theta2, theta1', theta2') at t
        self.odom_pub = self.create_publisher(Odometry, common.TOPIC_ODOM, common.QOS_DATA)
        self.joint_pub = self.create_publisher(JointState, common.TOPIC_JOINTS, common.QOS_DATA)
        self.state_pub = self.create_publisher(Float64MultiArray, common.TOPIC_FISH_STATE, common.QOS_DATA)
        self.need(self.odom_pub, "policy")
        self.need(self.joint_pub)  # (users, the recorder)
        self.need(self.state_pub, common.MANAGER, "range_sensor", "current_source", "policy")
        self.need(self.subscribe_array(common.TOPIC_STAGE_COMMANDS, self.on_stage_commands, common.QOS_DATA), "cpg")
        self.need(self.subscribe_array(common.TOPIC_FORECAST, self.on_forecast, common.QOS_DATA), "current_source")
        self.started = False

    def warm_up(self):
        s, K = self.model.cpg_period(self.S, self.model.inputs(1)[0], self.n_sub)
        F = self.model.current_period(np.zeros(layout.CURRENT_DIM), 0.0, self.n_sub)
        got = array_of(common.timed_array(0.0, K.ravel().tolist(), [("k", K.size)]), K.shape)
        for mode in (layout.MODE_CPG, layout.MODE_DIRECT):
            self.model.body_period(self.S, 0.0, got[1], F, self.n_sub, self.flags, mode)
            self.model.servo_state(self.S, K[-1], mode)
            self.model.joint_kinematics(self.S, self.model.inputs(1, mode=mode)[0])
        self.model.ground_velocity_body(self.S[None, :], F[-1:])

    # ------------------------------------------------------------------ episode
    def start_episode(self, ev):
        x0, y0, psi0 = (float(v) for v in ev["scenario"]["start"])
        self.S = self.model.initial_state(1, x0, y0, psi0)[0]
        self.mode = layout.MODE_DIRECT if ev.get("direct") else layout.MODE_CPG
        # the joints at t_0: the servos on the controller's first commands, from the episode's initial
        # state (the plant's copy of the controller side is that state's and never moves)
        self.joints = self.model.joint_kinematics(self.S, self.model.inputs(1, mode=self.mode)[0])
        self.t = 0.0
        self.k = 0
        self.K.clear()
        self.F.clear()
        self.started = False
        self.publish_if_ready()

    def end_episode(self, ev):
        self.k = -1

    def describe(self) -> str:
        return (f"{super().describe()}; period {self.k} at t = {self.t:.2f} s, first state sent {self.started}, "
                f"kinematics held for t_ns {sorted(self.K)}, forecasts held for t_ns {sorted(self.F)}")

    # ------------------------------------------------------------------- inputs
    def on_stage_commands(self, msg: Float64MultiArray):
        if self.k < 0:
            return
        got = received_array(self, msg, (4 * self.n_sub + 1, layout.CMD_DIM), "cpg_stage_commands",
                             common.TOPIC_STAGE_COMMANDS)
        if got is None:
            return
        self.K[common.ns_of(got[0])] = got[1]
        self.step_if_ready()

    def on_forecast(self, msg: Float64MultiArray):
        if self.k < 0:
            return
        got = received_array(self, msg, (2 * self.n_sub + 1, 2), "current_forecast", common.TOPIC_FORECAST)
        if got is None:
            return
        self.F[common.ns_of(got[0])] = got[1]
        if not self.started:
            self.publish_if_ready()
        self.step_if_ready()

    # --------------------------------------------------------------------- step
    def publish_if_ready(self):
        """The episode's first state goes out once the current at t_0 is known."""
        key = common.ns_of(self.t)
        if self.k == 0 and not self.started and key in self.F:
            self.started = True
            self.publish_state(self.F[key][0])

    def step_if_ready(self):
        key = common.ns_of(self.t)
        if not self.started or key not in self.K or key not in self.F:
            return
        K, F = self.K.pop(key), self.F.pop(key)
        for d in (self.K, self.F):  # drop anything older than this period
            for old in [k for k in d if k < key]:
                del d[old]
        self.S, self.t = self.model.body_period(self.S, self.t, K, F, self.n_sub, self.flags, self.mode)
        self.joints = self.model.servo_state(self.S, K[-1], self.mode)
        self.k += 1
        self.publish_state(F[-1])

    def publish_state(self, current_xy):
        S, t = self.S, self.t
        body = [S[i] for i in layout.BODY_SIDE]
        if not (np.isfinite(body).all() and math.hypot(S[layout.U], S[layout.V]) <= self.max_speed):
            # never publish NaN: the manager ends the episode as diverged when no state comes
            self.count("diverged")
            self.get_logger().error(f"state diverged at t = {t:.2f} s: {np.round(body, 3).tolist()}")
            self.k = -1
            self.report_diverged(t)
            return
        ug = self.model.ground_velocity_body(S[None, :], np.asarray(current_xy, float).reshape(1, 2))[0]
        # written as CDR bytes (wire): the messages common.odometry and a JointState would make, at a tenth of
        # rclpy's cost of converting them
        ns, body_frame, psi = self.stamp_ns(t), self.frame(common.BODY_FRAME), float(S[layout.PSI])
        self.odom_pub.publish(wire.odometry_cdr(ns, common.WORLD_FRAME, body_frame, float(S[layout.X]),
                                                float(S[layout.Y]), math.sin(0.5 * psi), math.cos(0.5 * psi),
                                                float(ug[0]), float(ug[1]), float(S[layout.R])))
        j = self.joints
        self.joint_pub.publish(wire.joint_state_cdr(ns, body_frame, common.JOINT_NAMES, (float(j[0]), float(j[1])),
                                                    (float(j[2]), float(j[3]))))
        self.state_pub.publish(state_array(t, S, self.joints, serialized=True))
        self.count("periods")
        self.maybe_publish_diagnostics(t)


def main(args=None):
    raise SystemExit(common.run(FishDynamics, args))


if __name__ == "__main__":
    main()
