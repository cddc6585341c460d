"""``cpg``: the joint controller. The lamprey CPG with its sensory neurons (eqs. 14-21, 29) commands
the joint angles theta_j = sat(delta_j y_j); for the TD3-without-CPG baseline it passes the direct
joint commands on, held over the period. The servos that follow these commands are the plant's
(``fish_dynamics``), as in ros2_control: controllers command, the hardware reports the joint state.

Per control period it takes ``/cpg/modulation`` ``[lambda, kappa]`` (or ``/joint_commands``
``[theta1, theta2]`` rad in servo mode), a timed array for the period starting at its t_k (a
command for another period, out of range or not finite is rejected and counted on /diagnostics),
integrates the controller side of the model (``FishModel.cpg_period``) and publishes
``/cpg/stage_commands``: the joint commands (c1, c2, c1', c2', c1'', c2'') at the four RK4 stages of
every physics step of the period from t_k and at its end, what the dynamics node integrates the
servos with (a Float64MultiArray (4n + 1) x 6 with t_k in its padding element); then ``/cpg/state``
(``[t, lambda, kappa, theta1_cmd, theta2_cmd, state[6:20]]``) at t_{k+1}.
"""

from __future__ import annotations

import numpy as np
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from ..core import layout
from ..core import params
from ..core.modulation import kappa_range
from ..core.sim import FishModel
from ..core.tasks import control_timing
from . import common
from . import wire





CPG_STATE_DIMS = [(",".join(wire.CPG_STATE_HEAD[1:]) + f",state[{layout.CPG_SIDE_START}:{layout.CPG_SIDE_END}] "
                   "(core.layout)", wire.CPG_STATE_LEN - 1)]
COMMANDS_DIMS_LABELS = ("row 4 j + s: physics step j, RK4 stage s (offsets 0, dt/2, dt/2, dt); last row: the period's end",
                        "c1 (rad), c2 (rad), c1' (rad/s), c2' (rad/s), c1'' (rad/s^2), c2'' (rad/s^2)")


def cpg_state_array(t: float, S: np.ndarray, INP: np.ndarray, serialized: bool = False) -> Float64MultiArray | bytes:
    """t, then [lambda, kappa, theta1_cmd, theta2_cmd, state[6:29]]: the CPG side at t and the inputs
    it integrated the period ending at t with (what bag-eval and the equivalence tests read); its CDR
    bytes when ``serialized`` (common.timed_array)."""
    return common.timed_array(t, wire.cpg_row(S, INP), CPG_STATE_DIMS, serialized)


