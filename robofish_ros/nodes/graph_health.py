"""The episode manager's view of the graph: is every node up and matched (discovery), does another
graph use this one's names (doubled names), and which node holds a stalled fish's loop up.

:func:`stalled_node` is pure (the periods each of the loop's messages last reached); :class:`GraphHealth`
asks the node's graph API (rclpy's ``get_node_names_and_namespaces``, ``get_*_info_by_topic``).
"""

from __future__ import annotations

import os

from . import common

# The loop's other arrays, heard only to name the node that stalls (kept raw, read only then).
WATCHED_RAW = (common.TOPIC_MODULATION, common.TOPIC_JOINT_COMMANDS, common.TOPIC_FORECAST)
SHARED_CHECK_S = 0.5  # wall seconds between looks for another graph with this one's names


join_names = common.full_name


def absolute(node, name: str) -> str:
    """``name`` (relative to ``node``'s namespace, or absolute) as an absolute name."""
    return name if name.startswith("/") else join_names(node.get_namespace(), name)


def stalled_node(seen: dict[str, int], t_prev: float, t_k: float, task: str, gone: list[str],
                 plant: str = "fish_dynamics") -> str:
    """Which node holds a fish's loop up: ``seen`` the ns of the last period each topic reached, the loop
    waiting for the state of ``t_k`` after ticking ``t_prev``; ``gone`` the fish's nodes no longer in the
    graph; ``plant`` the node that publishes the fish's state."""
    if gone:
        return f"node(s) gone from the graph: {', '.join(gone)}"
    prev, now = common.ns_of(t_prev), common.ns_of(t_k)
    seen = {tp: seen.get(tp, -1) for tp in (common.TOPIC_FISH_STATE, common.TOPIC_CPG_STATE, common.TOPIC_SCAN,
                                           *WATCHED_RAW)}
    cmd = max(seen[common.TOPIC_MODULATION], seen[common.TOPIC_JOINT_COMMANDS])
    at = f"t = {t_prev:.2f} s"
    if seen[common.TOPIC_FISH_STATE] < prev:
        if seen[common.TOPIC_FORECAST] < prev:
            return f"current_source stalled (no current forecast for the period from {at})"
        return f"{plant} stalled (no fish state of {at})"
    if seen[common.TOPIC_CPG_STATE] < prev:
        return f"cpg stalled (no joint state of {at})"
    if cmd < prev:
        if task == "obstacle" and seen[common.TOPIC_SCAN] < prev:
            return f"range_sensor stalled (no scan of {at})"
        return f"policy stalled (it has the state of {at} but sent no command)"
    if seen[common.TOPIC_CPG_STATE] < now:
        return f"cpg stalled (it has the command for {at} but sent no joint kinematics)"
    if seen[common.TOPIC_FORECAST] < prev:
        return f"current_source stalled (no current forecast for the period from {at})"
    return f"{plant} stalled (it has the kinematics and the current from {at} but sent no state)"


class GraphHealth:
    """Discovery and doubled names, asked of ``node`` (an rclpy node) for its ``lanes`` (each with
    ``node_names`` and ``topic(name)``)."""

    def __init__(self, node, lanes, recorder: str, direct: bool, shared_timeout: float):
        self.node, self.lanes, self.recorder, self.direct = node, lanes, recorder, direct
        self.shared_timeout = shared_timeout
        self.last_check = 0.0
        self.shared_since = None
        self.doubled: list[str] = []  # our node names that another graph also uses
        self.logged = False

    def graph_nodes(self) -> set[str]:
        return {join_names(ns, n) for n, ns in self.node.get_node_names_and_namespaces()}

    def missing_nodes(self) -> list[str]:
        have = self.graph_nodes()
        return [n for lane in self.lanes for n in lane.node_names if n not in have]

    def recorder_name(self) -> str:
        return absolute(self.node, self.recorder)

    def _endpoints(self, infos) -> set[str]:
        return {join_names(i.node_namespace, i.node_name) for i in infos}

    def _subscribers(self, topic: str) -> set[str]:
        return self._endpoints(self.node.get_subscriptions_info_by_topic(self.node.resolve_topic_name(topic)))

    def discovered(self) -> bool:
        """Every stepping node hears the events and the manager hears its acks; the recorder (if waited
        for) reads every topic of the loop and /clock; no name is doubled."""
        if self.doubled or self.missing_nodes() or not self.node.ready():
            return False
        for lane in self.lanes:
            ack = self.node.resolve_topic_name(lane.topic(common.TOPIC_ACK))
            pubs = self._endpoints(self.node.get_publishers_info_by_topic(ack))
            if not set(lane.node_names) <= self._subscribers(lane.topic(common.TOPIC_EVENT)) or \
                    not set(lane.node_names) <= pubs:
                return False
            if self.recorder:
                command = common.TOPIC_JOINT_COMMANDS if self.direct else common.TOPIC_MODULATION
                for tp in (common.TOPIC_EVENT, common.TOPIC_ODOM, common.TOPIC_JOINTS, common.TOPIC_FISH_STATE,
                           common.TOPIC_CPG_STATE, command):
                    if self.recorder_name() not in self._subscribers(lane.topic(tp)):
                        return False
        return not self.recorder or self.recorder_name() in self._subscribers(common.TOPIC_CLOCK)

    def shared_graph(self, now: float) -> str | None:
        """The failure text when another graph has shared this one's domain and names (its node names
        appear twice) for ``shared_timeout``: their messages would mix, and the bag would measure
        neither. While names are doubled no episode starts (:meth:`discovered`): a killed graph's nodes
        leave discovery when their lease ends, and then this one goes on."""
        names = [join_names(ns, n) for n, ns in self.node.get_node_names_and_namespaces()]
        ours = {self.node.get_fully_qualified_name(), *(n for lane in self.lanes for n in lane.node_names)}
        if self.recorder:
            ours.add(self.recorder_name())
        self.doubled = sorted(n for n in ours if names.count(n) > 1)
        if not self.doubled:
            self.shared_since = None
            return None
        self.shared_since = self.shared_since or now
        if now - self.shared_since < self.shared_timeout:
            if not self.logged:
                self.logged = True
                self.node.get_logger().warning(f"{', '.join(self.doubled)} appear twice in the graph: waiting up to "
                                               f"{self.shared_timeout:g} s for the other graph to leave before failing")
            return None
        domain = os.environ.get("ROS_DOMAIN_ID", "0")
        return (f"another node graph shares ROS_DOMAIN_ID={domain} and these names: {', '.join(self.doubled)} "
                "appear twice; the two graphs' messages would mix. Run one of them on another ROS_DOMAIN_ID or in "
                "another namespace (run_stack.py --namespace)")
