"""Faults in the node graph: a stalled node is named, a diverging state ends its episode
and the run goes on (no NaN published), bad messages are rejected and counted on /diagnostics while
the fish swims on, and bag-eval gives one clear error (or a partial result) for broken bags."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from test_graph import ROOT, _children, graph_env

RUN_STACK = [sys.executable, str(ROOT / "scripts" / "run_stack.py")]


def _wait_line(proc, words, timeout=60):
    deadline = time.monotonic() + timeout
    line = ""
    while time.monotonic() < deadline and not any(w in line for w in words):
        line = proc.stdout.readline()
    return line


@pytest.mark.timeout(120)
def test_stalled_node_is_named_and_the_run_stops(tmp_path):
    proc = subprocess.Popen(RUN_STACK + ["--out", str(tmp_path / "run"), "--episodes", "50", "--stall-timeout", "3"],
                            env=graph_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "success" in _wait_line(proc, ("success", "timeout"))
        pid = _children(proc.pid)["policy"]
        os.kill(pid, signal.SIGSTOP)  # alive, holding its subscriptions, answering nothing
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0
    assert "policy stalled" in err, err[-2000:]
    assert took < 60, took  # the timeout, the stop, the bag check and bag-eval (a hang guard)
    assert not _children(proc.pid)


@pytest.mark.slow  # ~14 s; the verdict itself: test_schedule
@pytest.mark.timeout(120)
def test_diverged_state_ends_the_episode_and_the_run_goes_on(tmp_path):
    """A body speed bound below the fish's swimming speed makes every episode 'diverge'."""
    from robofish_ros.bag import open_bag

    p = subprocess.run(RUN_STACK + ["--out", str(tmp_path / "run"), "--episodes", "2", "--json",
                                    "--set", "fish_dynamics.max_speed=0.2"],
                       env=graph_env(), capture_output=True, text=True, timeout=110)
    assert p.returncode == 0, p.stderr[-2000:]
    s = json.loads(p.stdout.strip().splitlines()[-1])
    assert s["episodes"] == 2 and s["diverged"] == 2 and s["successes"] == 0
    assert p.stdout.count("diverged") >= 2
    with open_bag(s["bag"]) as b:
        for _, _, m in b.messages(["/odom"]):
            tw = m.twist.twist.linear
            assert math.isfinite(m.pose.pose.position.x) and math.hypot(tw.x, tw.y) < 0.5


BAD_PUBLISHER = r"""
import math, sys, time
import rclpy
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import Float64MultiArray
from robofish_ros.nodes.common import QOS_DATA, QOS_LATCHED, timed_array
rclpy.init()
n = rclpy.create_node("vandal")
mod = n.create_publisher(Float64MultiArray, "/cpg/modulation", QOS_DATA)
goal = n.create_publisher(PoseStamped, "/goal_pose", QOS_LATCHED)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    for values, t in (([math.nan, 1.0], 0.0), ([100.0, 1.0], 0.0), ([0.0, 5.0], 0.0), ([1.0, 1.0], 1e6)):
        mod.publish(timed_array(t, values, [("lambda,kappa", 2)]))
    g = PoseStamped()
    g.header.frame_id = "world"
    g.pose.position.x = 1000.0
    goal.publish(g)
    g2 = PoseStamped()
    g2.header.frame_id = "elsewhere"
    g2.pose.position.x = 1.0
    goal.publish(g2)
    rclpy.spin_once(n, timeout_sec=0.1)
n.destroy_node()
rclpy.shutdown()
"""

DIAG_LISTENER = r"""
import json, sys, time
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from robofish_ros.nodes.common import QOS_DATA
rclpy.init()
n = rclpy.create_node("diag_listener")
seen, odom = {}, []
def on_diag(m):
    for st in m.status:
        seen[st.name] = {kv.key: kv.value for kv in st.values}
n.create_subscription(DiagnosticArray, "/diagnostics", on_diag, QOS_DATA)
n.create_subscription(Odometry, "/odom", lambda m: odom.append(m.pose.pose.position.x), QOS_DATA)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.1)
print(json.dumps({"diag": seen, "odom_x": odom[-1] if odom else None, "n_odom": len(odom)}))
n.destroy_node()
rclpy.shutdown()
"""


