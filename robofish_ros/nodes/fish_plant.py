"""``fish_plant``: a fish the graph does not simulate, for ``robofish bench plant`` (docs/hardware.md).

It stands where a real fish stands: behind the plant interface's topics only, free-running in real
time. It is this project's own model (the torque-limited servos and the body, ``FishModel.body_period``,
in the current of the episode's scenario) driven as a real position servo is driven: each joint takes
the latest position command it received (``forward_position_controller/commands``, held between
commands, clipped to the joint's stop) through its position loop, with no rates fed forward. It
publishes its pose (geometry_msgs/PoseStamped on ``pose``, ``pose_rate`` Hz, as motion capture does)
and its ``joint_states`` (``joint_rate`` Hz), stamped with the system clock at the instant measured.

Between the two, the link a lab has: each message in either direction is delayed by ``latency`` plus
a uniform jitter in [-``jitter``, ``jitter``] s (in order, as a serial bus or one socket delivers), and
lost with probability ``loss``; ``blackout`` s of motion capture from ``blackout_at`` s into the first
episode (no pose at all). An episode start (``episode/event``) puts the fish at the scenario's start with
its tail straight, as a person placing the fish would; a real fish starts where it is.
"""

from __future__ import annotations

import heapq
import json
import math
import random
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from ..core import currents, layout, params
from ..core.integrator import FLAGS_ALL
from ..core.sim import FishModel
from . import common


