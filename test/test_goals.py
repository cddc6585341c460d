"""Goals as a person sends them to a stack that is still coming up: never lost, and refused (with a count)
where they must be (another frame; a protocol's run, which owns its goals).

A one-shot writer (`ros2 topic pub --once`: default QoS, sends as soon as it matches its first reader,
then leaves) is started together with a fresh idle stack; whichever reader of goal_pose matches first,
the fish must turn to the goal. The default suite runs it once; the slow suite several times.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from test_interop import Client, graph_env, ros2
from test_interop import stop as _stop

ROOT = Path(__file__).resolve().parents[1]
GOAL = (1.0, -2.5)  # to the fish's right: its start heads +x toward the default target (5.5, 0)


def _idle_stack(env, out: Path, *extra):
    return subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--idle", "--real-time-factor", "4",
                             "--out", str(out), *extra], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _logs(run: Path) -> dict[str, str]:
    """Each node's log of a run folder, by node name."""
    return {p.stem: p.read_text(errors="replace") for p in (run / "logs").glob("*.log")}


def _pose(x, y, frame="world") -> str:
    return json.dumps({"header": {"frame_id": frame}, "pose": {"position": {"x": x, "y": y}, "orientation": {"w": 1.0}}})


def _closest(client, goal, seconds, until):
    from nav_msgs.msg import Odometry

    best = {"d": math.inf}

    def on_odom(m):
        best["d"] = min(best["d"], math.hypot(m.pose.pose.position.x - goal[0], m.pose.pose.position.y - goal[1]))

    sub = client.node.create_subscription(Odometry, "/odom", on_odom, 10)
    client.spin_until(lambda: best["d"] <= until, seconds)
    client.node.destroy_subscription(sub)
    return best["d"]


def _closest_in_bag(bag: Path, goal) -> float:
    """The fish's closest approach (m) to ``goal`` over the run, from the odometry in its bag."""
    from robofish_ros.bag.reader import open_bag

    with open_bag(bag) as b:
        return min(math.hypot(m.pose.pose.position.x - goal[0], m.pose.pose.position.y - goal[1])
                   for _, _, m in b.messages(["/odom"]))


def _one_goal_at_start_up(tmp_path, then=None):
    """A fresh idle stack and, at once, a one-shot goal; ``then(env, client)`` runs on the live stack after."""
    env = graph_env()
    stack = _idle_stack(env, tmp_path / "run")
    try:
        # at once, as a user who clicks while the stack comes up: it waits for its first matched reader and
        # stays alive after sending, as RViz does (a writer that exits 0.1 s after its one sample, the default
        # of `ros2 topic pub --once`, can lose it in the transport to a reader whose side of the match is not
        # complete: no graph can get that sample back; docs/running.md)
        r = ros2(env, "topic", "pub", "--once", "--keep-alive", "3", "/goal_pose", "geometry_msgs/msg/PoseStamped",
                 _pose(*GOAL), timeout=180)
        assert r.returncode == 0, r.stderr[-2000:]
        client = Client(env)
        try:  # 20 s of simulated time at 4x real time: the goal is 2.7 m away, a straight swim takes 7 s
            client.spin_until(lambda: False, 5.0)
            if then is not None:
                then(env, client)
        finally:
            client.close()
    finally:
        _, err = _stop(stack)
    d = _closest_in_bag(tmp_path / "run" / "bag", GOAL)
    logs = _logs(tmp_path / "run")
    assert d <= 0.3, (f"the fish never came within 0.3 m of the goal sent at start-up (closest {d:.2f} m)\n"
                      f"{logs.get('episode_manager', '')[-2000:]}\n{err[-2000:]}")
    return logs