@pytest.mark.timeout(120)
def test_bad_messages_are_rejected_counted_and_the_fish_swims_on(tmp_path):
    env = graph_env()
    stack = subprocess.Popen(RUN_STACK + ["--idle", "--real-time-factor", "4", "--out", str(tmp_path / "run")],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "ros2 topic echo" in _wait_line(stack, ("ros2 topic echo",))
        echo = subprocess.run([str(Path(sys.executable).parent / "ros2"), "topic", "echo", "/odom", "--once"], env=env,
                              capture_output=True, text=True, timeout=60)  # the graph is up and swimming
        assert echo.returncode == 0, echo.stderr
        listener = subprocess.Popen([sys.executable, "-c", DIAG_LISTENER, "12"], env=env, stdout=subprocess.PIPE,
                                    text=True)
        time.sleep(2.0)
        vandal = subprocess.run([sys.executable, "-c", BAD_PUBLISHER, "5"], env=env, timeout=60)
        assert vandal.returncode == 0
        out, _ = listener.communicate(timeout=60)
        stack.send_signal(signal.SIGINT)
        stack.communicate(timeout=30)
    finally:
        for p in (stack,):
            if p.poll() is None:
                p.kill()
    got = json.loads(out.strip().splitlines()[-1])
    cpg, pol = got["diag"].get("/cpg", {}), got["diag"].get("/policy", {})
    assert int(cpg.get("rejected_modulation", 0)) >= 3, got["diag"]    # NaN, lambda 100, kappa 5
    assert int(cpg.get("rejected_future_command", 0)) >= 1, got["diag"]  # a command for t = 1e6 s
    assert int(pol.get("rejected_goal", 0)) >= 2, got["diag"]           # 1 km away, wrong frame
    assert got["n_odom"] > 20 and got["odom_x"] is not None and got["odom_x"] > 0.3  # still swimming to (5.5, 0)
    assert stack.returncode == 130


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bag")
    p = subprocess.run(RUN_STACK + ["--out", str(tmp / "run"), "--episodes", "2", "--json"], env=graph_env(),
                       capture_output=True, text=True, timeout=110)
    assert p.returncode == 0, p.stderr[-2000:]
    return Path(json.loads(p.stdout.strip().splitlines()[-1])["bag"])


def _bag_eval(path, *args):
    return subprocess.run([str(Path(sys.executable).parent / "robofish"), "bag-eval", str(path), "--json", *args],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.timeout(300)
def test_bag_eval_on_broken_bags(small_bag, tmp_path):
    ok = _bag_eval(small_bag)
    assert ok.returncode == 0 and json.loads(ok.stdout.splitlines()[-1])["episodes"] == 2
    # empty folder, foreign files, not a folder
    (tmp_path / "empty").mkdir()
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("not a bag")
    for bad, words in ((tmp_path / "empty", "empty folder"), (tmp_path / "foreign", "not a rosbag2 bag"),
                       (tmp_path / "missing", "no such bag folder")):
        r = _bag_eval(bad)
        err = json.loads(r.stdout.splitlines()[-1])["error"]
        assert r.returncode == 2 and str(bad) in err and words in err, err
    # a truncated bag (a killed writer) is named as such, and after recover gives what it holds
    cut = tmp_path / "cut"
    shutil.copytree(small_bag, cut)
    data = next(cut.glob("*.mcap"))
    size = data.stat().st_size
    with open(data, "r+b") as f:
        f.truncate(int(size * 0.6))
    r = _bag_eval(cut)
    err = json.loads(r.stdout.splitlines()[-1])["error"]
    assert r.returncode == 2 and "recover" in err, err
    from robofish_ros.bag import recover

    recover(cut)
    r = _bag_eval(cut)
    s = json.loads(r.stdout.splitlines()[-1])
    if r.returncode == 0:  # a partial result: the episodes wholly before the cut, and what is missing
        assert s["episodes"] == 1 and s["episodes_missing"], s
    else:  # nothing whole survived the cut: the error names the incomplete episodes
        assert r.returncode == 2 and "none is complete" in s["error"] and "episode" in s["error"], s
    # a rosbag2 bag of something else: no episodes in it
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    other = tmp_path / "other"
    with Writer(other, version=9) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(c, 1, ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"))
    r = _bag_eval(other)
    err = json.loads(r.stdout.splitlines()[-1])["error"]
    assert r.returncode == 2 and "no episode start events" in err, err


def test_a_bag_cut_between_two_episodes_names_the_one_it_never_saw(small_bag, tmp_path):
    """A bag that ends after episode 0's end and before episode 1's start holds no trace of episode 1 but
    the run's count in episode 0's start: bag-eval gives episode 0 and names episode 1 as missing."""
    from robofish_ros.bag import BagWriter, open_bag

    out = tmp_path / "cut_between"
    with open_bag(small_bag) as b:
        writer = BagWriter(out, "mcap")
        for name, topic in b.info.topics.items():
            writer.add_topic(name, topic.type, topic.offered_qos_profiles)
        records = list(b.records())
        events = [(i, json.loads(b.decode(r).data)) for i, r in enumerate(records) if r.topic == "/episode/event"]
        cut = next(i for i, ev in events if ev["event"] == "start" and ev["episode"] == 1)
        starts = [ev for _, ev in events if ev["event"] == "start"]  # (a start the manager sent again is there twice)
        assert {ev["episode"] for ev in starts} == {0, 1} and {ev["run_episodes"] for ev in starts} == {2}
        for r in records[:cut]:
            writer.write(r.topic, r.log_time, r.data)
        writer.close()
    r = _bag_eval(out)
    s = json.loads(r.stdout.splitlines()[-1])
    assert r.returncode == 0 and s["episodes"] == 1 and s["episodes_in_bag"] == 1, s
    assert [(m["episode"], "not in the bag" in m["reason"]) for m in s["episodes_missing"]] == [(1, True)], s
    assert "partial: 1 episode(s) not complete in the bag: 1 (its start is not in the bag" in r.stderr + r.stdout


def _two_runs(small_bag, out, shift_ns):
    """small_bag's run (episodes 0 and 1), and ``shift_ns`` later in log time a copy of its episode 0 alone
    under run id "000" (which sorts before any other: an order by run id would pair the copy's start
    with the first run's states, and the first run's episode 0 with episode 1's)."""
    from rosbags.typesys import Stores, get_typestore

    from robofish_ros.bag import BagWriter, open_bag

    store = get_typestore(Stores.ROS2_JAZZY)
    with open_bag(small_bag) as b:
        writer = BagWriter(out, "mcap")
        for name, topic in b.info.topics.items():
            writer.add_topic(name, topic.type, topic.offered_qos_profiles)
        records = list(b.records())
        # episode 0 alone: every record before episode 1's first start event (in the bag's order: log times
        # stamped from /clock are equal across an episode's end and the next start)
        cut = next(i for i, r in enumerate(records) if r.topic == "/episode/event"
                   and json.loads(b.decode(r).data) == {**json.loads(b.decode(r).data), "event": "start", "episode": 1})
        for r in records:
            writer.write(r.topic, r.log_time, r.data)
        for r in records[:cut]:
            data = r.data
            if r.topic == "/episode/event":
                ev = json.loads(b.decode(r).data)
                ev["run"] = "000"
                if ev.get("event") == "start":
                    ev["run_episodes"] = 1  # the copy is a run of one episode
                data = store.serialize_cdr(store.types["std_msgs/msg/String"](data=json.dumps(ev)), "std_msgs/msg/String")
            writer.write(r.topic, r.log_time + shift_ns, data)
        writer.close()
    return out


def test_bag_eval_tells_runs_apart_by_time_and_refuses_two_at_once(small_bag, tmp_path):
    """Two runs one after the other in one namespace are measured in the order they ran; two at once
    (two graphs on one domain) interleave their states and are refused, naming both runs."""
    from robofish_ros.bag import open_bag

    with open_bag(small_bag) as b:
        times = [r.log_time for r in b.records()]
    alone = json.loads(_bag_eval(small_bag).stdout.splitlines()[-1])["episode_metrics"]
    after = _two_runs(small_bag, tmp_path / "after", max(times) - min(times) + 1_000_000_000)
    r = _bag_eval(after)
    s = json.loads(r.stdout.splitlines()[-1])
    assert r.returncode == 0 and s["episodes"] == 3 and not s["episodes_missing"], s
    metrics = s["episode_metrics"]
    assert [m["episode_in_run"] for m in metrics] == [0, 1, 0]
    want = [alone[0]["arrival_time_s"], alone[1]["arrival_time_s"], alone[0]["arrival_time_s"]]
    assert [m["arrival_time_s"] for m in metrics] == want
    at_once = _two_runs(small_bag, tmp_path / "at_once", 1)
    r = _bag_eval(at_once)
    err = json.loads(r.stdout.splitlines()[-1])["error"]
    assert r.returncode == 2 and "000" in err and "at the same time" in err and "ROS_DOMAIN_ID" in err, err


@pytest.mark.slow  # ~11 s (two graphs); no default test covers it: run --slow before a change to start-up lands
@pytest.mark.timeout(150)
def test_a_second_graph_on_the_same_domain_and_names_is_refused(tmp_path):
    """Two graphs on one domain and namespace hear each other: a recorder would take the other's fish
    states between its own (fresh-clone run 12). The episode manager names the doubled nodes and the
    run stops. The other graph here: one node named as a stepping node, in the root namespace. Paced
    (real-time factor 2), so the run outlasts the check: the other node's name may reach the manager
    after its own graph's (fresh-clone run 28: a lockstep episode was over first)."""
    env = graph_env()
    code = ("import rclpy, time; rclpy.init(); node = rclpy.create_node('cpg'); print('up', flush=True); "
            "time.sleep(140)")
    other = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True,
                             start_new_session=True)
    try:
        assert other.stdout.readline().strip() == "up"
        p = subprocess.run(RUN_STACK + ["--out", str(tmp_path / "run"), "--episodes", "1", "--real-time-factor", "2",
                                        "--set", "episode_manager.shared_graph_timeout=1.0"], env=env,
                           capture_output=True, text=True, timeout=130)
    finally:
        other.kill()
        other.wait()
    assert p.returncode != 0, p.stdout[-2000:]
    assert f"another node graph shares ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}" in p.stderr, p.stderr[-2000:]
    assert "/cpg appear twice" in p.stderr, p.stderr[-2000:]
    assert "success" not in p.stdout and "timeout " not in p.stdout, p.stdout  # the episode did not end
