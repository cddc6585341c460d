"""The `ros2` stand-in (robofish_ros.ros2cli) against a live talker and tiny rosbag2 bags.

Every ros2 call is a subprocess on this module's own DDS domain, localhost discovery only.
"""

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from graph_domains import fresh_domain

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
# conftest's session domain is drawn from 1..101; this module keeps to one of its own
DOMAIN = fresh_domain(range(102, 201))
ENV = {**os.environ, "ROS_DOMAIN_ID": DOMAIN, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
       "ROBOFISH_ROS2CLI_STANDIN": "1", "PYTHONUNBUFFERED": "1",
       # several fresh DDS participants at once on a loaded CI machine: discovery was seen to
       # take over 3 s (the empty `node list` of a failed CI run); the verbs wait this long
       "ROBOFISH_ROS2CLI_PATIENCE": "20"}
ROS2 = [sys.executable, "-m", "robofish_ros.ros2cli.main"]

TALKER = r"""
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions
from nav_msgs.msg import Odometry
from std_msgs.msg import String

rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # SIGINT: KeyboardInterrupt, no race
node = rclpy.create_node("talker", namespace="/fish")
node.declare_parameter("gain", 3)
node.declare_parameter("mode", "slow")
odom = node.create_publisher(Odometry, "/odom", 10)
chatter = node.create_publisher(String, "/chatter", 10)
count = 0

def tick():
    global count
    count += 1
    m = Odometry()
    m.header.frame_id = "world"
    m.child_frame_id = "fish"
    m.pose.pose.position.x = 1.25
    m.pose.pose.position.y = -0.5
    odom.publish(m)
    chatter.publish(String(data=f"hello {count}"))

node.create_timer(0.05, tick)
print("ready", flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def ros2(*args, timeout=30, check=True):
    r = subprocess.run([*ROS2, *args], env=ENV, cwd=ROOT, capture_output=True, text=True,
                       timeout=timeout)
    if check:
        assert r.returncode == 0, f"ros2 {' '.join(args)} -> {r.returncode}\n{r.stdout}\n{r.stderr}"
    return r


def ros2_many(*calls, timeout=30):
    """Several ``ros2`` calls at once (each a tuple of arguments): their CompletedProcesses."""
    started = [(args, subprocess.Popen([*ROS2, *args], env=ENV, cwd=ROOT, text=True,
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE))
               for args in calls]
    done = []
    for args, p in started:
        try:
            out, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            out, err = p.communicate()
        done.append(subprocess.CompletedProcess(args, p.returncode, out, err))
    return done


class Procs:
    """Background subprocesses of a test, stopped (SIGINT, then SIGKILL) when it ends."""

    def __init__(self):
        self.procs = []

    def start(self, *cmd, ros=True):
        p = subprocess.Popen([*ROS2, *cmd] if ros else list(cmd), env=ENV, cwd=ROOT, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.procs.append(p)
        return p

    def stop(self):
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in self.procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture
def procs():
    ps = Procs()
    yield ps
    ps.stop()


@pytest.fixture(scope="module")
def talker():
    ps = Procs()
    p = ps.start(sys.executable, "-c", TALKER, ros=False)
    try:
        assert p.stdout.readline().strip() == "ready", p.stderr.read()
        yield p
    finally:
        ps.stop()


def messages(out):
    """Echo's output without its 'topic ... does not appear to be published yet' warning."""
    return "".join(x for x in out.splitlines(keepends=True) if not x.startswith("WARNING: topic"))


def interrupt(p, timeout=10):
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=timeout)
    return p.returncode, out, err


