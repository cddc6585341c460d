"""The recorder node against a talker, each in its own process on an isolated DDS domain.

SIGTERM: the bag is finalised and holds exactly what was published after the recorder subscribed
(odometry, a latched string, /tf derived), stamped in sim time. SIGKILL: ``recover`` completes it.
Run as a script (``python test/test_recorder.py talker N``) this file is the talker.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from graph_domains import fresh_domain

HERE = Path(__file__).resolve()
ROOT = HERE.parent.parent
CLOCK0_NS = 1_000_000_000_000  # the talker's sim time starts at 1000 s
DT_NS = 10_000_000


# ---------------------------------------------------------------------------------------- talker
def talker(n: int) -> int:
    """Latched std_msgs/String once; once /recorder/status lists /odom and the recorder has matched it:
    n odometry messages (10 ms apart, /clock before each) if n > 0, else odometry until stopped.
    Prints the recorder's status messages and what it published."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    stop = {"sig": 0}
    signal.signal(signal.SIGTERM, lambda s, f: stop.update(sig=s))
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("talker")
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    data = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    pub_latched = node.create_publisher(String, "/latched", latched)
    pub_odom = node.create_publisher(Odometry, "/odom", data)
    pub_clock = node.create_publisher(Clock, "/clock", data)
    pub_latched.publish(String(data="scenario"))
    status = {}

    def on_status(msg):
        status.update(json.loads(msg.data))
        print("status " + msg.data, flush=True)

    node.create_subscription(String, "/recorder/status", on_status, latched)

    def tick(t_ns):
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(t_ns, 1_000_000_000)
        pub_clock.publish(c)

    tick(CLOCK0_NS)
    t_next = time.monotonic()
    while not stop["sig"] and ("/odom" not in status.get("topics", ()) or pub_odom.get_subscription_count() == 0):
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() > t_next:  # a slow /clock before the run so the recorder has sim time
            tick(CLOCK0_NS)
            t_next += 0.1
    i = 0
    while not stop["sig"] and (n <= 0 or i < n):
        t_ns = CLOCK0_NS + (i + 1) * DT_NS
        tick(t_ns)
        m = Odometry()
        m.header.frame_id, m.child_frame_id = "world", "base_link"
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
        m.pose.pose.position.x, m.pose.pose.position.y = float(i), 0.5 * i
        m.pose.pose.orientation.w = 1.0
        m.twist.twist.linear.x = float(time.time())  # wall time of publication, for the SIGKILL check
        pub_odom.publish(m)
        i += 1
        print(f"published {i}", flush=True)
        rclpy.spin_once(node, timeout_sec=0.0)
        time.sleep(0.01)
    print(f"done {i}", flush=True)
    while not stop["sig"]:  # stay: the latched message must outlive the recording
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__" and len(sys.argv) > 1 and sys.argv[1] == "talker":
    sys.exit(talker(int(sys.argv[2])))


# ----------------------------------------------------------------------------------------- tests
from robofish_ros.bag import BagError, check_bag, open_bag, recover  # noqa: E402

EXCLUDE = "^/(rosout|parameter_events)$"


@pytest.fixture
def procs():
    """Start processes on a DDS domain of this test's own; whatever is left is stopped at the end."""
    domain = fresh_domain([d for d in range(1, 102) if not 71 <= d <= 80])
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    started = []

    def start(args, log):
        p = subprocess.Popen([sys.executable, *args], stdout=open(log, "w"), stderr=subprocess.STDOUT,
                             env=env, cwd=ROOT)
        started.append(p)
        return p

    yield start
    for p in started:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in started:
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def recorder_args(bag, *params):
    args = ["-m", "robofish_ros.nodes.recorder", "--ros-args", "-p", f"bag:={bag}", "-p", f"exclude:={EXCLUDE}"]
    for p in params:
        args += ["-p", p]
    return args


