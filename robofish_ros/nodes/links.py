"""What a node of the graph waits for before it acknowledges an episode, and before it leaves: its links.

A link is one of the node's publishers or subscriptions that the loop needs, with the node at its other
end named (:meth:`Links.need`). In lockstep a message sent before discovery has matched its reader is lost
and the loop stalls, so an episode starts only once every link is matched from both ends, each by its
named peer and with every other endpoint the graph shows on its topic; and a finished node leaves only
once its readers have acknowledged what it sent (:meth:`Links.wait_until_acknowledged`).
"""

from __future__ import annotations

import time

from rclpy.publisher import Publisher
from ..bag.metadata import full_type_name
from ..bag.qos import compatible
from . import ACK_WAIT_S

# the roles a link names besides the fish's nodes (GraphNode.need): the fish's plant (fish_dynamics, or
# plant_interface for a real fish), the episode manager, the recorder; the start event names each in full
PLANT, MANAGER, RECORDER = "plant", "episode_manager", "recorder"


def matched_count(endpoint) -> int:
    """The endpoints of the other side this one has matched itself: a publisher's subscriptions, a
    subscription's publishers."""
    return endpoint.get_subscription_count() if isinstance(endpoint, Publisher) else endpoint.get_publisher_count()


def matchable(node, endpoint) -> list:
    """The endpoints of the other side on ``endpoint``'s topic in ``node``'s graph that it can match: of its
    type, of a compatible QoS (a volatile writer never matches a transient-local reader)."""
    publisher = isinstance(endpoint, Publisher)
    infos = (node.get_subscriptions_info_by_topic if publisher else node.get_publishers_info_by_topic)(endpoint.topic_name)
    return [i for i in infos if i.topic_type == full_type_name(endpoint.msg_type)
            and compatible(endpoint.qos_profile, i.qos_profile, publisher)]


def full_name(*parts: str) -> str:
    """Join ROS name parts into an absolute name ('/' + the non-empty parts)."""
    return "/" + "/".join(p.strip("/") for p in parts if p.strip("/"))


class Links:
    """The links of a :class:`common.GraphNode` (a mixin: it reads the node's graph, its ``recorded``
    parameter and its pending or current start event)."""

    def need(self, endpoint, *peers: str) -> None:
        """Before an episode starts, ``endpoint`` must be matched with every endpoint of the other side that
        this node's graph shows on its topic (of its type, of a compatible QoS), and those must include one
        of each of ``peers``: roles (a node of the fish by its name, ``PLANT``, ``MANAGER``, ``RECORDER``),
        which the start event's ``nodes`` names in full, or absolute node names. A role the event does not
        name (no event yet; a real fish's driver) counts as one endpoint more to match. A publisher needs
        the recorder too when the run is recorded.

        In lockstep a message sent before discovery has matched its reader is lost, and the loop stalls.
        A count of matches alone is met by whoever matched first: the policy's command writer waited for
        two readers (the CPG node's and the recorder's) while the manager reads the commands too, so matched
        with the manager and the recorder it acknowledged with the CPG node's reader still unmatched, and
        the first command was lost (the CI run of e21c05a stalled at t = 0 so); a Foxglove client or a
        ``ros2 topic echo`` on a topic of the loop did the same. DDS matches each end on its own (the
        writer may see the reader before the reader sees the writer), so a node checks its inputs as well
        as its outputs: once both ends of every link are matched, nothing sent after the acknowledgement
        depends on a repair."""
        if isinstance(endpoint, Publisher) and self.recorded:
            peers = (*peers, RECORDER)
        self._needs.append((endpoint, tuple(peers)))

    def peer_names(self) -> dict[str, str]:
        """The full names of the roles links name: the start event's ``nodes`` (the one pending, else the
        episode's)."""
        ev = self._pending_start or self.episode or {}
        names = ev.get("nodes")
        return names if isinstance(names, dict) else {}

    def link_wait(self, endpoint, peers: tuple[str, ...], names: dict[str, str]) -> str | None:
        """What ``endpoint`` still waits for, as 'topic (m of n subscriptions matched; /x not in the graph)',
        or None when it is matched as :meth:`need` asks."""
        publisher = isinstance(endpoint, Publisher)
        side = "subscriptions" if publisher else "publishers"
        matched = matched_count(endpoint)
        if matched < len(peers):  # short of the peers alone: no need to ask the graph (a query costs ~0.4 ms)
            return f"{endpoint.topic_name} ({matched} of {len(peers)} {side} matched)"
        others = matchable(self, endpoint)
        present = {full_name(i.node_namespace, i.node_name) for i in others}
        named = [names.get(p, p if p.startswith("/") else None) for p in peers]
        absent = [n for n in named if n is not None and n not in present]
        wanted = max(len(others), len(peers))
        if matched >= wanted and not absent:
            return None
        gone = f"; {', '.join(absent)} not in the graph" if absent else ""
        return f"{endpoint.topic_name} ({matched} of {wanted} {side} matched{gone})"

    def unmatched(self) -> list[str]:
        """The endpoints not yet matched as :meth:`need` asks (:meth:`link_wait`'s texts)."""
        names = self.peer_names()
        return [w for e, peers in self._needs if (w := self.link_wait(e, peers, names)) is not None]

    def ready(self) -> bool:
        return not self.unmatched()

    def wait_until_acknowledged(self, publishers, seconds: float | None = None) -> list[str]:
        """Wait (``seconds`` in all) until every reliable reader has acknowledged everything each of
        ``publishers`` sent; warn naming the topics still unacknowledged, and return them.

        A sample the transport dropped (a reader's shared-memory queue full while its process was
        descheduled) is resent only after the reader hears the writer's next heartbeat, every 3 s
        in Fast DDS; a reliable reader holds back everything after the gap until then. A writer
        gone sooner takes the repair with it: fresh-clone run 35's recorder lost the last 78
        states of a fish on three topics at once when their nodes waited 1 s."""
        from rclpy.duration import Duration

        seconds = ACK_WAIT_S if seconds is None else seconds
        deadline = time.monotonic() + seconds
        late = []
        for pub in publishers:
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                late.append(pub.topic_name)
        if late:
            self.get_logger().warning(f"not acknowledged by every reader within {seconds:g} s: {', '.join(late)} "
                                      "(a recorder may miss their last messages)")
        return late
