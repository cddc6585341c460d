"""The composed process (nodes/composed.py, ``run_stack.py --composed``): every node in one process.

Its equality with separate processes and with evaluate on every protocol is test_graph's (the
``composed`` stack there); here: a node that fails in it is named (a callback that raises, a node
that ends with an exit code, one that refuses to start), its output is split into each node's log,
and its node table covers every node the supervisor may start.
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from graph_domains import fresh_domain

ROOT = Path(__file__).resolve().parents[1]


def test_every_node_the_supervisor_starts_has_its_class():
    from robofish_ros.nodes import GRAPH_NODES, VIEWER_NODES
    from robofish_ros.nodes import composed

    assert set(composed.NODE_CLASSES) == set(GRAPH_NODES) | set(VIEWER_NODES)
    for node in composed.NODE_CLASSES:
        cls = composed.node_class(node)
        assert cls.__module__ == f"robofish_ros.nodes.{node}"


def test_a_persons_stop_reaches_the_nodes_as_sigint_and_a_failure_stop_as_sigterm(monkeypatch):
    """Stack.shutdown: after Ctrl-C / SIGTERM to the supervisor its nodes get SIGINT (each then waits for its
    readers: the separate ones' grace covers that wait), after a failure SIGTERM (nothing waits for a reader
    that may be the dead node); the composed process first, the recorder last, always SIGTERM."""
    import signal as sig

    from robofish_ros.apps import stack as stack_mod
    from robofish_ros.nodes import ACK_WAIT_S

    for interrupted, want in ((sig.SIGINT, sig.SIGINT), (sig.SIGTERM, sig.SIGINT), (0, sig.SIGTERM)):
        st = stack_mod.Stack.__new__(stack_mod.Stack)  # no domain claimed, no process started
        st.interrupted = interrupted
        st.children = {n: None for n in (stack_mod.COMPOSED, "policy", "recorder")}
        st.log_splitter = type("Splitter", (), {"join": lambda self: None})()
        calls = []
        monkeypatch.setattr(st, "stop", lambda names, grace=stack_mod.GRACE_S, sig=sig.SIGTERM: calls.append(
            (names, grace, sig)), raising=False)
        st.shutdown()
        assert [c[0] for c in calls] == [[stack_mod.COMPOSED], ["policy"], ["recorder"]]
        assert calls[0][2] == calls[1][2] == want and calls[2][2] == sig.SIGTERM, (interrupted, calls)
        assert calls[1][1] == stack_mod.GRACE_S + (ACK_WAIT_S if interrupted else 0.0)


def test_only_listeners_run_apart_and_only_beside_a_composed_process():
    """StackConfig.apart: the recorder (and the bridge, with a live view) in a process each, the rest in the
    composed one, the recorder first; anything else refused naming the node and what may run apart."""
    from robofish_ros.apps.stack import StackConfig

    inside, apart = StackConfig(composed=True, apart=("recorder",)).composed_processes()
    assert apart == [("recorder", "recorder", "/")]
    assert [s[1] for s in inside] == ["fish_dynamics", "cpg", "current_source", "range_sensor", "policy",
                                      "episode_manager"]
    assert StackConfig(composed=True, foxglove_port=0, apart=("foxglove_bridge",)).composed_processes()[1] == [
        ("foxglove_bridge", "foxglove_bridge", "/")]
    for kwargs, words in [({"composed": True, "apart": ("policy",)}, "apart policy: only recorder or foxglove_bridge"),
                          ({"apart": ("recorder",)}, "apart recorder: needs composed"),
                          ({"composed": True, "apart": ("foxglove_bridge",)}, "needs foxglove_port")]:
        with pytest.raises(ValueError, match=words):
            StackConfig(**kwargs)


@pytest.mark.parametrize("text", ["cpg", "cpg=cpg", "cpg=cpg@tank", "=cpg@/", "cpg=nonode@/"])
def test_a_node_spec_out_of_shape_is_refused(text):
    import argparse

    from robofish_ros.nodes.composed import _spec

    with pytest.raises(argparse.ArgumentTypeError, match="KEY=NODE@/NAMESPACE"):
        _spec(text)
    assert _spec("fish1.cpg=cpg@/tank/fish1") == ("fish1.cpg", "cpg", "/tank/fish1")


def test_the_log_splitter_gives_each_node_its_own_lines(tmp_path):
    from robofish_ros.apps.stack import LogSplitter

    text = ("[INFO] [1.5] [tank.cpg]: up\n"
            "[INFO] [1.6] [tank.recorder]: closed bag b: 3 messages on 2 topics\n"
            "  /odom: 2\n"
            "[WARN] [1.7] [tank.fish1.cpg]: late\n"
            "[INFO] [1.8] [someone.else]: not ours\n"
            "  nor this line\n"
            "Traceback (most recent call last):\n"
            "  File x\n"
            "composed: node cpg raised ValueError: planted (exit code 1)\n")
    split = LogSplitter(io.StringIO(text), tmp_path / "composed.log", tmp_path,
                        {"tank.cpg": "cpg", "tank.recorder": "recorder", "tank.fish1.cpg": "fish1.cpg"})
    split.join()
    assert (tmp_path / "composed.log").read_text() == text
    assert (tmp_path / "cpg.log").read_text() == "[INFO] [1.5] [tank.cpg]: up\n"
    assert (tmp_path / "recorder.log").read_text() == ("[INFO] [1.6] [tank.recorder]: closed bag b: 3 messages on "
                                                       "2 topics\n  /odom: 2\n")
    assert (tmp_path / "fish1.cpg.log").read_text() == "[WARN] [1.7] [tank.fish1.cpg]: late\n"
    assert split.failure() == "node cpg raised ValueError: planted (exit code 1)"
    assert split.tail(2) == ["  File x", "composed: node cpg raised ValueError: planted (exit code 1)"]


@pytest.fixture
def ros(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", fresh_domain())
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy

    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    yield rclpy
    rclpy.try_shutdown()


def _planted(rclpy, fault: str):
    """A composition of two plain nodes; the second fails after a few timer ticks: ``raise`` in its
    callback, or ``exit`` (ends with exit code 3, as the manager does on a stall)."""
    from rclpy.node import Node

    from robofish_ros.nodes.composed import Composition

    class Ticker(Node):
        def __init__(self, name, fails):
            super().__init__(name)
            self.done, self.exit_code, self.ticks, self.closed = False, 0, 0, False
            self.create_timer(0.01, self.tick)
            self.fails = fails

        def tick(self):
            self.ticks += 1
            if self.fails and self.ticks == 3:
                if fault == "raise":
                    raise ValueError("planted")
                self.exit_code, self.done = 3, True

        def poll(self):
            return None

        def close(self):
            self.closed = True

    class Planted(Composition):
        def build(self):
            self.nodes = {"calm": Ticker("calm", False), "faulty": Ticker("faulty", True)}
            self.kind = {"calm": "cpg", "faulty": "policy"}

    return Planted([], "")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("fault, code, words", [("raise", 1, "raised ValueError: planted"), ("exit", 3, "ended")])
def test_a_node_that_fails_stops_the_run_and_is_named(ros, capfd, fault, code, words):
    from robofish_ros.nodes.composed import serve

    comp = _planted(ros, fault)
    assert serve(comp) == code
    err = capfd.readouterr().err
    assert f"composed: node faulty {words} (exit code {code})" in err, err[-2000:]
    assert "composed: node calm" not in err
    assert all(n.closed for n in comp.nodes.values())  # every node closed, the one that failed too


@pytest.mark.timeout(120)
def test_run_stack_composed_names_a_node_that_refuses_to_start(tmp_path):
    """A parameter outside its descriptor's range: the node raises while it starts, as it does in a process of
    its own; the run stops at once, the supervisor names the node, the others are not blamed."""
    env = dict(os.environ, ROS_DOMAIN_ID=fresh_domain(), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--composed", "--episodes", "1",
                        "--set", "current_source.speed=7.0", "--out", str(tmp_path / "run")], env=env,
                       capture_output=True, text=True, timeout=100)
    assert r.returncode != 0
    assert "run_stack: node current_source raised InvalidParameterValueException while starting" in r.stderr, \
        r.stderr[-2000:]
    assert "out of range" in r.stderr
    logs = tmp_path / "run" / "logs"
    assert "InvalidParameterValueException" in (logs / "composed.log").read_text()


def test_the_profile_splits_a_period_by_hand():
    """Profile.result: the executor is the spin time less the callbacks' and the publishing's; per period."""
    from robofish_ros.nodes.composed import Profile

    p = Profile()
    p.spin_s, p.poll_s, p.spins = 1.0, 0.1, 40
    p.publish_s.update({"/a": 0.2, "/b": 0.1})
    p.publish_n.update({"/a": 20, "/b": 10})
    p.callback_s.update({"cpg": 0.3})
    p.callback_n.update({"cpg": 30})
    r = p.result(periods=10)
    assert r["ms_per_period"] == pytest.approx({"publish": 30.0, "callbacks": 30.0, "polls": 10.0, "executor": 40.0})
    assert r["messages_per_period"] == {"/a": 2.0, "/b": 1.0} and r["callbacks_per_period"] == {"cpg": 3.0}
    assert r["executor_spins_per_period"] == 4.0


@pytest.mark.timeout(60)
def test_the_profile_times_callbacks_less_their_publishing_and_keeps_their_arity(ros):
    """A callback that publishes: its publish counted once, on its topic, and not in the callback's time; a
    callback of two parameters still gets rclpy's MessageInfo, one of one parameter the message alone (on the
    SingleThreadedExecutor: the EventsExecutor of rclpy 7.1.6 raises SystemError for a MessageInfo callback,
    which is why no node of the graph takes one)."""
    import time

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    from robofish_ros.nodes.composed import Profile

    prof = Profile()
    prof.install()
    try:
        node, reader = Node("profiled"), Node("reader")
        out = node.create_publisher(String, "profiled/out", 10)
        inp = node.create_publisher(String, "profiled/in", 10)
        got, spent = [], {"total": 0.0, "publish": 0.0}

        def relay(msg):
            t0 = time.perf_counter()
            time.sleep(0.001)
            t1 = time.perf_counter()
            out.publish(msg)
            t2 = time.perf_counter()
            spent["publish"] += t2 - t1
            spent["total"] += t2 - t0

        def with_info(msg, info):
            got.append(info)

        node.create_subscription(String, "profiled/in", relay, 10)
        reader.create_subscription(String, "profiled/out", with_info, 10)
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        ex.add_node(reader)
        prof.active = True
        end = time.monotonic() + 20
        while not got and time.monotonic() < end:
            inp.publish(String(data="x" * 500_000))  # a publish that takes a while
            for _ in range(5):
                ex.spin_once(timeout_sec=0.05)
        node.destroy_node()
        reader.destroy_node()
    finally:
        prof.uninstall()
    assert got and "source_timestamp" in got[0]  # a MessageInfo (a dict in rclpy), not the message
    assert prof.publish_n["/profiled/out"] == prof.callback_n["profiled"] >= 1
    # the relay's time less its publishing (what the test measured inside it), to within a fraction of a publish
    want = spent["total"] - spent["publish"]
    assert abs(prof.callback_s["profiled"] - want) < 0.5 * spent["publish"]


@pytest.mark.timeout(120)
def test_the_ring_probe_measures_a_lap():
    from robofish_ros.apps.ring_probe import ring_ms_per_lap

    ms = ring_ms_per_lap(procs=2, laps=50, timeout=90)
    assert ms is not None and 0.0 < ms < 1000.0


@pytest.mark.timeout(60)
def test_the_nodes_on_clock_time_share_one_clock_subscription(ros):
    """SharedClock: of three nodes on /clock time and one on wall time, one /clock subscription is left in the
    process; a /clock message sets the three clocks; the wall-time node keeps its own time; each node's
    use_sim_time turns only its own clock off /clock time and back, the first node's (the subscription's) too."""
    from builtin_interfaces.msg import Time
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from robofish_ros.nodes.composed import SharedClock

    sim = [Node(f"sim{i}", parameter_overrides=[Parameter("use_sim_time", value=True)]) for i in range(3)]
    wall = Node("wall")
    source = Node("source")
    try:
        shared = SharedClock([wall, *sim])
        assert len(shared.clocks) == 3
        pub = source.create_publisher(Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        ex = ros.executors.SingleThreadedExecutor()
        for n in (*sim, wall, source):
            ex.add_node(n)

        def publish_until(sec, nodes):
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                pub.publish(Clock(clock=Time(sec=sec, nanosec=5)))
                ex.spin_once(timeout_sec=0.05)
                if all(n.get_clock().now().nanoseconds == sec * 10**9 + 5 for n in nodes):
                    return True
            return False

        def on_wall_time(node):
            return node.get_clock().now().nanoseconds > 10**18  # s since 1970, not /clock's few seconds

        assert publish_until(7, sim)
        subscribers = [i.node_name for i in source.get_subscriptions_info_by_topic("/clock")]
        assert subscribers == ["sim0"], subscribers  # one subscription for the three
        assert on_wall_time(wall)
        for off in (sim[0], sim[2]):  # the node the subscription is on, and another
            off.set_parameters([Parameter("use_sim_time", value=False)])
            others = [n for n in sim if n is not off]
            assert publish_until(8 + sim.index(off), others) and on_wall_time(off)
            off.set_parameters([Parameter("use_sim_time", value=True)])
            assert publish_until(20 + sim.index(off), sim)
        assert [i.node_name for i in source.get_subscriptions_info_by_topic("/clock")] == ["sim0"]
    finally:
        for n in (*sim, wall, source):
            n.destroy_node()
