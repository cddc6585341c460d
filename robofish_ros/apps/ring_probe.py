"""The host's speed for ROS messaging, measured beside a benchmark: rclpy processes in a ring.

``procs`` processes (one rclpy node each, EventsExecutor, reliable depth 10, localhost discovery on
a domain of their own) pass one std_msgs/Float64MultiArray of 160 doubles around the ring;
:func:`ring_ms_per_lap` gives the wall milliseconds of one lap (``procs`` hops). On this kind of
machine the figure moves about 3x within an hour with the host's load, so a speed figure of the
graph means something only with this one beside it, taken in the same minutes.

A member is ``python -m robofish_ros.apps.ring_probe --member I --procs N --laps L``; member 0
prints ``ms_per_lap X`` and the ring stops.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from ..evaluation.results_schema import RING_PROBE_KEY, RING_PROBE_PROCS

PAYLOAD = 160  # doubles per message: the size of the graph's stage commands
#: the ring's processes (hops a lap) by default, and the key a benchmark's JSON gives its figure under
PROCS, RESULT_KEY = RING_PROBE_PROCS, RING_PROBE_KEY


def _member(i: int, n: int, laps: int) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    rclpy.init()
    node = rclpy.create_node(f"ring_probe_{i}")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
    pub = node.create_publisher(Float64MultiArray, f"ring_probe/hop{(i + 1) % n}", qos)
    state = {"laps": 0, "t0": 0.0, "done": False}

    def on_message(m):
        if i == 0:
            state["laps"] += 1
            if state["laps"] == 1:
                state["t0"] = time.perf_counter()
            elif state["laps"] > laps:
                print(f"ms_per_lap {1e3 * (time.perf_counter() - state['t0']) / laps:.4f}", flush=True)
                state["done"] = True
                return
        pub.publish(m)

    node.create_subscription(Float64MultiArray, f"ring_probe/hop{i}", on_message, qos)
    ex = EventsExecutor()
    ex.add_node(node)
    try:
        if i == 0:  # the first message once the whole ring is matched
            end = time.monotonic() + 30
            while pub.get_subscription_count() < 1 or node.count_publishers(f"ring_probe/hop{i}") < 1:
                ex.spin_once(timeout_sec=0.05)
                if time.monotonic() > end:
                    return 1
            time.sleep(1.0)
            pub.publish(Float64MultiArray(data=[0.0] * PAYLOAD))
        while not state["done"]:
            ex.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return 0


def ring_ms_per_lap(procs: int = PROCS, laps: int = 2000, timeout: float = 90.0) -> float | None:
    """Milliseconds per lap of ``procs`` hops, or None when the ring did not finish within ``timeout``."""
    from ..files.domains import claim_domain

    claim = claim_domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(claim.domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [sys.executable, "-m", __name__, "--procs", str(procs), "--laps", str(laps)]
    others = [subprocess.Popen(cmd + ["--member", str(i)], env=env, stdout=subprocess.DEVNULL)
              for i in range(1, procs)]
    head = subprocess.Popen(cmd + ["--member", "0"], env=env, stdout=subprocess.PIPE, text=True)
    try:
        out, _ = head.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        out = ""
    finally:
        for p in [head, *others]:
            if p.poll() is None:
                p.terminate()
        for p in [head, *others]:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
        claim.release()
    for line in (out or "").splitlines():
        if line.startswith("ms_per_lap "):
            return float(line.split()[1])
    return None


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--member", type=int, required=True)
    ap.add_argument("--procs", type=int, required=True)
    ap.add_argument("--laps", type=int, required=True)
    a = ap.parse_args()
    sys.exit(_member(a.member, a.procs, a.laps))
