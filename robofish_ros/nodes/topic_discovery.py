"""Every topic of the graph as it appears, subscribed raw: what the recorder and the Foxglove bridge share.

Like ``ros2 bag record``: the graph API is asked for topics (the caller's timer decides how often);
a topic is taken once a publisher offers its QoS (subscribers alone say nothing about what will be
sent), when it carries exactly one type and that type's Python class is installed. The caller says
which names it wants and what to do with each new topic (``subscribe`` it raw, ``take`` it to
subscribe later, on demand, or ``skip`` it with a reason logged once).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def message_class(msgtype: str):
    """``pkg/msg/Name`` -> the generated Python class (ImportError/AttributeError when not installed)."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/"))


def latched(offered) -> bool:
    """Every publisher transient local: late joiners get the newest messages."""
    offered = list(offered)
    return bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)


def matching_qos(offered, depth: int, *, best_effort: bool = False) -> QoSProfile:
    """rosbag2's adaptation to the offers: reliable only if every publisher is (never when
    ``best_effort``: such a reader costs a reliable writer no acknowledgements and never holds it
    back), transient local when all offer it (so latched messages arrive)."""
    offered = list(offered)
    reliable = not best_effort and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched(offered) else DurabilityPolicy.VOLATILE)


@dataclass
class FoundTopic:
    name: str
    type: str       # pkg/msg/Name
    offered: list   # the publishers' QoS profiles
    cls: type       # the message class (for the raw subscription's type support)


class TopicDiscovery:
    """New topics of ``node``'s graph, each reported once; ``wanted(name)`` filters by name."""

    def __init__(self, node, wanted=lambda name: True):
        self.node = node
        self.wanted = wanted
        self.subscriptions: dict[str, object] = {}
        self.taken: dict[str, FoundTopic] = {}  # accepted without a subscription yet (subscribed on demand)
        self.skipped: set[str] = set()

    def new_topics(self) -> list[FoundTopic]:
        """Topics neither subscribed nor skipped yet that now have a publisher and one installed type."""
        found = []
        for topic, types in self.node.get_topic_names_and_types():
            if (topic in self.subscriptions or topic in self.taken or topic in self.skipped or hidden(topic)
                    or not self.wanted(topic)):
                continue
            if len(types) != 1:
                self.skip(topic, f"{topic} carries several types ({', '.join(types)}); not taken")
                continue
            offered = [i.qos_profile for i in self.node.get_publishers_info_by_topic(topic)]
            if not offered:
                continue  # subscribers only, so far: taken once a publisher offers its QoS
            try:
                cls = message_class(types[0])
            except (ImportError, AttributeError, ValueError):
                self.skip(topic, f"{topic}: message type {types[0]} is not installed here; not taken")
                continue
            found.append(FoundTopic(topic, types[0], offered, cls))
        return found

    def subscribe(self, found: FoundTopic, callback, qos: QoSProfile):
        """A raw subscription (``callback(serialized bytes)``), no deserialization."""
        sub = self.node.create_subscription(found.cls, found.name, callback, qos, raw=True)
        self.subscriptions[found.name] = sub
        return sub

    def take(self, found: FoundTopic) -> None:
        """Accept ``found`` without subscribing (it is not reported again); ``subscribe`` it later."""
        self.taken[found.name] = found

    def unsubscribe(self, topic: str) -> None:
        """Destroy ``topic``'s subscription (if any); a taken topic stays taken."""
        sub = self.subscriptions.pop(topic, None)
        if sub is not None:
            self.node.destroy_subscription(sub)

    def skip(self, topic: str, text: str) -> None:
        """Never take ``topic``; ``text`` is logged once."""
        self.skipped.add(topic)
        self.node.get_logger().warning(text)

    def close(self) -> None:
        for sub in self.subscriptions.values():
            self.node.destroy_subscription(sub)
        self.subscriptions.clear()