class CPGNode(common.GraphNode):
    def __init__(self, **options):
        super().__init__("cpg", **options)
        self.model = FishModel.from_config(self.cfg)
        self.n_sub = control_timing(self.cfg, self.model.dt)[0]
        self.dt = self.model.dt
        self.lambda_limit = self.declare("lambda_limit", 10.0, "largest |lambda| accepted on /cpg/modulation",
                                         lo=0.0, hi=100.0)
        k_f = self.cfg.num("tasks.modulation.k_f")
        lo, hi = kappa_range(k_f)
        self.kappa_lo, self.kappa_hi = float(lo) - 1e-9, float(hi) + 1e-9
        self.servo_limit = float(self.model.P[params.P_SERVO_LIMIT])
        self.S = self.model.initial_state(1)[0]
        self.INP = self.model.inputs(1)[0]
        self.t = 0.0
        self.k = -1
        self.stage_pub = self.create_publisher(Float64MultiArray, common.TOPIC_STAGE_COMMANDS, common.QOS_DATA)
        self.state_pub = self.create_publisher(Float64MultiArray, common.TOPIC_CPG_STATE, common.QOS_DATA)
        self.need(self.stage_pub, common.PLANT)
        self.need(self.state_pub, common.MANAGER)
        # inputs: each from one node (need: matched from this end too)
        self.need(self.subscribe_array(common.TOPIC_MODULATION, self.on_modulation, common.QOS_DATA), "policy")
        self.need(self.subscribe_array(common.TOPIC_JOINT_COMMANDS, self.on_commands, common.QOS_DATA), "policy")
        self.need(self.create_subscription(Clock, common.TOPIC_TICK, self.on_tick, common.QOS_DATA), common.MANAGER)
        self.stage_dims = list(zip(COMMANDS_DIMS_LABELS, (4 * self.n_sub + 1, layout.CMD_DIM)))

    def warm_up(self):
        for mode in (layout.MODE_CPG, layout.MODE_DIRECT):
            inp = self.model.inputs(1, mode=mode)[0]
            self.model.cpg_period(self.S, inp, self.n_sub)

    @property
    def direct(self) -> bool:
        return bool(self.episode and self.episode.get("direct"))

    def start_episode(self, ev):
        self.S = self.model.initial_state(1)[0]
        self.INP = self.model.inputs(1, mode=layout.MODE_DIRECT if ev.get("direct") else layout.MODE_CPG)[0]
        self.t = 0.0
        self.k = 0

    def on_tick(self, msg: Clock):
        # the episode's first tick: every node has reset, the state of t_0 may go out
        if self.k == 0 and self.rel_ns(msg.clock) == 0:
            self.publish_state()

    def end_episode(self, ev):
        self.k = -1

    def on_modulation(self, msg: Float64MultiArray):
        if self.k < 0:
            return
        if self.direct:
            self.reject("modulation", f"{common.TOPIC_MODULATION} ignored: the CPG node is in servo mode this episode")
            return
        d = self.command_of(msg, common.TOPIC_MODULATION)
        if d is None:
            return
        if not common.finite(*d) or abs(d[0]) > self.lambda_limit or not self.kappa_lo <= d[1] <= self.kappa_hi:
            self.reject("modulation", f"{common.TOPIC_MODULATION}: need [lambda, kappa] finite with |lambda| <= "
                        f"{self.lambda_limit:g} and kappa in [{self.kappa_lo:.3f}, {self.kappa_hi:.3f}], got {d}")
            return
        if not self.for_this_period(msg, common.TOPIC_MODULATION):
            return
        self.INP[layout.IN_LAMBDA], self.INP[layout.IN_KAPPA] = d
        self.step()

    def command_of(self, msg: Float64MultiArray, topic: str):
        """The two values of a timed command, or None (rejected and counted) when malformed."""
        d = msg.data.tolist()  # Python floats (the warnings below show them)
        if msg.layout.data_offset != 1 or len(d) != 3:
            self.reject(topic.strip("/").replace("/", "_"), f"{topic}: need t + 2 values (data_offset 1), got "
                        f"{len(d)} values, data_offset {msg.layout.data_offset}")
            return None
        return d[1:]

    def for_this_period(self, msg: Float64MultiArray, topic: str) -> bool:
        """A command counts only for the period starting now: a stale one (or a duplicate) or one for
        the future is rejected and counted."""
        t = float(msg.data[0])
        if common.finite(t) and common.ns_of(t) == common.ns_of(self.t):
            return True
        kind = "stale" if common.finite(t) and t < self.t else "future"
        self.reject(f"{kind}_command", f"{topic}: command for t = {t!r} s while the CPG is at t = {self.t:.2f} s "
                    f"({kind}); ignored")
        return False

    def on_commands(self, msg: Float64MultiArray):
        if self.k < 0:
            return
        if not self.direct:
            self.reject("joint_commands", f"{common.TOPIC_JOINT_COMMANDS} ignored: the CPG node is in CPG mode this episode")
            return
        d = self.command_of(msg, common.TOPIC_JOINT_COMMANDS)
        if d is None:
            return
        lim = self.servo_limit + 1e-9
        if not common.finite(*d) or abs(d[0]) > lim or abs(d[1]) > lim:
            self.reject("joint_commands", f"{common.TOPIC_JOINT_COMMANDS}: need [theta1, theta2] finite within "
                        f"+-{self.servo_limit:.4f} rad, got {d}")
            return
        if not self.for_this_period(msg, common.TOPIC_JOINT_COMMANDS):
            return
        self.INP[layout.IN_CMD1], self.INP[layout.IN_CMD2] = d
        self.step()

    def step(self):
        t0 = self.t
        self.S, K = self.model.cpg_period(self.S, self.INP, self.n_sub)
        self.t = self.model.period_end_time(t0, self.n_sub)
        self.k += 1
        self.stage_pub.publish(common.timed_array(t0, K.ravel(), self.stage_dims, serialized=True))
        self.publish_state()

    def publish_state(self):
        self.state_pub.publish(cpg_state_array(self.t, self.S, self.INP, serialized=True))
        self.count("periods")
        self.maybe_publish_diagnostics(self.t)


def main(args=None):
    raise SystemExit(common.run(CPGNode, args))


if __name__ == "__main__":
    main()
