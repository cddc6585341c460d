"""A node of the loop acknowledges an episode start only once every link it needs is matched from
its own end: its outputs with their readers and its inputs with their writers.

DDS matches the two ends of a link on their own: a writer may see its reader (and send) before the
reader has seen the writer. Fresh-clone run 34 stalled at t = 0 with fish_dynamics holding no
forecast that current_source had sent (and the recorder had recorded), right after start-up, when
only the writers' ends were checked. These tests run a node in this process, beside a peer node
that plays the rest of the graph, and watch ``ready()`` (what the acknowledgement waits for).
"""

import contextlib
import os
import time

import pytest

from graph_domains import fresh_domain


@contextlib.contextmanager
def ros_on_a_domain(args=()):
    """rclpy initialised (with ``args``) on a domain of its own; a peer node; every node in the list
    destroyed after."""
    import rclpy

    from robofish_ros.files.procs import environ_set

    with environ_set({"ROS_DOMAIN_ID": fresh_domain(), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}):
        rclpy.init(args=list(args), signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        peer = rclpy.create_node("peer_of_the_test")
        nodes = [peer]
        try:
            yield rclpy, peer, nodes
        finally:
            for n in nodes:
                n.destroy_node()
            rclpy.try_shutdown()


@pytest.fixture()
def ros():
    with ros_on_a_domain() as r:
        yield r


def spin_until(rclpy, nodes, cond, seconds=15.0):
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor()
    for n in nodes:
        ex.add_node(n)
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end and not cond():
            ex.spin_once(timeout_sec=0.02)
        return cond()
    finally:
        for n in nodes:
            ex.remove_node(n)
        ex.shutdown()


@pytest.mark.timeout(90)
def test_fish_dynamics_waits_for_its_inputs_not_only_its_readers(ros):
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray

    from robofish_ros.nodes import common
    from robofish_ros.nodes.fish_dynamics import FishDynamics

    rclpy, peer, nodes = ros
    node = FishDynamics()
    nodes.append(node)
    # every reader of its outputs is there: the policy's odometry, four readers of the fish state
    # (manager, range sensor, current source, and the policy for the servos' measured angles)
    readers = [peer.create_subscription(Odometry, common.TOPIC_ODOM, lambda m: None, common.QOS_DATA)]
    readers += [peer.create_subscription(Float64MultiArray, common.TOPIC_FISH_STATE, lambda m: None, common.QOS_DATA)
                for _ in range(4)]
    assert spin_until(rclpy, nodes, lambda: node.odom_pub.get_subscription_count() >= 1
                      and node.state_pub.get_subscription_count() >= 4), "the readers never matched"
    assert not node.ready()  # its outputs are matched, its inputs have no writer
    waiting = node.unmatched()
    assert waiting == [f"/{common.TOPIC_STAGE_COMMANDS} (0 of 1 publishers matched)",
                       f"/{common.TOPIC_FORECAST} (0 of 1 publishers matched)"]

    peer.create_publisher(Float64MultiArray, common.TOPIC_STAGE_COMMANDS, common.QOS_DATA)
    assert spin_until(rclpy, nodes, lambda: len(node.unmatched()) == 1)
    assert not node.ready() and "forecast" in node.unmatched()[0]  # the current's writer is still missing
    peer.create_publisher(Float64MultiArray, common.TOPIC_FORECAST, common.QOS_DATA)
    assert spin_until(rclpy, nodes, node.ready), node.unmatched()


@pytest.mark.timeout(90)
@pytest.mark.parametrize("module,cls,inputs", [
    ("cpg", "CPGNode", {"cpg/modulation", "joint_commands", "episode/tick"}),
    ("current_source", "CurrentSource", {"episode/tick", "fish/state"}),
    ("range_sensor", "RangeSensorNode", {"fish/state"}),
    ("policy", "PolicyNode", {"episode/tick", "odom", "fish/state", "scan"}),
    ("episode_manager", "EpisodeManager", {"fish/state", "cpg/state", "scan"}),
])
def test_every_stepping_node_needs_a_writer_on_each_input_of_the_loop(ros, module, cls, inputs):
    import importlib

    rclpy, peer, nodes = ros
    node = getattr(importlib.import_module(f"robofish_ros.nodes.{module}"), cls)()
    nodes.append(node)
    # with nobody else on the domain, every need is unmatched: the inputs are those with no publisher yet
    want = {"/" + t for t in inputs}
    got = {w.split(" ")[0] for w in node.unmatched() if "publishers matched" in w}
    assert got == want
    assert not node.ready()


def start_event(episode=0, **nodes):
    """An episode's start as the manager sends it, naming the fish's nodes in full (roles -> names)."""
    import json

    from std_msgs.msg import String

    return String(data=json.dumps({"event": "start", "run": "r", "episode": episode, "nodes": nodes}))


@pytest.mark.timeout(90)
def test_a_link_waits_for_its_named_peer_not_for_any_reader(ros):
    """The CI run of e21c05a stalled at t = 0: the policy's command writer counted two readers (the CPG
    node's and the recorder's), while the manager reads the commands too; matched with the manager and the
    recorder it acknowledged, the CPG node's reader not yet matched from its side, and the first command
    was lost. A reader of another node (here a peer's, as a `ros2 topic echo` or a Foxglove client) does
    not stand in for the CPG node's; and every compatible reader the graph shows must be matched."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from robofish_ros.nodes import common
    from robofish_ros.nodes.policy import PolicyNode

    rclpy, peer, nodes = ros
    node = PolicyNode()
    nodes.append(node)
    node.join_graph()
    node._on_event(start_event(cpg="/cpg", episode_manager="/episode_manager", plant="/fish_dynamics",
                               range_sensor="/range_sensor"))

    def modulation_link():
        return [w for w in node.unmatched() if w.startswith("/" + common.TOPIC_MODULATION)]

    peer.create_subscription(Float64MultiArray, common.TOPIC_MODULATION, lambda m: None, common.QOS_DATA)
    assert spin_until(rclpy, nodes, lambda: node.mod_pub.get_subscription_count() >= 1)
    assert modulation_link() == [f"/{common.TOPIC_MODULATION} (1 of 1 subscriptions matched; /cpg not in the graph)"]
    # a reader that cannot match (it asks transient-local of a volatile writer) is never waited for
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    peer.create_subscription(Float64MultiArray, common.TOPIC_MODULATION, lambda m: None, latched)
    cpg = rclpy.create_node("cpg")
    nodes.append(cpg)
    cpg.create_subscription(Float64MultiArray, common.TOPIC_MODULATION, lambda m: None, common.QOS_DATA)
    assert spin_until(rclpy, nodes, lambda: not modulation_link()), modulation_link()
    assert node.mod_pub.get_subscription_count() == 2
    assert node.episode is None  # its other links (the tick, the fish's state, ...) still hold the start


@pytest.mark.timeout(90)
def test_a_fish_in_a_namespace_waits_for_its_own_peer_and_the_recorder_by_name(ros):
    """Several fish: the policy of /fish2 waits for /fish2/cpg, not for /fish1's CPG on a topic of the same
    relative name, and, when the run is recorded, for the recorder the start event names."""
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray

    from robofish_ros.nodes import common
    from robofish_ros.nodes.policy import PolicyNode

    rclpy, peer, nodes = ros
    node = PolicyNode(namespace="/fish2", parameter_overrides=[Parameter("recorded", value=True)])
    nodes.append(node)
    node.join_graph()
    node._on_event(start_event(cpg="/fish2/cpg", recorder="/recorder", episode_manager="/episode_manager",
                               plant="/fish2/fish_dynamics", range_sensor="/fish2/range_sensor"))
    topic = "/fish2/" + common.TOPIC_MODULATION

    def link():
        return [w for w in node.unmatched() if w.startswith(topic)]

    other = rclpy.create_node("cpg", namespace="/fish1")  # the other fish's CPG: another topic altogether
    recorder = rclpy.create_node("recorder")
    cpg = rclpy.create_node("cpg", namespace="/fish2")
    nodes += [other, recorder, cpg]
    other.create_subscription(Float64MultiArray, common.TOPIC_MODULATION, lambda m: None, common.QOS_DATA)
    cpg.create_subscription(Float64MultiArray, common.TOPIC_MODULATION, lambda m: None, common.QOS_DATA)
    assert spin_until(rclpy, nodes, lambda: node.mod_pub.get_subscription_count() >= 1)
    assert spin_until(rclpy, nodes, lambda: link() == [f"{topic} (1 of 2 subscriptions matched)"], 5), link()
    peer.create_subscription(Float64MultiArray, topic, lambda m: None, common.QOS_DATA)  # a reader, not the recorder
    assert spin_until(rclpy, nodes, lambda: link() == [f"{topic} (2 of 2 subscriptions matched; /recorder not in "
                                                       "the graph)"], 5), link()
    recorder.create_subscription(Float64MultiArray, topic, lambda m: None, common.QOS_DATA)
    assert spin_until(rclpy, nodes, lambda: not link()), link()


def test_which_readers_a_writer_of_the_loop_can_match():
    """bag.qos.compatible as DDS decides: a reader asking for more than the writer offers (reliability,
    durability, a deadline, a liveliness lease or kind) never matches and is not waited for; the graph's
    "infinite" bounds and a profile's unset ones are alike (rclpy's own check calls them a mismatch)."""
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    from robofish_ros.bag.qos import INFINITE_NS, compatible
    from robofish_ros.nodes import common

    w = common.QOS_DATA
    infinite = Duration(nanoseconds=INFINITE_NS)
    graph_default = QoSProfile(depth=0, deadline=infinite, liveliness=LivelinessPolicy.AUTOMATIC,
                               liveliness_lease_duration=infinite)
    assert compatible(w, graph_default, publisher=True) and compatible(w, QoSProfile(depth=10), publisher=True)
    assert compatible(w, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT), publisher=True)
    for asks in (dict(durability=DurabilityPolicy.TRANSIENT_LOCAL), dict(deadline=Duration(seconds=1)),
                 dict(liveliness_lease_duration=Duration(seconds=1)),
                 dict(liveliness=LivelinessPolicy.MANUAL_BY_TOPIC)):
        assert not compatible(w, QoSProfile(depth=10, **asks), publisher=True), asks
    # a subscription's side: a best-effort writer cannot serve a reliable reader, a reliable one serves all
    assert not compatible(w, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT), publisher=False)
    assert compatible(common.QOS_SENSOR, graph_default, publisher=False)
    offered = QoSProfile(depth=10, deadline=Duration(seconds=1))
    assert compatible(offered, QoSProfile(depth=10, deadline=Duration(seconds=2)), publisher=True)
    assert not compatible(offered, QoSProfile(depth=10, deadline=Duration(nanoseconds=10**8)), publisher=True)


@pytest.mark.timeout(60)
def test_a_start_sent_again_keeps_the_age_of_the_wait(ros):
    """The manager sends a start again every second while it misses acknowledgements; the node's wait
    keeps its age across them, so its 'links still waiting' warning comes after PENDING_WARN_S."""
    from robofish_ros.nodes.cpg import CPGNode

    rclpy, peer, nodes = ros
    node = CPGNode()
    nodes.append(node)
    node.join_graph()
    node._on_event(start_event(cpg="/cpg"))
    since = node._pending_since
    time.sleep(0.05)
    node._on_event(start_event(cpg="/cpg"))
    assert node._pending_start is not None and node._pending_since == since
    node._on_event(start_event(episode=1, cpg="/cpg"))  # another episode's start: a wait of its own
    assert node._pending_since > since


def test_the_links_module_runs_with_the_ros_tests():
    from conftest import GRAPH_MODULES

    assert os.path.splitext(os.path.basename(__file__))[0] in GRAPH_MODULES


@pytest.mark.timeout(60)
def test_a_whole_number_sets_a_float_parameter():
    """`-p max_speed:=3` (what `run_stack --set fish_dynamics.max_speed=3` passes) parses as an integer;
    rclpy alone refuses it for a float parameter."""
    from rclpy.parameter import Parameter

    from robofish_ros.nodes.fish_dynamics import FishDynamics

    with ros_on_a_domain(["--ros-args", "-p", "max_speed:=3", "-p", "physics_flags:=5"]) as (rclpy, peer, nodes):
        node = FishDynamics()
        nodes.append(node)
        assert node.max_speed == 3.0 and isinstance(node.max_speed, float)
        assert node.get_parameter("max_speed").type_ == Parameter.Type.DOUBLE
        assert node.flags == 5 and node.get_parameter("physics_flags").type_ == Parameter.Type.INTEGER


READER = """
import sys, time, rclpy
from std_msgs.msg import String
from robofish_ros.nodes import common
rclpy.init(args=[])
node = rclpy.create_node("slow_reader")
node.create_subscription(String, sys.argv[1], lambda m: None, common.QOS_DATA)
print("up", flush=True)
while True:
    rclpy.spin_once(node, timeout_sec=0.1)
