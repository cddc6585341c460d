"""``recorder``: every topic of the graph, serialized CDR, into a rosbag2 bag (MCAP default).

    recorder --ros-args -p bag:=runs/bag1 [-p storage:=sqlite3] [-p topics:="[/odom, /scan]"]
             [-p exclude:='/rosout|/parameter_events'] [-p tf_from:=odom] [-p regex:='^/fish1/'] [-p use_sim_time:=true]

Like ``ros2 bag record``: topics are discovered through the graph API every ``discovery_period``
seconds (wall time) and subscribed raw (no deserialization) with a QoS that matches what the
publishers offer (reliable unless one offers best effort, transient local when all offer it, so
latched messages are recorded); the offered profiles go into the bag's metadata. The log time of a
message is the node's clock at reception (``use_sim_time``: /clock time, like ``--use-sim-time``;
messages that arrive before the first /clock are held and stamped with the first clock time).
``/tf`` is derived from ``tf_from`` (nav_msgs/Odometry) so Foxglove can place the fish.

For a supervisor: the latched std_msgs/String ``/recorder/status`` (JSON: state, bag, storage,
topics, counts; republished when the topic set changes and every 2 s) and the log line
``recording N topics: ...``. SIGINT/SIGTERM close the bag (finalised, readable) and exit 0; a bag
folder that exists and is not empty is refused (exit 2). A SIGKILL leaves a bag that
``python -m robofish_ros.bag recover BAG`` completes (see docs/bags.md).
"""

from __future__ import annotations

import json
import re
import struct
import sys
import time
from functools import partial
from pathlib import Path

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from robofish_ros.bag import BagError, BagWriter
from robofish_ros.bag.tf import TF_TOPIC, tf_from_odometry, write_tf_from_odometry

from .links import MANAGER
from .topic_discovery import TopicDiscovery, hidden, matching_qos, message_class

__all__ = ["Recorder", "hidden", "message_class", "subscription_qos"]  # the last three: topic_discovery's

STATUS_TOPIC = "~/status"
QOS_STATUS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
SUBSCRIPTION_DEPTH = 1000  # reader history: absorbs a descheduled recorder (the publisher's depth still bounds it)
STATUS_PERIOD_S = 2.0
PENDING_MAX = 10_000  # messages held while use_sim_time waits for the first /clock


def subscription_qos(offered) -> QoSProfile:
    """rosbag2's adaptation to the offers: reliable only if every publisher is, likewise transient local."""
    return matching_qos(offered, SUBSCRIPTION_DEPTH)


def default_bag_name() -> str:
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