# --------------------------------------------------------------------------------------------
# message formatting and filling (in process)
# --------------------------------------------------------------------------------------------
def test_yaml_csv_and_truncation():
    import yaml
    from sensor_msgs.msg import Image, JointState

    from robofish_ros.ros2cli import msgutil

    js = JointState(name=["joint1", "joint2"], position=[0.5, -1.0])
    text = msgutil.to_yaml(js)
    assert text.startswith("header:\n  stamp:\n    sec: 0\n    nanosec: 0\n  frame_id: ''\n")
    assert "name:\n- joint1\n- joint2\nposition:\n- 0.5\n- -1.0\nvelocity: []\n" in text
    assert yaml.safe_load(text)["position"] == [0.5, -1.0]
    assert msgutil.to_csv(js) == "0,0,,joint1,joint2,0.5,-1.0"
    image = Image(data=list(range(200)), encoding="x" * 130)
    plain = yaml.safe_load(msgutil.to_yaml(image))
    assert plain["data"][:3] == [0, 1, 2] and plain["data"][-1] == "..." and len(plain["data"]) == 129
    assert plain["encoding"] == "x" * 128 + "..."
    assert yaml.safe_load(msgutil.to_yaml(image, truncate_length=None))["data"][-1] == 199
    assert "data: '<sequence type: uint8, length: 200>'" in msgutil.to_yaml(image, no_arr=True)
    assert "encoding: '<string length: <130>>'" in msgutil.to_yaml(image, no_str=True)


def test_fill_message_from_yaml():
    from builtin_interfaces.msg import Time
    from visualization_msgs.msg import MarkerArray

    from robofish_ros.ros2cli import msgutil

    assert msgutil.get_message_class("visualization_msgs/MarkerArray") is MarkerArray
    assert msgutil.get_message_class("visualization_msgs/msg/MarkerArray") is MarkerArray
    stamps = []
    msg = msgutil.fill_message(MarkerArray(), {"markers": [
        {"header": "auto", "id": 4, "scale": {"x": 1}, "points": [{"x": 1, "y": 2}, {"z": 3.5}]},
        {"ns": 7, "lifetime": {"sec": 2}}]}, stamp_setters=stamps)
    first, second = msg.markers
    assert first.id == 4 and first.scale.x == 1.0 and [p.y for p in first.points] == [2.0, 0.0]
    assert first.points[1].z == 3.5 and second.ns == "7" and second.lifetime.sec == 2
    stamps[0](Time(sec=12))
    assert first.header.stamp.sec == 12 and len(stamps) == 1
    for bad, match in (({"markers": [{"id": 1.5}]}, "markers\\[0\\].id"),
                       ({"markers": [{"nope": 1}]}, "no field 'markers\\[0\\].nope'"),
                       ({"markers": {"id": 1}}, "expected a list")):
        with pytest.raises((TypeError, AttributeError), match=match):
            msgutil.fill_message(MarkerArray(), bad)
    with pytest.raises(ValueError):
        msgutil.get_message_class("no_msgs/msg/Nothing")


# --------------------------------------------------------------------------------------------
# graph verbs
# --------------------------------------------------------------------------------------------
@pytest.mark.timeout(60)
def test_topic_list_info_and_node_list(talker, procs):
    lst = procs.start("topic", "list", "-t")
    info = procs.start("topic", "info", "/odom", "-v")
    nodes = procs.start("node", "list")
    out = {name: p.communicate(timeout=30) for name, p in
           (("list", lst), ("info", info), ("nodes", nodes))}
    assert all(p.returncode == 0 for p in (lst, info, nodes)), out
    text = out["list"][0]
    assert "/odom [nav_msgs/msg/Odometry]" in text and "/chatter [std_msgs/msg/String]" in text
    text = out["info"][0]
    assert text.startswith("Type: nav_msgs/msg/Odometry\n\nPublisher count: 1\n"), text
    assert "Node name: talker" in text and "Node namespace: /fish" in text
    assert "Reliability: RELIABLE" in text and "Subscription count:" in text
    listed = out["nodes"][0].split()
    assert "/fish/talker" in listed
    assert not [n for n in listed if "_ros2cli" in n]  # the CLI's own nodes are hidden


@pytest.mark.timeout(60)
def test_echo_once_prints_yaml(talker, procs):
    field = procs.start("topic", "echo", "/odom", "--once", "--field", "pose.pose.position")
    r = ros2("topic", "echo", "/odom", "--once")
    r.stdout = messages(r.stdout)
    assert r.stdout.endswith("---\n") and r.stdout.count("---\n") == 1
    assert "pose:\n  pose:\n    position:\n      x: 1.25\n      y: -0.5\n      z: 0.0\n" in r.stdout
    assert "child_frame_id: fish\n" in r.stdout and "frame_id: world" in r.stdout
    assert "  covariance:\n  - 0.0\n" in r.stdout  # numpy arrays as YAML lists
    out, _ = field.communicate(timeout=30)
    assert messages(out) == "x: 1.25\ny: -0.5\nz: 0.0\n---\n"


