"""The stand-in's own short-lived node (ros2cli's "direct node": no daemon here)."""

import os
import time

NODE_NAME_PREFIX = "_ros2cli"  # hidden: names starting with '_' are left out of `ros2 node list`
DEFAULT_SPIN_TIME = 0.5
# Without ros2cli's daemon every call is a fresh DDS participant; on a localhost-only setup (no
# multicast on loopback) the running nodes and it were seen to take 0.2 s to ~3 s to discover each
# other. Verbs that look for something specific wait up to this long for it to appear.
# A loaded machine (CI: two cores, several fresh participants at once) was seen to need more than
# 3 s: ROBOFISH_ROS2CLI_PATIENCE (seconds, > 0) overrides the default.
PATIENCE_ENV = "ROBOFISH_ROS2CLI_PATIENCE"


def _patience_from_env(default=5.0):
    raw = os.environ.get(PATIENCE_ENV)
    if raw is None or raw == "":
        return default
    try:
        value = float(raw)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        raise SystemExit(f"ros2: {PATIENCE_ENV}={raw!r}: expected seconds, a finite number > 0")
    return value


DISCOVERY_PATIENCE = _patience_from_env()
ENDPOINT_SETTLE = 0.3  # after a participant shows up, its endpoints follow within ~0.1 s
GRAPH_QUIET = 1.0  # s without a change (node, topic, a node's publisher) before the graph counts as discovered


def add_spin_time_argument(parser):
    parser.add_argument(
        "--spin-time", type=float, default=DEFAULT_SPIN_TIME,
        help="Spin time in seconds to wait for discovery (default: %(default)s)")
    parser.add_argument("--no-daemon", action="store_true",
                        help="accepted for compatibility: there is no daemon here")


def default_node_name():
    return f"{NODE_NAME_PREFIX}_{os.getpid()}"


class DirectNode:
    """``with DirectNode(spin_time) as direct:``; ``direct.node`` has had time to discover.

    ``spin_time`` seconds of spinning let the DDS discovery fill the graph cache before a verb
    reads it (ros2cli does the same when it has no daemon to ask).
    """

    def __init__(self, spin_time=DEFAULT_SPIN_TIME, *, node_name=None):
        import rclpy

        self._rclpy = rclpy
        self._context_owned = not rclpy.ok()
        if self._context_owned:
            rclpy.init(args=[])
        self.node = rclpy.create_node(node_name or default_node_name(),
                                      start_parameter_services=False)
        self.spin(spin_time)

    def spin(self, seconds):
        """Spin the node for ``seconds`` (discovery, callbacks)."""
        deadline = time.monotonic() + seconds
        while self._rclpy.ok():
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self._rclpy.spin_once(self.node, timeout_sec=min(left, 0.05))

    def remote_nodes(self):
        """``(name, namespace)`` of the graph's visible nodes (not this nor other CLI calls)."""
        return [(name, ns) for name, ns in self.node.get_node_names_and_namespaces()
                if name and not name.startswith("_")]

    def discover(self, spin_time=DEFAULT_SPIN_TIME, patience=DISCOVERY_PATIENCE):
        """Spin ``spin_time`` s; if no visible node is known yet, wait up to ``patience`` s in all
        for one (then a moment for its endpoints): an empty graph is more likely undiscovered
        than empty."""
        start = time.monotonic()
        self.spin(spin_time)
        if not self.remote_nodes():
            left = patience - (time.monotonic() - start)
            if left > 0 and self.wait_for(self.remote_nodes, left):
                self.spin(ENDPOINT_SETTLE)
        # participants keep turning up for a while after the first (a graph of ten processes on a
        # loaded machine was seen to need seconds), and a node's endpoints after the node: spin until
        # the nodes and the topics have been still for GRAPH_QUIET, within the patience, so `node list`
        # and `topic list` do not print half a graph (a topic list once lacked /tank/odom)
        # A node's endpoints arrive one by one after the node (a fresh-clone run once listed /tank's topics
        # without /tank/odom after 0.6 s of stillness), so each node's own publishers count too, and the
        # graph is not still while a node shows none yet (every rclpy node publishes /rosout)
        seen = self._graph()
        quiet_until = time.monotonic() + GRAPH_QUIET
        while seen[0] and time.monotonic() - start < patience and (
                time.monotonic() < quiet_until or not all(pubs for _, pubs in seen[2])):
            self._rclpy.spin_once(self.node, timeout_sec=0.05)
            now = self._graph()
            if now != seen:
                seen, quiet_until = now, time.monotonic() + GRAPH_QUIET

    def _publishers_of(self, name, namespace):
        try:
            return frozenset(t for t, _ in self.node.get_publisher_names_and_types_by_node(name, namespace))
        except Exception:  # noqa: BLE001 - the node left the graph between the two calls
            return frozenset()

    def _graph(self):
        """What discovery has shown so far: the visible nodes, every topic name, and each node's publishers."""
        nodes = frozenset(self.remote_nodes())
        return (nodes, frozenset(name for name, _ in self.node.get_topic_names_and_types()),
                frozenset((node, self._publishers_of(*node)) for node in nodes))

    def wait_for(self, predicate, timeout):
        """Spin until ``predicate()`` holds or ``timeout`` (None: forever) passes; its last value."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            value = predicate()
            if value or (deadline is not None and time.monotonic() >= deadline):
                return value
            self._rclpy.spin_once(self.node, timeout_sec=0.05)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        try:
            self.node.destroy_node()
        finally:
            if self._context_owned:
                self._rclpy.try_shutdown()
        return False
