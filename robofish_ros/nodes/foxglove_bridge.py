"""``foxglove_bridge``: every topic of the graph, live, over the Foxglove WebSocket protocol.

    foxglove_bridge --ros-args [-p port:=8765] [-p host:=127.0.0.1] [-p use_sim_time:=true]

What foxglove_bridge does for a ROS 2 graph, for the Foxglove app (or any client of the protocol):
topics are discovered as the recorder discovers them (``topic_discovery``) and advertised, one
channel per topic with encoding ``cdr`` and a ``ros2msg`` schema (``robofish_ros.bag.foxglove_server``);
a topic is subscribed raw only while a client subscribes to its channel (created when the first
client subscribes, destroyed when the last one leaves, as foxglove_bridge does), and its messages
are sent on as they came. The log time of a message is the node's clock at reception
(``use_sim_time``: /clock time, the graph's simulation time). As in the bag, ``/tf`` is derived from
each nav_msgs/Odometry topic (its own frames, e.g. world -> base_link) while no node publishes /tf,
so the 3D panel can place the fish; a client of /tf alone makes the bridge subscribe to those
odometry topics.

foxglove-sdk reports subscribes and unsubscribes from its own threads; they are queued and served
in the node's own loop (``poll``), the only thread that creates or destroys rclpy subscriptions.

It never holds the lockstep loop back: the subscriptions to the loop's data are best effort (a
reliable writer waits for no acknowledgement from such a reader and never resends to it), and
sending to the clients never blocks (foxglove-sdk drops the oldest data of a client that falls
behind). Latched topics (every publisher transient local: the goal, the obstacles, the episode
events; a few messages per episode) are subscribed as offered, reliable and transient local, since
DDS replays its history to reliable readers only (a best-effort reader started after an episode's
start never got its obstacles); their writers keep the last N (KEEP_LAST), so a reader never blocks
them. The reader created for a channel's first client gets that history from DDS; a client joining
an existing reader gets the newest latched message again from the bridge.

What it costs the loop is CPU, for the topics a client watches (a raw subscription costs rclpy
about as much per message as the recorder's): on a machine whose cores the graph fills, the bridge
runs at niceness ``nice`` (10)
so that it takes the CPU the nodes leave; a starved bridge loses messages (best effort), the loop
does not wait. ``robofish bench graph --foxglove`` measures the difference.

Client publish (``client_publish``: the topics a client may publish on, each ``TOPIC`` or
``TOPIC:TYPE``; a name ending in ``goal_pose`` is a geometry_msgs/msg/PoseStamped): a client's
channel on one of them, in ``cdr`` with that type, is published into the graph as a default-QoS
writer (reliable, volatile, depth 10: RViz's and foxglove_bridge's), made when the client advertises
the channel (as foxglove_bridge does: by its first message it has matched the readers there are), each
message once it decodes as the type; every other channel is refused with a status message to the client. run_stack.py --foxglove
offers each fish's goal_pose (the 3D panel's "Publish pose" tool, preset in the shipped layout).
A goal is held until the graph's ``episode_manager`` reads that goal_pose and this writer has matched
every reader of it it can match (at most ``GOAL_HOLD_S``; then it goes, with a warning): a volatile
writer's message reaches only the readers matched when it is sent, and a client can send before the
graph is up (a viewer connects as soon as the bridge listens), so a goal would otherwise be lost at
start-up. Each topic's messages keep their order; a topic held holds back no other.

Bound to 127.0.0.1 unless ``host`` says otherwise. A port that cannot be bound is one error line and
exit code 2. ``port:=0`` takes any free port; the log line ``serving on ws://HOST:PORT`` names it.
"""

from __future__ import annotations

import os
import queue
import struct
import sys
import time
from collections import deque
from functools import partial

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from robofish_ros.bag.foxglove_server import DEFAULT_HOST, DEFAULT_PORT, FoxgloveServer, LiveViewError
from robofish_ros.bag.tf import ODOM_TYPE, TF_TOPIC, TF_TYPE, tf_from_odometry

from .common import TOPIC_GOAL
from .links import MANAGER, matchable
from .topic_discovery import TopicDiscovery, latched, matching_qos

SUBSCRIPTION_DEPTH = 100  # absorbs a burst while the bridge is descheduled; best effort drops beyond it
DEFAULT_NICE = 10  # a viewer yields the CPU to the loop (CFS: a nice-10 process weighs ~1/10 of a nice-0 one)