@pytest.mark.timeout(60)
def test_echo_no_arr_csv_and_hz(talker, procs):
    hz = procs.start("topic", "hz", "/odom", "--window", "20")
    no_arr = procs.start("topic", "echo", "/odom", "nav_msgs/msg/Odometry", "--once", "--no-arr")
    csv = procs.start("topic", "echo", "/chatter", "std_msgs/String", "--once", "--csv")
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(iter(hz.stdout.readline, "")), daemon=True)
    reader.start()
    out, err = no_arr.communicate(timeout=30)
    assert "covariance: '<array type: double[36]>'" in out, (out, err)
    out, err = csv.communicate(timeout=30)
    assert re.fullmatch(r"hello \d+\n", messages(out)), (out, err)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not any(x.startswith("average rate") for x in lines):
        time.sleep(0.1)
    hz.send_signal(signal.SIGINT)
    rc = hz.wait(timeout=10)
    reader.join(timeout=5)
    err = hz.stderr.read()
    text = "".join(lines)
    rates = [float(x) for x in re.findall(r"average rate: ([\d.]+)", text)]
    assert rates and all(14.0 < x < 26.0 for x in rates), text
    assert re.search(r"\tmin: [\d.]+s max: [\d.]+s std dev: [\d.]+s window: \d+", text)
    assert rc == 130 and "Traceback" not in err, err


@pytest.mark.timeout(60)
def test_pub_once_reaches_a_listener(procs):
    # reliable, and the publisher kept alive a second: pub sees the listener matched before the
    # listener has matched the publisher, and a reliable writer resends only while it lives
    listener = procs.start("topic", "echo", "/ros2cli_test/ping", "std_msgs/msg/String", "--once",
                           "--qos-reliability", "reliable")
    r = ros2("topic", "pub", "--once", "--keep-alive", "1", "/ros2cli_test/ping", "std_msgs/String",
             "{data: hi fish}")
    assert "publisher: beginning loop" in r.stdout
    assert "publishing #1: std_msgs.msg.String(data='hi fish')" in r.stdout
    out, err = listener.communicate(timeout=30)
    assert listener.returncode == 0 and out == "data: hi fish\n---\n", (out, err)


def test_pub_rejects_bad_values():
    not_dict, bad_field, bad_type = ros2_many(
        ("topic", "pub", "--once", "/x", "std_msgs/msg/String", "[1, 2]"),
        ("topic", "pub", "-w", "0", "--once", "/x", "std_msgs/msg/String", "{nope: 1}"),
        ("topic", "pub", "--once", "/x", "no_msgs/msg/Nothing"))
    assert not_dict.returncode == 1 and "dictionary in YAML format" in not_dict.stderr
    assert bad_field.returncode == 1 and "Failed to populate field" in bad_field.stderr
    assert "nope" in bad_field.stderr
    assert bad_type.returncode == 1 and "message type is invalid" in bad_type.stderr


@pytest.mark.timeout(60)
def test_param_get_and_set(talker):
    get, set_, bad, absent = ros2_many(
        ("param", "get", "/fish/talker", "gain"),
        ("param", "set", "/fish/talker", "mode", "fast"),
        ("param", "set", "/fish/talker", "gain", "fast"),
        ("param", "get", "/no/such/node", "gain", "--timeout", "0.5"))
    assert get.stdout == "Integer value is: 3\n", get
    assert set_.stdout == "Set parameter successful\n", set_
    assert bad.returncode == 1 and "Setting parameter failed" in bad.stderr, bad
    assert absent.returncode == 1 and "Node not found" in absent.stderr, absent
    assert ros2("param", "get", "/fish/talker", "mode").stdout == "String value is: fast\n"


