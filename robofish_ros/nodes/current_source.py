"""``current_source``: the water current V_c(t) (paper Table 8), settable at run time.

Parameters ``kind`` (none | constant | gust | sine), ``speed`` (m/s), ``direction`` (rad, the way
the water flows, world frame), ``amplitude`` (gust A_g or sine relative amplitude), ``shift``
(gust phase shift, s), ``frequency`` (sine, Hz), ``phase`` (sine, rad). An episode start sets them
from the episode's scenario; ``ros2 param set /current_source speed 0.3`` changes them from the
next control period on.

The current does not depend on the fish, so this node works one period ahead, off the critical
path: on the episode's first tick it publishes the forecast of period 0, and on the fish's state
of t_k (``/fish/state``) the forecast of period k+1 — ``/current/forecast`` (Float64MultiArray, the
world current (vx, vy) at the 2n+1 half-step times of the period, its start time in the padding
element) and
``/current`` (TwistStamped, the current at the period's start).
"""

from __future__ import annotations

import math

from geometry_msgs.msg import TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from ..core import currents
from ..core import layout
from ..core.sim import FishModel
from ..core.tasks import control_timing
from . import common, wire

KINDS = ("none", "constant", "gust", "sine")
KIND_NAME = {layout.CURRENT_NONE: "none", layout.CURRENT_CONSTANT: "constant", layout.CURRENT_GUST: "gust", layout.CURRENT_SINE: "sine"}


def row_to_params(row) -> dict:
    """A core current row (layout.CUR_*) -> this node's parameter values."""
    kind = KIND_NAME[int(row[layout.CUR_KIND])]
    p = {"kind": kind, "speed": float(row[layout.CUR_SPEED]), "direction": float(row[layout.CUR_DIR])}
    if kind == "gust":
        p.update(amplitude=float(row[layout.CUR_A]), shift=float(row[layout.CUR_B]))
    elif kind == "sine":
        p.update(amplitude=float(row[layout.CUR_A]), frequency=float(row[layout.CUR_B]), phase=float(row[layout.CUR_C]))
    return p


def params_to_row(p: dict):
    kind = p["kind"]
    kw = {}
    if kind == "gust":
        kw = {"amplitude": p["amplitude"], "shift": p["shift"]}
    elif kind == "sine":
        kw = {"amplitude": p["amplitude"], "frequency": p["frequency"], "phase": p["phase"]}
    return currents.make(kind, p["speed"], p["direction"], **kw)


class CurrentSource(common.GraphNode):
    RANGES = {"speed": (0.0, 2.0), "direction": (-2 * math.pi, 2 * math.pi), "amplitude": (0.0, 5.0),
              "shift": (-30.0, 30.0), "frequency": (0.0, 10.0), "phase": (-2 * math.pi, 2 * math.pi)}

    def __init__(self, **options):
        super().__init__("current_source", **options)
        self.model = FishModel.from_config(self.cfg)
        self.n_sub = control_timing(self.cfg, self.model.dt)[0]
        self.p = {"kind": self.declare("kind", "none", f"current kind: one of {', '.join(KINDS)}")}
        doc = {"speed": "base speed U, m/s", "direction": "flow direction in the world frame, rad",
               "amplitude": "gust A_g or sine relative amplitude, 1", "shift": "gust phase shift s, s",
               "frequency": "sine frequency, Hz", "phase": "sine phase, rad"}
        defaults = {"speed": 0.0, "direction": 0.0, "amplitude": 1.0, "shift": 0.0, "frequency": 0.1, "phase": 0.0}
        for k, (lo, hi) in self.RANGES.items():
            self.p[k] = self.declare(k, defaults[k], doc[k], lo=lo, hi=hi)
        if self.p["kind"] not in KINDS:
            raise SystemExit(f"current_source: parameter kind must be one of {KINDS}, got {self.p['kind']!r}")
        self.add_on_set_parameters_callback(self.on_set)
        self.row = params_to_row(self.p)
        self.t_next = 0.0  # start of the period whose forecast goes out next
        self.t_pub = -1.0  # start of the period whose forecast went out last
        self.k_next = -1
        self.fc_pub = self.create_publisher(Float64MultiArray, common.TOPIC_FORECAST, common.QOS_DATA)
        self.cur_pub = self.create_publisher(TwistStamped, common.TOPIC_CURRENT, common.QOS_DATA)
        self.need(self.fc_pub, common.PLANT)
        self.need(self.cur_pub)
        self.need(self.create_subscription(Clock, common.TOPIC_TICK, self.on_tick, common.QOS_DATA), common.MANAGER)
        self.need(self.subscribe_array(common.TOPIC_FISH_STATE, self.on_state, common.QOS_DATA), common.PLANT)
        self.fc_dims = [("half-step sample (t_k, t_k + dt/2, ..., t_k+1)", 2 * self.n_sub + 1),
                        ("vx, vy (m/s, world)", 2)]

    def warm_up(self):
        for kind in KINDS:  # numba: compile or load the current kernels now
            self.model.current_period(params_to_row({**self.p, "kind": kind}), 0.0, self.n_sub)

    def on_set(self, params):
        new = dict(self.p)
        for prm in params:
            if prm.name in new:
                new[prm.name] = prm.value
        if new["kind"] not in KINDS:
            return SetParametersResult(successful=False, reason=f"kind must be one of {KINDS}")
        try:
            row = params_to_row(new)
        except (ValueError, TypeError) as e:
            return SetParametersResult(successful=False, reason=str(e))
        self.p, self.row = new, row
        return SetParametersResult(successful=True)

    def start_episode(self, ev):
        cur = row_to_params(ev["scenario"]["current"])
        self.set_parameters([Parameter(k, value=v) for k, v in cur.items()])
        self.t_next = 0.0
        self.t_pub = -1.0
        self.k_next = 0

    def end_episode(self, ev):
        self.k_next = -1

    def on_tick(self, msg: Clock):
        # the episode's first tick (the go) sends the forecast of period 0
        if self.k_next == 0 and self.rel_ns(msg.clock) == 0:
            self.publish_forecast()

    def on_state(self, msg: Float64MultiArray):
        # the fish at t_k: the forecast of period k+1 goes out (period k's went out a period earlier)
        if self.k_next > 0 and len(msg.data) and common.ns_of(msg.data[0]) == common.ns_of(self.t_pub):
            self.publish_forecast()

    def publish_forecast(self):
        t = self.t_pub = self.t_next
        F = self.model.current_period(self.row, t, self.n_sub)
        self.fc_pub.publish(common.timed_array(t, F.ravel(), self.fc_dims, serialized=True))
        # the water at t as CDR bytes (wire), as rclpy would send the TwistStamped
        self.cur_pub.publish(wire.twist_stamped_cdr(self.stamp_ns(t), common.WORLD_FRAME, *F[0]))
        self.t_next = self.model.period_end_time(t, self.n_sub)
        self.k_next += 1
        self.count("periods")
        self.maybe_publish_diagnostics(t)


def main(args=None):
    raise SystemExit(common.run(CurrentSource, args))


if __name__ == "__main__":
    main()