GOAL_TYPE = "geometry_msgs/msg/PoseStamped"
GOAL_HOLD_S = 10.0  # wall seconds a client's goal waits for the graph's reader at most (a graph comes up in a few)
HELD_CHECK_S = 0.05  # how often the graph is asked about a held goal's readers (a query costs ~0.4 ms)


def client_topics(entries) -> dict[str, str]:
    """``client_publish`` -> topic -> type: each entry TOPIC (a ...goal_pose: PoseStamped) or TOPIC:TYPE, the
    topic absolute; '' entries are none."""
    out = {}
    for entry in entries:
        entry = entry.strip()
        if not entry:
            continue
        topic, _, msgtype = entry.partition(":")
        if not topic.startswith("/"):
            raise ValueError(f"{entry!r}: give the topic's absolute name (/fish1/goal_pose)")
        if not msgtype:
            if topic.rpartition("/")[2] != "goal_pose":
                raise ValueError(f"{entry!r}: name the type, TOPIC:pkg/msg/Type (only a goal_pose's is known)")
            msgtype = GOAL_TYPE
        out[topic] = msgtype
    return out


class FoxgloveBridge(Node):
    def __init__(self, **options):
        super().__init__("foxglove_bridge", **options)
        self.done = False
        self.exit_code = 0
        self.server: FoxgloveServer | None = None
        # (topic, subscribed) from foxglove-sdk's threads; served in poll(), on this node's thread
        self._requests: queue.SimpleQueue = queue.SimpleQueue()

        def desc(text, **kw):
            return ParameterDescriptor(description=text, read_only=True, **kw)

        port = self.declare_parameter(
            "port", DEFAULT_PORT, desc("TCP port of the WebSocket server (0 = any free port, named in the log)",
                                       integer_range=[IntegerRange(from_value=0, to_value=65535, step=1)])).value
        host = self.declare_parameter(
            "host", DEFAULT_HOST, desc("address to listen on (127.0.0.1: this machine only; 0.0.0.0: every "
                                       "interface)")).value
        self.derive_tf = self.declare_parameter(
            "tf_from_odometry", True, desc(f"derive {TF_TOPIC} from every nav_msgs/Odometry topic while no node "
                                           f"publishes {TF_TOPIC}")).value
        nice = self.declare_parameter(
            "nice", DEFAULT_NICE, desc("niceness added to this process (Linux nice; 0 = none): where the "
                                       "graph's nodes and the bridge contend for the CPU, the nodes come first "
                                       "and the bridge takes what is left (dropping messages, never delaying "
                                       "the loop)", integer_range=[IntegerRange(from_value=0, to_value=19,
                                                                                step=1)])).value
        if nice and hasattr(os, "nice"):
            os.nice(nice)
        period = self.declare_parameter(
            "discovery_period", 0.5, desc("seconds of wall time between topic discoveries",
                                          floating_point_range=[FloatingPointRange(from_value=0.05,
                                                                                   to_value=60.0)])).value
        publish = self.declare_parameter(
            "client_publish", [""], desc("topics a client may publish on (absolute names), each TOPIC or TOPIC:TYPE "
                                         "(a ...goal_pose is a geometry_msgs/msg/PoseStamped); [''] = none")).value
        if not host.strip():
            self._fail("host '': expected an address or host name, e.g. 127.0.0.1")
            return
        try:
            publishable = client_topics(publish)
        except ValueError as e:
            self._fail(f"client_publish: {e}")
            return
        self._client_pubs: dict[str, object] = {}
        self._client_messages: queue.SimpleQueue = queue.SimpleQueue()  # (topic, data) from foxglove-sdk
        self._held: dict[str, deque] = {}  # topic -> (data, since) decoded, to publish in order once read (MANAGER)
        self._next_held_check = 0.0
        self._watchers: dict[str, int] = {}  # channel -> clients subscribed to it (not _clients: Node has that)
        self._discovery = TopicDiscovery(self)
        self._tf_sources: set[str] = set()
        self._send_tf = False  # a client subscribes to the derived /tf
        self._tf_errors = 0
        try:
            self.server = FoxgloveServer(host=host, port=port, name="robofish_ros foxglove_bridge",
                                         on_subscription=self._on_subscription,
                                         publishable=publishable or None,
                                         on_client_message=lambda t, d: self._client_messages.put((t, d)),
                                         on_client_advertise=lambda t: self._client_messages.put((t, None)))
        except LiveViewError as e:
            self._fail(str(e))
            return
        self.create_timer(period, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"serving on {self.server.url} (Foxglove WebSocket protocol; "
                               "open it in Foxglove: Open connection > Foxglove WebSocket)"
                               + (f"; clients may publish on {', '.join(sorted(publishable))}" if publishable else ""))
        self._discover()

    def _fail(self, text: str) -> None:
        self.get_logger().error(text)
        self.exit_code = 2
        self.done = True

    # ------------------------------------------------------------------ discovery
    def _discover(self) -> None:
        new = []
        for found in self._discovery.new_topics():
            topic = found.name
            if topic == TF_TOPIC and self._tf_sources:
                self._discovery.skip(topic, f"{TF_TOPIC} is already derived from {', '.join(sorted(self._tf_sources))}; "
                                     "not serving the published one beside it")
                continue
            try:
                self.server.advertise(topic, found.type, latched=latched(found.offered))
            except LiveViewError as e:
                self._discovery.skip(topic, f"{e}; not served")
                continue
            if found.type == ODOM_TYPE and self.derive_tf and TF_TOPIC not in self._discovery.taken:
                self.server.advertise(TF_TOPIC, TF_TYPE)
                self._tf_sources.add(topic)
            self._discovery.take(found)  # advertised; subscribed when a client subscribes
            new.append(topic)
        if new:
            self.get_logger().info(f"serving {len(self._discovery.taken)} topics (subscribed while a client "
                                   f"watches them): {', '.join(sorted(self._discovery.taken))}"
                                   + (f"; {TF_TOPIC} from {', '.join(sorted(self._tf_sources))}"
                                      if self._tf_sources else ""))
            self._reconcile(set())  # a new odometry topic may be needed for a /tf client already there

    # ------------------------------------------------------------------ subscriptions on demand
    def _on_subscription(self, topic: str, subscribed: bool) -> None:
        """foxglove-sdk's thread: only queue it (rclpy entities are made on the node's own thread)."""
        self._requests.put((topic, subscribed))

    def _serve_requests(self) -> None:
        joined, changed = set(), False
        while True:
            try:
                topic, subscribed = self._requests.get_nowait()
            except queue.Empty:
                break
            changed = True
            self._watchers[topic] = max(0, self._watchers.get(topic, 0) + (1 if subscribed else -1))
            if subscribed:
                joined.add(topic)
        if changed:
            self._reconcile(joined)

    def _needed(self) -> set[str]:
        """The ROS topics the clients' channels need: their own, and the odometry behind a derived /tf."""
        watched = {t for t, n in self._watchers.items() if n > 0}
        needed = watched & set(self._discovery.taken)
        if TF_TOPIC in watched and self._tf_sources:
            needed |= self._tf_sources
        return needed

    def _reconcile(self, joined: set[str]) -> None:
        """Subscriptions for exactly the needed topics; ``joined``: channels that got a client since."""
        needed = self._needed()
        self._send_tf = bool(self._tf_sources) and self._watchers.get(TF_TOPIC, 0) > 0
        current = set(self._discovery.subscriptions)
        for topic in sorted(current - needed):
            self._discovery.unsubscribe(topic)
            self.server.forget(topic)  # the next reader brings the history anew
        for topic in sorted(joined & current & needed):
            self.server.replay(topic)  # an existing reader gets no history again: the newest latched one
        for topic in sorted(needed - current):
            found = self._discovery.taken[topic]
            # best effort, but latched topics as offered: DDS replays history to reliable readers only
            qos = matching_qos(found.offered, SUBSCRIPTION_DEPTH, best_effort=not latched(found.offered))
            self._discovery.subscribe(found, partial(self._on_message, topic), qos)
        if needed != current:
            self.get_logger().info(f"subscribed to {len(needed)} of {len(self._discovery.taken)} topics "
                                   f"(those clients watch): {', '.join(sorted(needed)) or 'none'}")

    # ------------------------------------------------------------------ messages
    def _on_message(self, topic: str, data: bytes) -> None:
        t = self.get_clock().now().nanoseconds
        self.server.log(topic, data, t)
        if self._send_tf and topic in self._tf_sources:
            try:
                self.server.log(TF_TOPIC, tf_from_odometry(data), t)
            except (ValueError, KeyError, IndexError, TypeError, AttributeError, struct.error) as e:
                self._tf_errors += 1
                self.get_logger().warning(f"{TF_TOPIC} from {topic}: {type(e).__name__}: {e}",
                                          throttle_duration_sec=2.0)

    # ------------------------------------------------------------------ close
    def _publish_client_messages(self) -> None:
        """A client's channels and messages into the graph, on this node's thread: a channel's writer made when
        the client advertises it (data None), so that it has matched the graph's readers by the first message;
        each message decoded as its type first (a message that does not decode is refused, with a status
        message to the client)."""
        from rclpy.serialization import deserialize_message

        from .topic_discovery import message_class

        while True:
            try:
                topic, data = self._client_messages.get_nowait()
            except queue.Empty:
                break
            msgtype = self.server.publishable[topic]
            cls = message_class(msgtype)
            if topic not in self._client_pubs:
                self._client_pubs[topic] = self.create_publisher(cls, topic, 10)  # default QoS, as RViz
                self.get_logger().info(f"a client publishes on {topic} ({msgtype})")
            if data is None:  # advertised
                continue
            try:
                deserialize_message(data, cls)
            except Exception as e:  # rclpy raises its own errors for bytes that are not the type's CDR
                self.server.refuse_message(topic, f"not a {msgtype} in CDR ({type(e).__name__})")
                self.get_logger().warning(f"client message on {topic} refused: not a {msgtype} in CDR",
                                          throttle_duration_sec=2.0)
                continue
            if topic.rpartition("/")[2] == TOPIC_GOAL or topic in self._held:  # a goal, or behind one
                self._held.setdefault(topic, deque()).append((data, time.monotonic()))
                self._next_held_check = 0.0
            else:
                self._client_pubs[topic].publish(data)
        self._release_held()

    def _unread(self, topic: str) -> bool:
        """A goal_pose that the graph's MANAGER does not read yet, or whose readers this writer has not all
        matched (discovered is not yet matched: a message now would miss them); of the readers it can match
        (links.matchable: a transient-local reader, a recorder's or this bridge's of the manager's latched
        goals, never matches this volatile writer)."""
        pub = self._client_pubs[topic]
        readers = matchable(self, pub)
        return not any(r.node_name == MANAGER for r in readers) or pub.get_subscription_count() < len(readers)

    def _release_held(self) -> None:
        """Each topic's held messages in order, once its topic is read (or after GOAL_HOLD_S, with a warning);
        the graph asked at most every HELD_CHECK_S."""
        now = time.monotonic()
        if not self._held or now < self._next_held_check:
            return
        self._next_held_check = now + HELD_CHECK_S
        for topic, held in list(self._held.items()):
            while held:
                data, since = held[0]
                if self._unread(topic):
                    if now - since < GOAL_HOLD_S:
                        self.get_logger().info(f"a client's goal on {topic} held until the graph's {MANAGER} reads "
                                               f"it (at most {GOAL_HOLD_S:g} s)", throttle_duration_sec=5.0)
                        break
                    self.get_logger().warning(f"a client's goal on {topic} sent after {now - since:.0f} s with no "
                                              f"{MANAGER} reading it: it reaches only the readers there are")
                held.popleft()
                self._client_pubs[topic].publish(data)
            if not held:
                del self._held[topic]

    def poll(self):
        if not self._requests.empty():
            self._serve_requests()
        if not self._client_messages.empty():
            self._publish_client_messages()
        elif self._held:
            self._release_held()
        return HELD_CHECK_S if self._held else None

    def close(self) -> None:
        if self.server is None:
            return
        self.server.close()  # first: no more requests (the server ignores its clients' leaving now)
        for topic, held in self._held.items():
            self.get_logger().warning(f"{len(held)} client goal(s) on {topic} never sent: no {MANAGER} read it "
                                      "before the bridge closed")
        self._held.clear()
        self._discovery.close()
        self.get_logger().info("stopped serving")
        self.server = None


def main(args=None) -> int:
    """Spin until SIGINT/SIGTERM (handled in common.run), then close the server."""
    from .common import run

    return run(FoxgloveBridge, args)


if __name__ == "__main__":
    sys.exit(main())
