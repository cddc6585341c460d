"""``range_sensor``: the 11-beam, 180 deg, 4 m range sensor (``core.sensor.RangeSensor``).

On every state of the simulated fish (``/fish/state``: a simulated sensor reads the simulator's
truth, not the odometry) it casts the beams against the episode's obstacles, adds noise from the
episode's seeded generator (one draw of 11 per period, the same stream the in-process task
draws) and publishes ``/scan`` (LaserScan in frame ``range_sensor``, mounted ``mount_forward``
ahead of the centre of mass; beam 0 starboard, angles counter-clockwise).
"""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64MultiArray

from ..core.scenarios import MAX_CIRCLES, MAX_RECTS
from ..core.sensor import RangeSensor
from ..core import layout as L
from . import common as C
from . import wire as W

SENSOR_FRAME = "range_sensor"


def obstacle_slots(scenario: dict):
    """Scenario JSON -> padded obstacle arrays (1, M, .) + masks, as the tasks hold them."""
    circles = np.zeros((1, MAX_CIRCLES, 3))
    rects = np.zeros((1, MAX_RECTS, 5))
    cm = np.zeros((1, MAX_CIRCLES), bool)
    rm = np.zeros((1, MAX_RECTS), bool)
    c = np.asarray(scenario.get("circles", []), float).reshape(-1, 3)
    r = np.asarray(scenario.get("rects", []), float).reshape(-1, 5)
    circles[0, :len(c)] = c
    cm[0, :len(c)] = True
    rects[0, :len(r)] = r
    rm[0, :len(r)] = True
    return circles, cm, rects, rm


class RangeSensorNode(C.GraphNode):
    def __init__(self):
        super().__init__("range_sensor")
        self.sensor = RangeSensor.from_config(self.cfg)
        self.noise = self.declare("noise", True, "add the sensor's seeded Gaussian noise (config sensor.yaml)")
        self.rng = np.random.default_rng(0)
        self.obst = obstacle_slots({})
        self.active = False
        self.pub = self.create_publisher(LaserScan, C.TOPIC_SCAN, C.QOS_DATA)
        self.need(self.pub, 1)  # policy
        self.create_subscription(Float64MultiArray, C.TOPIC_FISH_STATE, self.on_state, C.QOS_DATA)
        s = self.sensor
        self.scan = LaserScan(angle_min=float(-0.5 * s.fov), angle_max=float(0.5 * s.fov),
                              angle_increment=float(s.fov / (s.beams - 1)), range_min=0.0,
                              range_max=float(s.max_range))
        self.scan.header.frame_id = SENSOR_FRAME

    def start_episode(self, ev):
        self.rng = np.random.default_rng(int(ev.get("noise_seed", 0)))
        self.obst = obstacle_slots(ev["scenario"])
        self.active = True

    def end_episode(self, ev):
        self.active = False

    def all_done(self, ev):
        self.done = True

    def on_state(self, msg: Float64MultiArray):
        if not self.active:
            return
        d = msg.data
        if len(d) != W.FISH_STATE_LEN:
            self.reject("fish_state", f"{C.TOPIC_FISH_STATE}: expected {W.FISH_STATE_LEN} values, got {len(d)}")
            return
        t = float(d[0])
        x, y, psi = np.array([d[1 + L.X]]), np.array([d[1 + L.Y]]), np.array([d[1 + L.PSI]])
        noise = self.rng.standard_normal((1, self.sensor.beams)) if self.noise else None
        beams = self.sensor.read(x, y, psi, *self.obst, noise)[0]
        self.scan.header.stamp = self.stamp(t)
        self.scan.ranges = beams.astype(np.float32).tolist()
        self.pub.publish(self.scan)
        self.count("scans")
        self.maybe_publish_diagnostics(t)


def main(args=None):
    raise SystemExit(C.run(RangeSensorNode, args))


if __name__ == "__main__":
    main()