# --------------------------------------------------------------------------------------------
# run, usage
# --------------------------------------------------------------------------------------------
def test_run_execs_the_console_script():
    script = BIN / "robofish"
    if not script.exists():
        pytest.skip("robofish console script not installed (bash scripts/setup_venv.sh)")
    r = ros2("run", "robofish_ros", "robofish", "--help", check=False, timeout=60)
    if r.returncode != 0:  # then it must be robofish itself that fails, the same way
        direct = subprocess.run([str(script), "--help"], env=ENV, capture_output=True, text=True,
                                timeout=60)
        assert direct.returncode != 0 and (r.returncode, r.stdout) == (direct.returncode,
                                                                      direct.stdout), r.stderr
    else:
        assert r.stdout.startswith("usage: robofish"), r.stdout
    # arguments, --ros-args included, reach the executable; its exit code is ros2 run's
    r = ros2("run", "robofish_ros", "ros2", "topic", "nope", "--ros-args", "-r", "a:=b",
             check=False)
    assert r.returncode == 2 and "invalid choice: 'nope'" in r.stderr


def test_run_finds_ament_executables(tmp_path):
    (tmp_path / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (tmp_path / "share/ament_index/resource_index/packages/demo_pkg").write_text("")
    exe = tmp_path / "lib/demo_pkg/talk"
    exe.parent.mkdir(parents=True)
    exe.write_text("#!/bin/sh\necho \"args: $*\"\nexit 3\n")
    exe.chmod(0o755)
    env = {**ENV, "AMENT_PREFIX_PATH": str(tmp_path)}
    r = subprocess.run([*ROS2, "run", "demo_pkg", "talk", "a b", "--ros-args", "-p", "x:=1"],
                       env=env, capture_output=True, text=True, timeout=30)
    assert (r.returncode, r.stdout) == (3, "args: a b --ros-args -p x:=1\n"), r.stderr


def test_run_reports_what_is_missing_and_usage():
    no_exe, no_pkg, no_cmd, no_verb, usage = ros2_many(
        ("run", "robofish_ros", "no_such_exe"), ("run", "no_such_package", "x"),
        ("frobnicate",), ("topic", "frobnicate"), ())
    assert no_exe.returncode == 1 and "No executable found" in no_exe.stderr
    assert re.search(r"^  robofish$", no_exe.stderr, re.M)
    assert re.search(r"^  cpg$", no_exe.stderr, re.M)
    assert no_pkg.returncode == 1 and "Package 'no_such_package' not found" in no_pkg.stderr
    assert no_cmd.returncode == 2 and "invalid choice: 'frobnicate'" in no_cmd.stderr
    assert no_cmd.stderr.startswith("usage: ros2 ")
    assert no_verb.returncode == 2 and "usage: ros2 topic" in no_verb.stderr
    assert usage.returncode == 0 and "topic" in usage.stdout and "bag" in usage.stdout


def test_defers_to_a_real_ros2cli(tmp_path):
    fake = tmp_path / "ros2cli"
    fake.mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "cli.py").write_text("import sys\n\ndef main():\n    print('real', sys.argv[1:])\n"
                                 "    return 7\n")
    env = {k: v for k, v in ENV.items() if k != "ROBOFISH_ROS2CLI_STANDIN"}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env.get("PYTHONPATH", "")])
    r = subprocess.run([*ROS2, "topic", "list"], env=env, cwd=ROOT, capture_output=True,
                       text=True, timeout=30)
    assert (r.returncode, r.stdout) == (7, "real ['topic', 'list']\n"), r.stderr


# --------------------------------------------------------------------------------------------
# bags
# --------------------------------------------------------------------------------------------
T0 = 1_700_000_000_000_000_000


def write_bag(path, storage):
    from rclpy.serialization import serialize_message
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    from nav_msgs.msg import Odometry
    from std_msgs.msg import String

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg("int32 x", "nobody_msgs/msg/Unknown"))
    forever = QosTime(0x7FFFFFFF, 0xFFFFFFFF)
    reliable = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
                   forever, forever, QosLiveliness.AUTOMATIC, forever, False)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        chat = w.add_connection("/bag/chatter", "std_msgs/msg/String", typestore=store,
                                offered_qos_profiles=[reliable])
        odom = w.add_connection("/bag/odom", "nav_msgs/msg/Odometry", typestore=store,
                                offered_qos_profiles=[reliable])
        unknown = w.add_connection("/bag/unknown", "nobody_msgs/msg/Unknown", typestore=store)
        w.write(unknown, T0, bytes([0, 1, 0, 0, 7, 0, 0, 0]))
        for i in range(10):
            w.write(chat, T0 + i * 100_000_000, serialize_message(String(data=f"bag {i}")))
            m = Odometry()
            m.pose.pose.position.x = float(i)
            w.write(odom, T0 + i * 100_000_000 + 50_000_000, serialize_message(m))
    return path


