"""The graph as the rest of ROS meets it: default-QoS goals from RViz and `ros2 topic pub`,
namespaced names through the `ros2` stand-in, and the README's topic table against the QoS the
nodes declare on a live graph.

One idle stack (an open-ended episode, 4x real time) runs in the namespace ``tank`` on a domain of
its own for the whole module; the tests talk to it as outside tools do.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from graph_domains import fresh_domain

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
NS = "/tank"
GOAL_RADIUS = 0.15  # config/tasks.yaml tasks.success.goal_radius (checked below)


def graph_env() -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = fresh_domain()
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture(scope="module")
def tank(tmp_path_factory):
    """(env, stack process) of an idle stack in /tank; stopped (Ctrl-C) after the module."""
    env = graph_env()
    out = tmp_path_factory.mktemp("interop") / "run"
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--idle", "--namespace", "tank",
                             "--real-time-factor", "4", "--out", str(out)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        r = ros2(env, "topic", "echo", f"{NS}/odom", "--once", timeout=120)
        assert r.returncode == 0, r.stderr[-2000:]
        yield env, proc, out
    finally:
        stop(proc)


def stop(proc):
    """Ctrl-C a stack (run_stack stops its nodes; a SIGKILL would orphan them); (stdout, stderr)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            return proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.communicate()


def ros2(env, *args, timeout=60):
    return subprocess.run([str(BIN / "ros2"), *args], env=env, capture_output=True, text=True, timeout=timeout)