def _another_frame_is_refused_by_every_reader(env, client):
    # every reader of goal_pose that a default-QoS writer can match (the episode manager, the policy, and the
    # recorder unless it subscribed transient local, as rosbag2 does when every writer it saw was the manager's
    # latched one: a CI run waited for 3 of 2 for good), and the writer stays a while after its sample: the
    # policy forwards no goal it refuses, so the manager must hear this one itself
    from rclpy.qos import QoSProfile

    from robofish_ros.bag.qos import compatible

    readers = client.node.get_subscriptions_info_by_topic("/goal_pose")
    n = sum(compatible(QoSProfile(depth=10), i.qos_profile, publisher=True) for i in readers)
    assert n >= 2, [(i.node_name, i.qos_profile.durability) for i in readers]
    r = ros2(env, "topic", "pub", "--once", "-w", str(n), "--keep-alive", "3", "/goal_pose",
             "geometry_msgs/msg/PoseStamped", _pose(-4.0, 4.0, frame="base_link"), timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    for node in ("/policy", "/episode_manager"):
        assert (_diagnostics(client, node, "rejected_goal", 30) or 0) >= 1, node


@pytest.mark.timeout(300)
def test_a_goal_sent_while_the_stack_comes_up_steers_the_fish_and_another_frame_is_refused(tmp_path):
    """Whichever reader of goal_pose the one-shot writer matched first, the fish swims to the goal; a goal in
    another frame is then refused and counted by every reader, the policy included, and taken by none."""
    logs = _one_goal_at_start_up(tmp_path, _another_frame_is_refused_by_every_reader)
    assert "goal in frame 'base_link' refused" in logs["episode_manager"], logs["episode_manager"][-2000:]
    assert "frame 'base_link' is not 'world'" in logs["policy"], logs["policy"][-2000:]
    assert "(-4.00, 4.00)" not in logs["episode_manager"].replace("refused", "")


@pytest.mark.slow
@pytest.mark.timeout(1200)
@pytest.mark.parametrize("trial", range(4))
def test_a_goal_sent_at_start_up_is_never_lost_repeated(tmp_path, trial):
    _one_goal_at_start_up(tmp_path)


def _diagnostics(client, node: str, key: str, seconds: float) -> int | None:
    """The latest value of counter ``key`` on /diagnostics from ``node`` (full name), or None."""
    from diagnostic_msgs.msg import DiagnosticArray

    got = {}

    def on_diag(m):
        for st in m.status:
            if st.name == node:
                for kv in st.values:
                    if kv.key == key:
                        got["v"] = int(kv.value)

    sub = client.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    client.spin_until(lambda: "v" in got, seconds)
    client.node.destroy_subscription(sub)
    return got.get("v")


@pytest.mark.slow  # ~20 s; the refusal itself: test_schedule
@pytest.mark.timeout(300)
def test_a_protocols_run_refuses_an_outside_goal_and_counts_it(tmp_path):
    """In a protocol run (not --idle) the protocol owns the goal: the episode manager refuses an outside one,
    counts it on /diagnostics and says why; the fish keeps to the protocol's target."""
    env = graph_env()
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--episodes", "2",
                             "--real-time-factor", "3", "--out", str(tmp_path / "protocol"), "--json"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        client = Client(env)
        try:
            assert _closest(client, (0.0, 0.0), 120, until=1.0) <= 1.0  # up and swimming
            # both deciding readers (policy, episode manager) matched; the writer stays a while after its sample
            r = ros2(env, "topic", "pub", "--once", "-w", "2", "--keep-alive", "3", "/goal_pose",
                     "geometry_msgs/msg/PoseStamped", _pose(*GOAL), timeout=60)
            assert r.returncode == 0, r.stderr[-2000:]
            assert (_diagnostics(client, "/episode_manager", "rejected_goal", 30) or 0) >= 1
        finally:
            client.close()
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-3000:]
    assert "refused: protocol 'target' owns the goal" in _logs(tmp_path / "protocol")["episode_manager"]
    s = json.loads(out.strip().splitlines()[-1])
    assert s["success_rate"] == 1.0  # the protocol's target, reached as in-process
