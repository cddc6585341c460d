"""``fish_dynamics``: the rigid body of the fish (eqs. 1-13), driven by the joints and the current.

Each control period k it takes the CPG's joint kinematics at the RK4 stages
(``/cpg/joint_kinematics``, stamp t_k) and the current at the half-step times
(``/current/forecast``, stamp t_k), integrates the body side of the model
(``FishModel.body_period``, the function the environments step through) and publishes the fish at
t_{k+1}: ``/odom`` (world pose, body-frame velocity over ground) and ``/fish/state``
(``[t, x, y, psi, u_r, v_r, r, path_length]``, psi unwrapped, velocities relative to the water).
"""

from __future__ import annotations

import math

import numpy as np
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from ..core import layout as L
from ..core.integrator import FLAGS_ALL
from ..core.sim import FishModel
from ..core.tasks import control_timing
from . import common as C

FISH_STATE_FIELDS = ["t", "x", "y", "psi", "u_r", "v_r", "r", "path_length"]


def state_array(t: float, S: np.ndarray) -> Float64MultiArray:
    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label="t,x,y,psi,u_r,v_r,r,path_length", size=8, stride=8)]
    m.data = [float(t), *(float(S[i]) for i in L.BODY_SIDE)]
    return m


def kinematics_of(msg: JointTrajectory, n_steps: int) -> np.ndarray | None:
    """JointTrajectory (4 points per physics step) -> K (n_steps, 4, 4), or None if malformed."""
    pts = msg.points
    if len(pts) != 4 * n_steps:
        return None
    K = np.empty((n_steps * 4, 4))
    for i, p in enumerate(pts):
        if len(p.positions) != 2 or len(p.velocities) != 2:
            return None
        K[i, 0], K[i, 1] = p.positions
        K[i, 2], K[i, 3] = p.velocities
    return K.reshape(n_steps, 4, 4)


def forecast_of(msg: MultiDOFJointTrajectory, n_steps: int) -> np.ndarray | None:
    pts = msg.points
    if len(pts) != 2 * n_steps + 1:
        return None
    F = np.empty((2 * n_steps + 1, 2))
    for i, p in enumerate(pts):
        if not p.velocities:
            return None
        F[i, 0], F[i, 1] = p.velocities[0].linear.x, p.velocities[0].linear.y
    return F


class FishDynamics(C.GraphNode):
    def __init__(self):
        super().__init__("fish_dynamics")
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
        self.odom_pub = self.create_publisher(Odometry, C.TOPIC_ODOM, C.QOS_DATA)
        self.state_pub = self.create_publisher(Float64MultiArray, C.TOPIC_FISH_STATE, C.QOS_DATA)
        self.create_subscription(JointTrajectory, C.TOPIC_KINEMATICS, self.on_kinematics, C.QOS_DATA)
        self.create_subscription(MultiDOFJointTrajectory, C.TOPIC_FORECAST, self.on_forecast, C.QOS_DATA)
        self.started = False

    # ------------------------------------------------------------------ episode
    def start_episode(self, ev):
        x0, y0, psi0 = (float(v) for v in ev["scenario"]["start"])
        self.S = self.model.initial_state(1, x0, y0, psi0)[0]
        self.t = 0.0
        self.k = 0
        self.K.clear()
        self.F.clear()
        self.started = False
        self.publish_if_ready()

    def end_episode(self, ev):
        self.k = -1

    def all_done(self, ev):
        self.done = True

    # ------------------------------------------------------------------- inputs
    def on_kinematics(self, msg: JointTrajectory):
        if self.k < 0:
            return
        K = kinematics_of(msg, self.n_sub)
        if K is None or not np.all(np.isfinite(K)):
            self.reject("kinematics", f"{C.TOPIC_KINEMATICS}: expected {4 * self.n_sub} finite points "
                        f"(2 positions, 2 velocities each), got {len(msg.points)}")
            return
        self.K[self.rel_ns(msg.header.stamp)] = K
        self.step_if_ready()

    def on_forecast(self, msg: MultiDOFJointTrajectory):
        if self.k < 0:
            return
        F = forecast_of(msg, self.n_sub)
        if F is None or not np.all(np.isfinite(F)):
            self.reject("forecast", f"{C.TOPIC_FORECAST}: expected {2 * self.n_sub + 1} finite points")
            return
        self.F[self.rel_ns(msg.header.stamp)] = F
        if not self.started:
            self.publish_if_ready()
        self.step_if_ready()

    # --------------------------------------------------------------------- step
    def publish_if_ready(self):
        """The episode's first state goes out once the current at t_0 is known."""
        key = C.ns_of(self.t)
        if self.k == 0 and not self.started and key in self.F:
            self.started = True
            self.publish_state(self.F[key][0])

    def step_if_ready(self):
        key = C.ns_of(self.t)
        if not self.started or key not in self.K or key not in self.F:
            return
        K, F = self.K.pop(key), self.F.pop(key)
        for d in (self.K, self.F):  # drop anything older than this period
            for old in [k for k in d if k < key]:
                del d[old]
        self.S, self.t = self.model.body_period(self.S, self.t, K, F, self.n_sub, self.flags)
        self.k += 1
        self.publish_state(F[-1])

    def publish_state(self, current_xy):
        S, t = self.S, self.t
        body = [S[i] for i in L.BODY_SIDE]
        if not (np.all(np.isfinite(body)) and math.hypot(S[L.U], S[L.V]) <= self.max_speed):
            # never publish NaN: the manager ends the episode as diverged when no state comes
            self.count("diverged")
            self.get_logger().error(f"state diverged at t = {t:.2f} s: {np.round(body, 3).tolist()}")
            self.k = -1
            self.report_diverged(t)
            return
        ug = self.model.ground_velocity_body(S[None, :], np.asarray(current_xy, float).reshape(1, 2))[0]
        o = Odometry()
        o.header.stamp = self.stamp(t)
        o.header.frame_id = C.WORLD_FRAME
        o.child_frame_id = C.BODY_FRAME
        o.pose.pose.position.x = float(S[L.X])
        o.pose.pose.position.y = float(S[L.Y])
        o.pose.pose.orientation.z = math.sin(0.5 * S[L.PSI])
        o.pose.pose.orientation.w = math.cos(0.5 * S[L.PSI])
        o.twist.twist.linear.x = float(ug[0])
        o.twist.twist.linear.y = float(ug[1])
        o.twist.twist.angular.z = float(S[L.R])
        self.odom_pub.publish(o)
        self.state_pub.publish(state_array(t, S))
        self.count("periods")
        self.maybe_publish_diagnostics(t)


def main(args=None):
    raise SystemExit(C.run(FishDynamics, args))


if __name__ == "__main__":
    main()