class Client:
    """An rclpy node of the test on the stack's domain (as RViz or a user's script would be)."""

    def __init__(self, env):
        os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node("rviz_like_client", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def spin_until(self, cond, seconds: float) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if cond():
                return True
            self.ex.spin_once(timeout_sec=0.05)
        return cond()

    def close(self):
        self.node.destroy_node()
        self.ex.shutdown()
        self.rclpy.try_shutdown(context=self.ctx)


def _swims_to(client: Client, goal: tuple[float, float], seconds: float, within: float = GOAL_RADIUS) -> float:
    """Closest approach (m) of the fish to ``goal`` within ``seconds`` of wall time, read from odometry
    with the default QoS (as `ros2 topic echo` and RViz subscribe)."""
    from nav_msgs.msg import Odometry

    best = {"d": math.inf}

    def on_odom(m):
        best["d"] = min(best["d"], math.hypot(m.pose.pose.position.x - goal[0], m.pose.pose.position.y - goal[1]))

    sub = client.node.create_subscription(Odometry, f"{NS}/odom", on_odom, 10)
    client.spin_until(lambda: best["d"] <= within, seconds)
    client.node.destroy_subscription(sub)
    return best["d"]


def test_goal_radius_constant_matches_config():
    from robofish_ros.core import config

    assert config.default().num("tasks.success.goal_radius") == GOAL_RADIUS


@pytest.mark.timeout(180)
def test_goal_as_rviz_publishes_it_reaches_the_fish(tank):
    """RViz's "2D Goal Pose": PoseStamped in frame world, default QoS (reliable, volatile, depth 10)."""
    from geometry_msgs.msg import PoseStamped

    env, _, _ = tank
    client = Client(env)
    try:
        pub = client.node.create_publisher(PoseStamped, f"{NS}/goal_pose", 10)
        assert client.spin_until(lambda: pub.get_subscription_count() >= 2, 30), "no reader of a default-QoS goal"
        goal = PoseStamped()
        goal.header.frame_id = "world"
        goal.pose.position.x, goal.pose.position.y = 1.5, 2.5
        goal.pose.orientation.w = 1.0
        pub.publish(goal)
        assert _swims_to(client, (1.5, 2.5), 60) <= GOAL_RADIUS
        # the episode manager passed the goal on, latched: a reader that missed the click (a one-shot
        # writer sends at its first match) still gets it, as a late joiner does here
        from robofish_ros.nodes import common

        got = []
        late = client.node.create_subscription(PoseStamped, f"{NS}/goal_pose", got.append, common.QOS_LATCHED)
        assert client.spin_until(lambda: any(abs(m.pose.position.x - 1.5) < 1e-9 and abs(m.pose.position.y - 2.5) < 1e-9
                                             for m in got), 20), [(m.pose.position.x, m.pose.position.y) for m in got]
        client.node.destroy_subscription(late)
    finally:
        client.close()


@pytest.mark.timeout(180)
def test_goal_from_ros2_topic_pub_once_reaches_the_fish(tank):
    from rclpy.qos import QoSProfile

    from robofish_ros.bag.qos import compatible

    env, _, _ = tank
    client = Client(env)
    try:
        # as docs/running.md says to send one goal: -w N, N every reader a default-QoS writer can match (the
        # policy and the episode manager, and the recorder unless it subscribed transient local), since a
        # one-shot writer sends at its first matched reader and a volatile reader matched after it never gets
        # the sample (a loaded fresh-clone run: closest approach 1.40 m, the writer sent at its first reader);
        # --keep-alive 3: the default writer exits 0.1 s after its one sample, and a reader whose side of the
        # match was not complete yet loses it for good (another: closest 1.21 m)
        def matchable() -> int:
            return sum(compatible(QoSProfile(depth=10), i.qos_profile, publisher=True)
                       for i in client.node.get_subscriptions_info_by_topic(f"{NS}/goal_pose"))

        client.spin_until(lambda: matchable() >= 2, 20)  # this client's view of the graph fills in first
        n = matchable()
        assert n >= 2, [(i.node_name, i.qos_profile.durability)
                        for i in client.node.get_subscriptions_info_by_topic(f"{NS}/goal_pose")]
        r = ros2(env, "topic", "pub", "--once", "-w", str(n), "--keep-alive", "3", f"{NS}/goal_pose",
                 "geometry_msgs/msg/PoseStamped",
                 "{header: {frame_id: world}, pose: {position: {x: -1.0, y: 3.0}, orientation: {w: 1.0}}}", timeout=60)
        assert r.returncode == 0, r.stdout + r.stderr
        # what this checks is that the one message reached the policy: the fish, 2.5 m away and heading away
        # after the previous goal, turns and swims to it. An open-ended episode does not end at the goal, and a
        # fish that had to turn round first was seen to pass it at 0.25 m (fresh-clone run 13) and to circle it
        # at 0.41 m (a loaded CI run), so the bar is four goal radii: a goal lost on the way leaves the fish by
        # the previous goal, 2.5 m from this one. The RViz test, a goal ahead of the fish, keeps the goal radius
        closest = _swims_to(client, (-1.0, 3.0), 90, within=2 * GOAL_RADIUS)
        assert closest <= 4 * GOAL_RADIUS, f"closest approach {closest:.2f} m; ros2 topic pub said: {r.stdout[-500:]}"
    finally:
        client.close()


@pytest.mark.slow  # ~20 s; the default suite has namespaced stacks (test_graph) and the stand-in (test_ros2cli)
@pytest.mark.timeout(180)
def test_ros2_standin_with_namespaced_names(tank):
    """`ros2 node list`, `topic list`, `topic echo`, `param set/get` with the stack's namespace; the
    frames carry the namespace as their prefix, the world frame stays shared."""
    env, _, _ = tank
    want = {f"{NS}/{n}" for n in ("recorder", "episode_manager", "fish_dynamics", "cpg", "current_source",
                                  "range_sensor", "policy")}
    end = time.monotonic() + 60
    while True:  # as a person would: DDS discovery on a loaded machine can take a while
        nodes = ros2(env, "node", "list").stdout.split()
        if want <= set(nodes) or time.monotonic() > end:
            break
        time.sleep(1.0)
    assert want <= set(nodes), nodes
    expected = {f"{NS}/odom", f"{NS}/goal_pose", f"{NS}/episode/tick", "/clock"}
    for _ in range(3):  # the same patience for topics (ros2cli without its daemon discovers afresh each call)
        topics = ros2(env, "topic", "list").stdout.split()
        if expected <= set(topics):
            break
    assert expected <= set(topics), topics
    assert "/odom" not in topics
    echo = ros2(env, "topic", "echo", f"{NS}/odom", "--once")
    assert echo.returncode == 0 and "frame_id: world" in echo.stdout and "child_frame_id: tank/base_link" in echo.stdout
    r = ros2(env, "param", "set", f"{NS}/current_source", "speed", "0.3")
    assert "successful" in r.stdout.lower(), r.stdout + r.stderr
    assert ros2(env, "param", "get", f"{NS}/current_source", "speed").stdout.strip() == "Double value is: 0.3"
    r = ros2(env, "param", "set", f"{NS}/current_source", "speed", "7.0")  # outside its descriptor's range
    assert "successful" not in r.stdout.lower() or "failed" in r.stdout.lower(), r.stdout
    assert ros2(env, "param", "get", f"{NS}/current_source", "speed").stdout.strip() == "Double value is: 0.3"
    ros2(env, "param", "set", f"{NS}/current_source", "speed", "0.0")


# ------------------------------------------------------------------ the README's topic table
QOS_WORDS = {"reliable": ("reliability", 1), "best effort": ("reliability", 2), "volatile": ("durability", 2),
             "transient local": ("durability", 1)}


def _qos(text: str) -> dict:
    """'reliable, transient local, 1' -> {'reliability': 1, 'durability': 1} (rmw enum values); 'data'
    is the loop's profile (reliable, volatile, keep last 1000)."""
    if text.startswith("data"):
        text = "reliable, volatile"
    out = {}
    for word, (key, value) in QOS_WORDS.items():
        if word in text:
            out[key] = value
    return out


def readme_topics() -> dict[str, dict]:
    """The README's topic table: {topic: {type, pub_qos, sub_qos, tools}}."""
    text = (ROOT / "README.md").read_text()
    section = text.split("### Topics", 1)[1].split("\n#", 1)[0]
    rows = [r for r in section.splitlines() if r.startswith("| `")]
    out = {}
    for r in rows:
        cells = [c.strip() for c in r.strip("|").split("|")]
        out[cells[0].strip("`")] = {"type": cells[1], "pub_qos": cells[3], "sub_qos": cells[4], "tools": cells[7]}
    return out


def test_readme_topic_table_is_complete():
    rows = readme_topics()
    from robofish_ros.nodes import common

    declared = {v for k, v in vars(common).items() if k.startswith("TOPIC_")}
    for t in declared:
        assert t in rows, f"{t} is declared in nodes/common.py but not in the README's table"
    assert set(rows) - declared == {"recorder/status", "/tf"}


@pytest.mark.timeout(180)
def test_readme_topic_table_matches_the_live_graph(tank):
    """Every endpoint a node of the graph holds has the QoS the README says; each tool the table
    lists can talk to it with that tool's defaults (ros2 topic echo and Foxglove adapt to the
    publisher; RViz subscribes reliable and volatile; `ros2 topic pub` writes reliable and volatile)."""
    env, _, _ = tank
    client = Client(env)
    ours = {"recorder", "episode_manager", "fish_dynamics", "cpg", "current_source", "range_sensor", "policy"}
    rows = {(topic if topic.startswith("/") else f"{NS}/{topic}"): row for topic, row in readme_topics().items()
            if "bag only" not in row["tools"] and "--plant external" not in row["tools"]}

    def endpoints(name):
        pubs = [i for i in client.node.get_publishers_info_by_topic(name) if i.node_name in ours]
        subs = [i for i in client.node.get_subscriptions_info_by_topic(name)
                if i.node_name in ours and i.node_name != "recorder"]  # the recorder adapts to the publishers
        return pubs, subs

    def discovered():  # every endpoint the table names, seen by this client (discovery takes its time)
        return all(endpoints(name)[0] and (endpoints(name)[1] or row["sub_qos"] in ("—", ""))
                   for name, row in rows.items())

    try:
        client.spin_until(discovered, 60)
        checked = 0
        for name, row in rows.items():
            pubs, subs = endpoints(name)
            want_pub, want_sub = _qos(row["pub_qos"]), _qos(row["sub_qos"])
            assert pubs or subs, f"{name}: no endpoint of the graph"
            for i in pubs:
                got = {"reliability": int(i.qos_profile.reliability), "durability": int(i.qos_profile.durability)}
                assert got == want_pub, f"{name} publisher {i.node_name}: {got}, README says {row['pub_qos']!r}"
            for i in subs:
                got = {"reliability": int(i.qos_profile.reliability), "durability": int(i.qos_profile.durability)}
                assert got == want_sub, f"{name} subscriber {i.node_name}: {got}, README says {row['sub_qos']!r}"
            tools = row["tools"]
            if "RViz" in tools:  # RViz's displays read reliable + volatile: the writer must be reliable
                assert want_pub.get("reliability") == 1, name
            if "pub" in tools:  # ros2 topic pub / RViz's tools write reliable + volatile: the reader must be volatile
                assert want_sub.get("durability") == 2, name
            checked += 1
        assert checked >= 15
    finally:
        client.close()


def test_readme_states_the_tools_for_every_topic():
    for topic, row in readme_topics().items():
        assert re.search(r"echo|pub|RViz|Foxglove|bag only|none", row["tools"]), topic


@pytest.mark.timeout(120)
def test_ctrl_c_stops_the_idle_stack_cleanly_with_its_bag_finalised(tank):
    """Last in the module: Ctrl-C (SIGINT) stops the idle stack with exit 130 and a finalised bag
    holding the namespaced topics (the idle graph's own shutdown path)."""
    from robofish_ros.bag import check_bag

    env, proc, out = tank
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-2000:]
    info = check_bag(out / "bag")
    assert info.message_count > 0 and info.topics[f"{NS}/odom"].count > 0, info.topics
    assert "/odom" not in info.topics