class FishPlant(common.GraphNode):
    stepping = False  # hears episode starts (to place the fish), acknowledges nothing: the graph does not wait for it

    def __init__(self, **options):
        super().__init__("fish_plant", **options)
        self.model = FishModel.from_config(self.cfg)
        self.pose_rate = self.declare("pose_rate", 100.0, "poses per second (motion capture)", lo=1.0, hi=1000.0,
                                      read_only=True)
        self.joint_rate = self.declare("joint_rate", 100.0, "joint states per second", lo=1.0, hi=1000.0,
                                       read_only=True)
        self.latency = self.declare("latency", 0.0, "s, one way, each direction", lo=0.0, hi=2.0, read_only=True)
        self.jitter = self.declare("jitter", 0.0, "s: each message's delay is latency + U(-jitter, jitter)",
                                   lo=0.0, hi=2.0, read_only=True)
        self.loss = self.declare("loss", 0.0, "probability that a message is lost, each direction", lo=0.0, hi=1.0,
                                 read_only=True)
        self.blackout = self.declare("blackout", 0.0, "s without any pose (motion capture lost the fish)", lo=0.0,
                                     hi=60.0, read_only=True)
        self.blackout_at = self.declare("blackout_at", 5.0, "s into the first episode the blackout starts", lo=0.0,
                                        hi=600.0, read_only=True)
        self.rng = random.Random(self.declare("link_seed", 0, "seed of the link's delays and losses", lo=0,
                                              hi=2**31 - 1, read_only=True))
        self.limit = self.model.P[params.P_JOINT_LIMIT]
        self.pose_pub = self.create_publisher(PoseStamped, common.TOPIC_POSE, common.QOS_INPUT)
        self.joint_pub = self.create_publisher(JointState, common.TOPIC_JOINTS, common.QOS_INPUT)
        self.create_subscription(Float64MultiArray, common.TOPIC_POSITION_COMMANDS, self.on_command, common.QOS_INPUT)
        self.queue: list = []  # (release time, sequence, action): the link, both ways
        self.seq = 0
        self.last_release = {"in": 0.0, "out": 0.0}
        self.place(0.0, 0.0, 0.0, currents.make("none", 0.0, 0.0))
        self.first_start: float | None = None
        self.counters.update(commands=0, lost=0, poses=0)

    def join_graph(self) -> None:
        self.create_subscription(String, common.TOPIC_EVENT, self.on_event, common.QOS_EVENTS)
        self.joined = True

    def place(self, x, y, psi, current_row):
        self.S = self.model.initial_state(1, x, y, psi)[0]
        self.cp = np.asarray(current_row, dtype=np.float64)
        self.t = 0.0
        self.wall0 = time.monotonic()
        self.epoch0 = time.time()
        self.cmd = (0.0, 0.0)
        self.next_pose = self.next_joint = self.wall0

    def warm_up(self):
        K = np.zeros((5, layout.CMD_DIM))
        self.model.body_period(self.S.copy(), 0.0, K, self.model.current_period(self.cp, 0.0, 1), 1, FLAGS_ALL,
                               layout.MODE_DIRECT)

    def on_event(self, msg: String):
        try:
            ev = json.loads(msg.data)
        except ValueError:
            return
        if not isinstance(ev, dict) or ev.get("event") != "start":
            return
        sc = ev["scenario"]
        self.place(*(float(v) for v in sc["start"]), sc["current"])
        if self.first_start is None:
            self.first_start = time.monotonic()
        self.get_logger().info(f"episode {ev.get('episode')}: fish placed at {sc['start']}")

    # ------------------------------------------------------------------ the link
    def _delay(self, way: str, action) -> None:
        if self.loss > 0.0 and self.rng.random() < self.loss:
            self.count("lost")
            return
        now = time.monotonic()
        d = self.latency + (self.rng.uniform(-self.jitter, self.jitter) if self.jitter > 0.0 else 0.0)
        release = max(now + max(d, 0.0), self.last_release[way])  # in order
        self.last_release[way] = release
        self.seq += 1
        heapq.heappush(self.queue, (release, self.seq, action))

    def on_command(self, msg: Float64MultiArray):
        if len(msg.data) != 2 or not common.finite(*msg.data):
            self.reject("commands", f"{common.TOPIC_POSITION_COMMANDS}: expected 2 finite joint angles (rad), got "
                        f"{list(msg.data)[:4]}")
            return
        c = tuple(min(max(float(v), -self.limit), self.limit) for v in msg.data)
        self._delay("in", lambda: self._apply(c))

    def _apply(self, c):
        self.cmd = c
        self.count("commands")

    # ------------------------------------------------------------------ physics
    def step(self, now: float) -> None:
        """Integrate up to the wall clock, one physics step at a time, the commands held."""
        K = np.zeros((5, layout.CMD_DIM))
        K[:, 0], K[:, 1] = self.cmd
        while self.wall0 + self.t + self.model.dt <= now:
            F = self.model.current_period(self.cp, self.t, 1)
            self.S, self.t = self.model.body_period(self.S, self.t, K, F, 1, FLAGS_ALL, layout.MODE_DIRECT)
            if not np.all(np.isfinite(self.S)):
                self.get_logger().error("the plant's state diverged; fish placed back at the origin")
                self.place(0.0, 0.0, 0.0, self.cp)
                return

    def blacked_out(self, now: float) -> bool:
        if self.first_start is None or self.blackout <= 0.0:
            return False
        s = now - self.first_start - self.blackout_at
        return 0.0 <= s < self.blackout

    def measure(self, now: float) -> None:
        stamp = common.time_of_ns(int((self.epoch0 + self.t) * 1e9))
        if now >= self.next_pose:
            self.next_pose = max(self.next_pose + 1.0 / self.pose_rate, now)
            if not self.blacked_out(now):
                m = PoseStamped()
                m.header.stamp, m.header.frame_id = stamp, common.WORLD_FRAME
                m.pose.position.x, m.pose.position.y = float(self.S[layout.X]), float(self.S[layout.Y])
                m.pose.orientation.z = math.sin(0.5 * self.S[layout.PSI])
                m.pose.orientation.w = math.cos(0.5 * self.S[layout.PSI])
                self.count("poses")
                self._delay("out", lambda m=m: self.pose_pub.publish(m))
        if now >= self.next_joint:
            self.next_joint = max(self.next_joint + 1.0 / self.joint_rate, now)
            js = JointState(name=list(common.JOINT_NAMES),
                            position=[float(self.S[layout.SERVO1]), float(self.S[layout.SERVO2])],
                            velocity=[float(self.S[layout.SERVO_RATE1]), float(self.S[layout.SERVO_RATE2])])
            js.header.stamp, js.header.frame_id = stamp, common.BODY_FRAME
            self._delay("out", lambda js=js: self.joint_pub.publish(js))

    def poll(self) -> float | None:
        now = time.monotonic()
        self.step(now)
        self.measure(now)
        while self.queue and self.queue[0][0] <= now:
            heapq.heappop(self.queue)[2]()
        nxt = min(self.next_pose, self.next_joint, self.wall0 + self.t + self.model.dt,
                  self.queue[0][0] if self.queue else math.inf)
        return max(0.0, min(nxt - time.monotonic(), 0.01))


def main(args=None):
    raise SystemExit(common.run(FishPlant, args))


if __name__ == "__main__":
    main()