def wait_for(path: Path, text: str, timeout: float, proc=None) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        out = path.read_text() if path.exists() else ""
        if text in out:
            return out
        if proc is not None and proc.poll() is not None:
            break
        time.sleep(0.05)
    raise AssertionError(f"{text!r} not in {path.name} within {timeout} s:\n{path.read_text()[-2000:]}")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigterm_finalises_complete_bag(tmp_path, procs, storage):
    bag = tmp_path / "bag"
    rec_log, talk_log = tmp_path / "recorder.log", tmp_path / "talker.log"
    talker_p = procs([str(HERE), "talker", "100"], talk_log)
    rec = procs(recorder_args(bag, f"storage:={storage}", "use_sim_time:=true"), rec_log)
    wait_for(talk_log, "done 100", 30, talker_p)
    time.sleep(0.5)  # the last messages in flight
    rec.send_signal(signal.SIGTERM)
    assert rec.wait(timeout=15) == 0
    log = rec_log.read_text()
    assert f"recording into {bag}" in log and "closed bag" in log and "  /odom: 100" in log
    assert "recording 3 topics: /clock, /latched, /odom" in log
    status = [json.loads(line[7:]) for line in talk_log.read_text().splitlines() if line.startswith("status ")]
    assert status[-1]["state"] == "closed" and status[-1]["counts"]["/odom"] == 100
    assert any("/odom" in s["topics"] and s["state"] == "recording" for s in status)

    info = check_bag(bag)  # finalised: no recovery needed
    assert info.storage == storage
    assert {k: info.counts[k] for k in ("/odom", "/tf", "/latched")} == {"/odom": 100, "/tf": 100, "/latched": 1}
    assert info.counts["/clock"] >= 100 and "/recorder/status" not in info.topics
    assert info.topics["/latched"].offered_qos_profiles[0]["durability"] == "transient_local"
    assert info.topics["/odom"].offered_qos_profiles[0]["reliability"] == "reliable"
    with open_bag(bag) as b:
        odom = list(b.messages("/odom"))
        tf = list(b.messages("/tf"))
        latched = list(b.messages("/latched"))
    assert [m.pose.pose.position.x for _, _, m in odom] == [float(i) for i in range(100)]
    times = [t for _, t, _ in odom]
    assert times == sorted(times) and CLOCK0_NS < times[0] and times[-1] <= CLOCK0_NS + 101 * DT_NS  # sim time
    assert latched[0][2].data == "scenario" and latched[0][1] >= CLOCK0_NS
    tr = [m.transforms[0] for _, _, m in tf]
    assert [(x.header.frame_id, x.child_frame_id) for x in tr[:1]] == [("world", "base_link")]
    assert [x.transform.translation.y for x in tr] == [0.5 * i for i in range(100)]
    assert recover(bag).action == "none"


@pytest.mark.timeout(60)
def test_sigkill_then_recover(tmp_path, procs):
    bag = tmp_path / "bag"
    rec_log, talk_log = tmp_path / "recorder.log", tmp_path / "talker.log"
    procs([str(HERE), "talker", "0"], talk_log)
    rec = procs(recorder_args(bag), rec_log)
    wait_for(talk_log, "published 100\n", 30, rec)
    time.sleep(1.0)
    rec.send_signal(signal.SIGKILL)
    t_kill = time.time()
    rec.wait(timeout=5)
    with pytest.raises(BagError, match="recover"):
        check_bag(bag)
    rep = recover(bag)
    assert rep.action == "rewritten" and "recovered" in str(rep)
    info = check_bag(bag)
    assert info.counts["/odom"] >= 50 and abs(info.counts["/tf"] - info.counts["/odom"]) <= 1
    with open_bag(bag) as b:
        odom = [m for _, _, m in b.messages("/odom")]
    xs = [m.pose.pose.position.x for m in odom]
    assert xs == [xs[0] + i for i in range(len(xs))]  # no hole
    assert t_kill - odom[-1].twist.twist.linear.x < 1.0  # at most ~1 s lost
    assert recover(bag).action == "none"


@pytest.mark.timeout(30)
def test_refuses_non_empty_bag_folder(tmp_path, procs):
    bag = tmp_path / "old"
    bag.mkdir()
    (bag / "keep.txt").write_text("x")
    rec = procs(recorder_args(bag), tmp_path / "recorder.log")
    assert rec.wait(timeout=20) == 2
    assert "not empty; not overwriting" in (tmp_path / "recorder.log").read_text()
    assert [p.name for p in bag.iterdir()] == ["keep.txt"]


def test_subscription_qos_follows_the_offers():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from robofish_ros.nodes.recorder import hidden, message_class, subscription_qos

    rel_latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
    q = subscription_qos([rel_latched])
    assert (q.reliability, q.durability) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    q = subscription_qos([rel_latched, best_effort])  # one best-effort publisher: a reliable reader would miss it
    assert (q.reliability, q.durability) == (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
    assert message_class("nav_msgs/msg/Odometry").__name__ == "Odometry"
    assert hidden("/_ros2cli/x") and not hidden("/cpg/state")