@pytest.fixture(params=["mcap", "sqlite3"])
def bag(request, tmp_path):
    return request.param, write_bag(tmp_path / f"bag_{request.param}", request.param)


def test_bag_info(bag):
    storage, path = bag
    text = ros2("bag", "info", str(path)).stdout
    files = sorted(p.name for p in path.iterdir() if p.name != "metadata.yaml")
    assert text.startswith(f"\nFiles:             {files[0]}\nBag size:          ")
    assert f"\nStorage id:        {storage}\n" in text
    assert "\nDuration:          0.950000000s\n" in text
    assert re.search(r"\nStart:             \w{3} [ \d]\d \d{4} \d\d:\d\d:\d\d\.000000000 "
                     r"\(1700000000\.000000000\)\n", text)
    assert "(1700000000.950000000)\nMessages:          21\n" in text
    assert ("Topic information: Topic: /bag/chatter | Type: std_msgs/msg/String | Count: 10 | "
            "Serialization Format: cdr\n") in text
    assert ("\n                   Topic: /bag/odom | Type: nav_msgs/msg/Odometry | Count: 10 | "
            "Serialization Format: cdr\n") in text
    assert ros2("bag", "info", "-t", str(path)).stdout == "/bag/chatter\n/bag/odom\n/bag/unknown\n"


@pytest.mark.timeout(60)
def test_bag_play_reaches_echo(bag, procs):
    storage, path = bag
    chatter = procs.start("topic", "echo", "/bag/chatter", "std_msgs/msg/String", "--once")
    odom = procs.start("topic", "echo", "/bag/odom", "--once", "--field", "pose.pose.position.x")
    # looped, so that a listener that discovers the player late still gets a message
    play = procs.start("bag", "play", str(path), "--rate", "4", "--loop")
    out, err = chatter.communicate(timeout=30)
    assert chatter.returncode == 0 and re.fullmatch(r"data: bag \d\n---\n", out), (out, err)
    out, err = odom.communicate(timeout=30)
    assert odom.returncode == 0 and re.fullmatch(r"\d\.0\n---\n", messages(out)), (out, err)
    rc, _, err = interrupt(play)
    assert rc == 130 and "Traceback" not in err, err
    assert "Ignoring topic '/bag/unknown'" in err and "nobody_msgs/msg/Unknown" in err
    if storage == "mcap":  # once through, at the recorded timing scaled by --rate
        start = time.monotonic()
        ros2("bag", "play", str(path), "--rate", "2", "--topics", "/bag/odom", "--spin-time", "0",
             "--no-wait-for-readers")
        assert time.monotonic() - start > 0.9 / 2
    # the whole bag, once: /bag/unknown cannot be published, so play says so and fails
    r = ros2("bag", "play", str(path), "--rate", "20", "--no-wait-for-readers", check=False)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert ("played 20 of the 21 messages in '" + str(path) + "' (not played: /bag/unknown: 1 message "
            "(message type 'nobody_msgs/msg/Unknown' is not available))") in r.stderr, r.stderr


def test_discovery_patience_comes_from_the_environment(monkeypatch):
    from robofish_ros.ros2cli.direct import PATIENCE_ENV, _patience_from_env
    monkeypatch.delenv(PATIENCE_ENV, raising=False)
    assert _patience_from_env() == 5.0
    monkeypatch.setenv(PATIENCE_ENV, "12.5")
    assert _patience_from_env() == 12.5
    for bad in ("abc", "0", "-1", "inf", "nan"):
        monkeypatch.setenv(PATIENCE_ENV, bad)
        with pytest.raises(SystemExit, match=f"ROBOFISH_ROS2CLI_PATIENCE='{bad}': expected seconds, a finite number > 0"):
            _patience_from_env()