"""


@pytest.mark.timeout(90)
def test_a_finished_node_waits_for_every_reader_to_acknowledge_and_names_what_was_not(monkeypatch):
    """A reader that cannot acknowledge (its process stopped, as a descheduled recorder is for a
    while) holds a finished node's exit up to ACK_WAIT_S, on any of its publishers, and the node names
    the topic; once the reader runs again, what was sent is acknowledged."""
    import signal
    import subprocess
    import sys

    from std_msgs.msg import String

    from robofish_ros import nodes
    from robofish_ros.nodes import common, links
    from robofish_ros.nodes.fish_dynamics import FishDynamics

    # the wait outlasts Fast DDS's heartbeat period (3 s), after which a dropped sample is resent
    assert nodes.ACK_WAIT_S > 3.0
    with ros_on_a_domain() as (rclpy, peer, nodes_):
        node = FishDynamics()
        nodes_.append(node)
        topic = "not_a_loop_topic"  # not one of the node's needs: every publisher counts
        pub = node.create_publisher(String, topic, common.QOS_DATA)
        reader = subprocess.Popen([sys.executable, "-c", READER, topic], stdout=subprocess.PIPE, text=True,
                                  env=dict(os.environ))
        try:
            assert reader.stdout.readline().strip() == "up"
            assert spin_until(rclpy, nodes_, lambda: pub.get_subscription_count() >= 1)
            reader.send_signal(signal.SIGSTOP)
            time.sleep(0.2)
            pub.publish(String(data="last words"))
            monkeypatch.setattr(links, "ACK_WAIT_S", 1.5)
            node.done = True
            t0 = time.monotonic()
            assert node.wait_until_acknowledged(node.publishers) == ["/" + topic]
            assert 1.4 <= time.monotonic() - t0 < 4.0
            t0 = time.monotonic()
            node.close()  # a finished run: the same wait, on every publisher
            assert 1.4 <= time.monotonic() - t0 < 4.0
            reader.send_signal(signal.SIGCONT)
            assert node.wait_until_acknowledged([pub], seconds=10.0) == []
        finally:
            reader.send_signal(signal.SIGCONT)
            reader.kill()
            reader.wait()
