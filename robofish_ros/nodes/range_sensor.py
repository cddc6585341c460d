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

from ..core.scenarios import obstacle_slots
from ..core.sensor import RangeSensor
from ..core import layout
from . import common
from . import wire

SENSOR_FRAME = "range_sensor"


class RangeSensorNode(common.GraphNode):
    def __init__(self, **options):
        super().__init__("range_sensor", **options)
        self.sensor = RangeSensor.from_config(self.cfg)
        self.noise = self.declare("noise", True, "add the sensor's seeded Gaussian noise (config sensor.yaml)")
        self.rng = np.random.default_rng(0)
        self.obst = obstacle_slots({})
        self.active = False
        self.pub = self.create_publisher(LaserScan, common.TOPIC_SCAN, common.QOS_DATA)
        self.need(self.pub, "policy")
        self.need(self.subscribe_array(common.TOPIC_FISH_STATE, self.on_state, common.QOS_DATA), common.PLANT)
        s = self.sensor
        self.scan = LaserScan(angle_min=float(-0.5 * s.fov), angle_max=float(0.5 * s.fov),
                              angle_increment=float(s.fov / (s.beams - 1)), range_min=0.0,
                              range_max=float(s.max_range))
        self.scan.header.frame_id = self.frame(SENSOR_FRAME)

    def warm_up(self):
        zero = np.zeros(1)  # numba: the ray caster, compiled or loaded now
        self.sensor.read(zero, zero, zero, *obstacle_slots({"circles": [[2.0, 0.0, 0.5]]}),
                         np.zeros((1, self.sensor.beams)))

    def start_episode(self, ev):
        self.rng = np.random.default_rng(int(ev.get("noise_seed", 0)))
        self.obst = obstacle_slots(ev["scenario"])
        self.active = True

    def end_episode(self, ev):
        self.active = False

    def on_state(self, msg: Float64MultiArray):
        if not self.active:
            return
        d = msg.data
        if len(d) != wire.FISH_STATE_LEN:
            self.reject("fish_state", f"{common.TOPIC_FISH_STATE}: expected {wire.FISH_STATE_LEN} values, got {len(d)}")
            return
        t = float(d[0])
        x, y, psi = np.array([d[1 + layout.X]]), np.array([d[1 + layout.Y]]), np.array([d[1 + layout.PSI]])
        noise = self.rng.standard_normal((1, self.sensor.beams)) if self.noise else None
        beams = self.sensor.read(x, y, psi, *self.obst, noise)[0]
        sc = self.scan  # its constant fields; the message written as CDR bytes (wire), as rclpy would send it
        self.pub.publish(wire.laser_scan_cdr(self.stamp_ns(t), sc.header.frame_id, sc.angle_min,
                                             sc.angle_max, sc.angle_increment, sc.range_min, sc.range_max, beams))
        self.count("scans")
        self.maybe_publish_diagnostics(t)


def main(args=None):
    raise SystemExit(common.run(RangeSensorNode, args))


if __name__ == "__main__":
    main()