class Recorder(Node):
    def __init__(self, **options):
        super().__init__("recorder", **options)
        self.done = False
        self.exit_code = 0
        self.writer: BagWriter | None = None

        prm = self._declare_parameters()
        bag, storage, topics, exclude = prm["bag"], prm["storage"], prm["topics"], prm["exclude"]
        tf_from, regex, flush, period, late = prm["tf_from"], prm["regex"], prm["flush"], prm["period"], prm["late"]
        self.input_grace = prm["input_grace"]
        self.late_inputs = {t.strip().strip("/") for t in late.split(",") if t.strip()}
        self.topics = {self._absolute(t) for t in topics if t}
        self.tf_from = {self._absolute(t.strip()) for t in tf_from.split(",") if t.strip()}
        patterns = {}
        for key, text in (("exclude", exclude), ("regex", regex)):
            try:
                patterns[key] = re.compile(text) if text else None
            except re.error as e:
                self._fail(f"{key}: {text!r} is not a regular expression ({e})")
                return
        self.exclude, self.include = patterns["exclude"], patterns["regex"]
        if storage not in ("mcap", "sqlite3"):
            self._fail(f"storage {storage!r}: expected mcap or sqlite3")
            return
        path = Path(bag or default_bag_name()).absolute()
        try:
            self.writer = BagWriter(path, storage, flush_interval=flush)
        except (BagError, OSError) as e:
            self._fail(f"bag: {e}")
            return
        self.bag_path = path
        self.storage = storage
        self._late_since: dict[str, float] = {}
        self._episode_started = False
        self._discovery = TopicDiscovery(self, self._wanted)
        self._subs = self._discovery.subscriptions
        self._tf_errors = 0
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._pending: list[tuple[str, bytes]] = []
        self._dropped = 0
        if self.tf_from:  # rosbags compiles its (de)serializers on first use (~0.2 s): not in the first callback
            from rclpy.serialization import serialize_message

            tf_from_odometry(serialize_message(message_class("nav_msgs/msg/Odometry")()))
        self._status_pub = self.create_publisher(String, STATUS_TOPIC, QOS_STATUS)
        self._status_name = self.resolve_topic_name(STATUS_TOPIC)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(period, self._discover, clock=steady)
        self.create_timer(STATUS_PERIOD_S, self._publish_status, clock=steady)
        self.get_logger().info(f"recording into {path} ({storage}); topics: "
                               f"{', '.join(sorted(self.topics)) or 'all'}"
                               + (f", excluding /{exclude}/" if exclude else "")
                               + (f"; /tf from {', '.join(sorted(self.tf_from))}" if self.tf_from else ""))
        self._publish_status()
        self._discover()

    def _declare_parameters(self) -> dict:
        """Every parameter, declared with its descriptor (all read-only: they hold for the whole bag)."""
        def desc(text, **kw):
            return ParameterDescriptor(description=text, **kw)

        def seconds(name, default, lo, hi, text):  # a wall-clock duration in [lo, hi] s
            return self.declare_parameter(name, default, desc(text, read_only=True, floating_point_range=[
                FloatingPointRange(from_value=lo, to_value=hi)])).value

        bag = self.declare_parameter(
            "bag", "", desc("output bag folder; refused if it exists and is not empty "
                            "('' = rosbag2_YYYY_MM_DD-HH_MM_SS here)", read_only=True)).value
        storage = self.declare_parameter(
            "storage", "mcap", desc("storage plugin", additional_constraints="mcap or sqlite3",
                                    read_only=True)).value
        topics = self.declare_parameter(
            "topics", Parameter.Type.STRING_ARRAY,
            desc("topics to record (exact names); empty = every topic", read_only=True)).value or []
        exclude = self.declare_parameter(
            "exclude", "", desc("regular expression (re.search) of topics not to record; '' = none",
                                read_only=True)).value
        tf_from = self.declare_parameter(
            "tf_from", "odom", desc("nav_msgs/Odometry topic(s), comma-separated, to derive /tf (odometry frame -> "
                                    "child frame) from; relative names resolve in this node's namespace; '' = off",
                                    read_only=True)).value
        regex = self.declare_parameter(
            "regex", "", desc("regular expression (re.search) a topic must match to be recorded, as rosbag2's "
                              "--regex; '' = every topic", read_only=True)).value
        flush = seconds("flush_interval", 0.5, 0.05, 10.0, "seconds of wall time between flushes (what a SIGKILL may lose)")
        period = seconds("discovery_period", 0.5, 0.05, 60.0, "seconds of wall time between topic discoveries")
        late = self.declare_parameter(
            "late_inputs", "goal_pose", desc(
                "the graph's input topics (last name part, comma-separated) recorded only once an episode_manager "
                "reads them (or after input_grace s without one): a one-shot writer (RViz's click, `ros2 topic pub "
                "--once`) sends at its first matched reader, which must be the graph's, not the recorder alone; "
                "'' = none", read_only=True)).value
        input_grace = seconds("input_grace", 30.0, 0.0, 3600.0,
                              "seconds of wall time late_inputs wait for an episode_manager to read them")
        return {"bag": bag, "storage": storage, "topics": topics, "exclude": exclude, "tf_from": tf_from,
                "regex": regex, "flush": flush, "period": period, "late": late, "input_grace": input_grace}

    def _fail(self, text: str) -> None:
        self.get_logger().error(text)
        self.exit_code = 2
        self.done = True

    def _absolute(self, topic: str) -> str:
        return self.resolve_topic_name(topic)

    def _wanted(self, topic: str) -> bool:
        if topic == self._status_name or hidden(topic):
            return False
        if self.topics and topic not in self.topics:
            return False
        if self.include and not self.include.search(topic):
            return False
        return not (self.exclude and self.exclude.search(topic))

    # ------------------------------------------------------------------ discovery
    def _discover(self) -> None:
        if self.writer is None:
            return
        if self._pending and (t := self.get_clock().now().nanoseconds):
            self._drain(t)
        new = []
        for found in self._discovery.new_topics():
            topic = found.name
            if self._input_not_yet_read(topic):
                continue  # looked at again at the next discovery
            if topic == TF_TOPIC and self.tf_from:
                self._skip(topic, f"{TF_TOPIC} is derived from {', '.join(sorted(self.tf_from))}; not recording the "
                           "published one")
                continue
            try:
                self.writer.add_topic(topic, found.type, found.offered)
            except BagError as e:
                self._skip(topic, f"{topic}: {e}; not recorded")
                continue
            self._discovery.subscribe(found, partial(self._on_message, topic), subscription_qos(found.offered))
            new.append(topic)
        if new:
            names = sorted(self._subs)
            self.get_logger().info(f"recording {len(names)} topics: {', '.join(names)}")
            self._publish_status()

    def _input_not_yet_read(self, topic: str) -> bool:
        """A late input (goal_pose) before an episode_manager reads it and an episode has started (its start event
        recorded), within input_grace of the first look: a writer that started with the graph has matched the
        graph's own readers by then, so the recorder is never its only first reader."""
        if topic.rpartition("/")[2] not in self.late_inputs:
            return False
        if self._episode_started and any(i.node_name == MANAGER
                                         for i in self.get_subscriptions_info_by_topic(topic)):
            return False
        first = self._late_since.setdefault(topic, time.monotonic())
        return time.monotonic() - first < self.input_grace

    def _skip(self, topic: str, text: str) -> None:
        self._discovery.skip(topic, text)

    # ------------------------------------------------------------------ messages
    def _on_message(self, topic: str, data: bytes) -> None:
        if not self._episode_started and topic.endswith("/episode/event") and b'"event": "start"' in data:
            self._episode_started = True  # the graph's readers of its inputs have long been matched by now
        t = self.get_clock().now().nanoseconds
        if t == 0 and self._sim_time:  # no /clock yet: held, stamped with the first clock time known
            if len(self._pending) < PENDING_MAX:
                self._pending.append((topic, data))
            else:
                self._dropped += 1
                self.get_logger().warning(f"no /clock yet: {self._dropped} messages dropped (more than "
                                          f"{PENDING_MAX} held)", throttle_duration_sec=2.0)
            return
        if self._pending:
            self._drain(t)
        self._record(topic, t, data)

    def _drain(self, t: int) -> None:
        pending, self._pending = self._pending, []
        for topic, data in pending:
            self._record(topic, t, data)

    def _record(self, topic: str, t: int, data: bytes) -> None:
        self.writer.write(topic, t, data)
        if topic in self.tf_from:
            try:
                write_tf_from_odometry(self.writer, data, t)
            except (ValueError, KeyError, IndexError, TypeError, AttributeError, struct.error) as e:
                self._tf_errors += 1
                self.get_logger().warning(f"/tf from {topic}: {type(e).__name__}: {e}",
                                          throttle_duration_sec=2.0)

    def status(self, state: str = "recording") -> dict:
        return {"state": state, "node": self.get_fully_qualified_name(), "bag": str(self.bag_path),
                "storage": self.storage, "topics": sorted(self._subs),
                "counts": self.writer.counts if self.writer else {}}

    def _publish_status(self, state: str = "recording") -> None:
        if self.writer is not None:
            self._status_pub.publish(String(data=json.dumps(self.status(state))))

    # ------------------------------------------------------------------ close
    def poll(self):
        return None

    def drain(self, ex) -> None:
        """Asked to stop: first take what DDS still holds for us (a recorder behind the graph would
        otherwise lose the last messages of a run), until 0.3 s pass with nothing new, at most 3 s."""
        end, quiet, last = time.monotonic() + 3.0, time.monotonic() + 0.3, -1
        while rclpy.ok() and self.writer is not None and time.monotonic() < min(end, quiet):
            ex.spin_once(timeout_sec=0.05)
            n = self.writer.message_count
            if n != last:
                last, quiet = n, time.monotonic() + 0.3

    def close(self) -> None:
        if self.writer is None:
            return
        self._discovery.close()
        if self._pending:
            self._drain(self.get_clock().now().nanoseconds)
        counts = self.writer.close()
        total = sum(counts.values())
        self._publish_status("closed")
        self.get_logger().info(
            f"closed bag {self.bag_path}: {total} messages on {len(counts)} topics"
            + "".join(f"\n  {name}: {n}" for name, n in sorted(counts.items())))
        self.writer = None


def main(args=None) -> int:
    """Spin until SIGINT/SIGTERM (handled in common.run, never raised from a callback), drain, close the bag."""
    from .common import run

    return run(Recorder, args)


if __name__ == "__main__":
    sys.exit(main())
