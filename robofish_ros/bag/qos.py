"""Whether two QoS profiles can match, as DDS decides it, from what a graph query reports.

A profile an endpoint was created with leaves deadline, liveliness and its lease unset (0), where the
graph reports another participant's as infinite (``INFINITE_NS``): rclpy's ``qos_check_compatible`` reads
the two as a mismatch and calls every pair incompatible. :func:`compatible` reads both as "none". It is
what ``ros2 bag play`` waits for before its first message and what a node's links wait for before an
episode starts (nodes/links.py).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, LivelinessPolicy, ReliabilityPolicy

INFINITE_NS = 2**63 - 1  # a Duration the graph reports as "infinite" (rmw's RMW_DURATION_INFINITE)


def _ns(duration) -> float:
    """A deadline or lease in ns; unset (0) and infinite alike are no bound."""
    n = duration.nanoseconds
    return float("inf") if n in (0, INFINITE_NS) else n


def _liveliness(policy) -> int:
    """AUTOMATIC < MANUAL_BY_TOPIC (what a writer offers must be at least what a reader asks)."""
    return 1 if policy == LivelinessPolicy.MANUAL_BY_TOPIC else 0


def compatible(mine, theirs, publisher: bool) -> bool:
    """Whether an endpoint of QoS ``mine`` (a publisher's when ``publisher``) can match one of QoS ``theirs``
    (a graph entry's): the writer's reliability, durability and liveliness at least what the reader asks,
    its deadline and liveliness lease no longer."""
    pub, sub = (mine, theirs) if publisher else (theirs, mine)
    if pub.reliability == ReliabilityPolicy.BEST_EFFORT and sub.reliability == ReliabilityPolicy.RELIABLE:
        return False
    if pub.durability == DurabilityPolicy.VOLATILE and sub.durability == DurabilityPolicy.TRANSIENT_LOCAL:
        return False
    if _liveliness(pub.liveliness) < _liveliness(sub.liveliness):
        return False
    return _ns(pub.deadline) <= _ns(sub.deadline) and _ns(pub.liveliness_lease_duration) <= _ns(sub.liveliness_lease_duration)
