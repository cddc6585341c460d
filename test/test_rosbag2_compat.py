"""Bags the project did not write: rosbag2's own test bags (metadata versions 4 to 8, MCAP and
sqlite3, split into several files; test/fixtures/rosbag2/README.md) and two version-9 bags
written with the mcap library and sqlite3 directly. Read by ``robofish_ros.bag`` (the reading path
of bag-eval and ``ros2 bag``), checked against the metadata rosbag2 wrote, plain SQL, and rosbags
where rosbags reads them; then played by ``ros2 bag play`` to a subscriber that already waits.

The play tests run every process on this module's own DDS domain (201-232), localhost discovery.
"""

import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from graph_domains import fresh_domain
import yaml

from robofish_ros.bag import BagError, BagWriter, check_bag, open_bag, qos_like
from robofish_ros.bag.metadata import typestore

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "test" / "fixtures" / "rosbag2"
BAGS = sorted(p.name for p in FIXTURES.iterdir() if (p / "metadata.yaml").is_file())
# rosbags 0.11.9 opens these and yields every message: an independent reader to compare with
ROSBAGS_READS = ["cdr_test_mcap", "cdr_test_sqlite3", "test_bag_for_seek_mcap", "v9_mcap",
                 "v9_split_sqlite3", "wbag_mcap"]


def rosbag2_metadata(name):
    return yaml.safe_load((FIXTURES / name / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def test_fixtures_cover_every_version_split_files_and_both_storages():
    seen = {(m["version"], m["storage_identifier"]) for m in map(rosbag2_metadata, BAGS)}
    assert {v for v, _ in seen} == {4, 5, 6, 7, 8, 9}
    assert {s for _, s in seen} == {"mcap", "sqlite3"}
    split = [n for n in BAGS if len(rosbag2_metadata(n)["relative_file_paths"]) > 1]
    assert {rosbag2_metadata(n)["storage_identifier"] for n in split} == {"mcap", "sqlite3"}


@pytest.mark.parametrize("name", BAGS)
def test_every_message_the_metadata_counts_is_read_in_log_time_order(name):
    meta = rosbag2_metadata(name)
    want = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    with open_bag(FIXTURES / name) as bag:
        assert bag.info.version == meta["version"]
        records = list(bag.records())
        assert len(records) == meta["message_count"] == sum(want.values())
        got = {topic: 0 for topic in want}
        for r in records:
            got[r.topic] += 1
        assert got == want
        stamps = [r.log_time for r in records]
        assert stamps == sorted(stamps)
        if name != "wbag_mcap":  # its metadata's times are made up (start 2623 ns, first message 1000 ns)
            assert stamps[0] == meta["starting_time"]["nanoseconds_since_epoch"]
            assert stamps[-1] - stamps[0] == meta["duration"]["nanoseconds"]
        assert all(r.type.count("/") == 2 for r in records)  # 'test_msgs/BasicTypes' normalized
        if meta["storage_identifier"] == "sqlite3":  # a plain SELECT over every file
            rows = []
            for f in meta["relative_file_paths"]:
                db = sqlite3.connect(FIXTURES / name / Path(f).name)
                rows += db.execute("SELECT topics.name, timestamp, data FROM messages JOIN topics "
                                   "ON topics.id = topic_id").fetchall()
                db.close()
            assert sorted((t, s, bytes(d)) for t, s, d in rows) == \
                sorted((r.topic, r.log_time, r.data) for r in records)


@pytest.mark.parametrize("name", ROSBAGS_READS)
def test_same_messages_as_rosbags(name):
    from rosbags.highlevel import AnyReader

    with AnyReader([FIXTURES / name]) as reader:
        theirs = sorted((c.topic, t, bytes(raw)) for c, t, raw in reader.messages())
    with open_bag(FIXTURES / name) as bag:
        ours = sorted((r.topic, r.log_time, r.data) for r in bag.records())
    assert ours == theirs and len(ours) == rosbag2_metadata(name)["message_count"]


def test_the_foxy_talker_decodes_in_both_storages():
    texts = [f"Hello, world! {i}" for i in range(10)]
    for name in ("talker_mcap", "talker_sqlite3"):
        with open_bag(FIXTURES / name) as bag:
            assert [m.data for _, _, m in bag.messages("/topic")] == texts
            logs = [(m.name, m.msg) for _, _, m in bag.messages(["/rosout"])]
            assert logs == [("minimal_publisher", f"Publishing: '{t}'") for t in texts]


def test_types_outside_jazzy_decode_from_the_bags_own_definitions():
    with open_bag(FIXTURES / "cdr_test_mcap") as bag:  # test_msgs: not a Jazzy message package
        basic = [m for _, _, m in bag.messages("/test_topic")]
    assert [m.int32_value for m in basic] == [123, 123, 123] and basic[0].__msgtype__ == "test_msgs/msg/BasicTypes"
    with open_bag(FIXTURES / "convert_a_sqlite3") as bag:  # sqlite3 v5 stores no definitions
        record = next(bag.records("b_basictypes"))
        with pytest.raises(BagError, match=r"topic b_basictypes: message type 'test_msgs/msg/BasicTypes' "
                                           r"is neither a ROS 2 Jazzy type nor defined in the bag"):
            bag.decode(record)


def test_split_bag_reads_across_files_in_order():
    with open_bag(FIXTURES / "v9_split_sqlite3") as bag:
        assert len(bag.info.files) == 2
        assert [m.data for _, _, m in bag.messages("/fish2/count")] == [i * i for i in range(12)]
        assert [m.data for _, _, m in bag.messages("/fish2/chatter")] == [f"v9 message {i}" for i in range(12)]
        late = list(bag.records(start=1_700_000_000_000_000_000 + 1_000_000_000))  # [1.0 s, end)
    assert [r.log_time for r in late] == sorted(r.log_time for r in late) and len(late) == 4


@pytest.mark.parametrize("chunked", [True, False])
def test_mcap_out_of_log_time_order_comes_out_in_order(tmp_path, chunked):
    """An MCAP written by the mcap library with log times shuffled over many small chunks (and one
    without chunks): records come in log-time order, every message once, [start, stop) honoured."""
    from mcap.writer import Writer

    shuffled = list(range(500))
    random.Random(7).shuffle(shuffled)
    path = tmp_path / "shuffled.mcap"
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=256, use_chunking=chunked)
        w.start(profile="ros2", library="test")
        schema = w.register_schema(name="std_msgs/msg/Int32", encoding="ros2msg", data=b"int32 data\n")
        channels = [w.register_channel(topic=t, message_encoding="cdr", schema_id=schema) for t in ("/a", "/b")]
        for k in shuffled:
            w.add_message(channels[k % 2], log_time=10_000 + k, publish_time=10_000 + k,
                          data=b"\x00\x01\x00\x00" + k.to_bytes(4, "little"))
        w.finish()
    with open_bag(path, bare_ok=True) as bag:
        assert [r.log_time - 10_000 for r in bag.records()] == list(range(500))
        assert [m.data for _, _, m in bag.messages("/b")] == list(range(1, 500, 2))
        assert [r.log_time - 10_000 for r in bag.records(["/a"], start=10_100, stop=10_110)] == list(range(100, 110, 2))


def test_bag_eval_reads_through_the_same_path(tmp_path):
    """bag-eval of a bag without episodes: the one clear error, not a rosbags failure."""
    from robofish_ros.apps.bag_eval import read_bag

    with pytest.raises(BagError, match=r"talker_mcap: no episode start events on episode/event in any namespace"):
        read_bag(FIXTURES / "talker_mcap")


def test_info_from_metadata_of_old_versions_and_services():
    from robofish_ros.ros2cli.bag import format_summary, summarize

    text = format_summary(summarize(FIXTURES / "talker_sqlite3"))
    assert "\nStorage id:        sqlite3\n" in text and "\nMessages:          20\n" in text
    assert "Topic: /topic | Type: std_msgs/msg/String | Count: 10 | Serialization Format: cdr" in text
    text = format_summary(summarize(FIXTURES / "services_mcap"))
    assert "\nService:           2\n" in text and "\nMessages:          2\n" in text
    assert "Service: /test_service1 | Type: test_msgs/srv/BasicTypes | Event Count: 4" in text
    text = format_summary(summarize(FIXTURES / "wbag_mcap" / "wbag_3.mcap"))  # one file of a split bag
    assert text.startswith("\nFiles:             wbag_3.mcap\n") and "\nMessages:          1240\n" in text


def test_unknown_versions_and_compression_are_refused_by_name(tmp_path):
    for key, value, message in (("version", 10, r"version 10 is outside the versions this reader knows \(1 to 9\)"),
                                ("compression_format", "zstd", r"compressed bag \(compression_format 'zstd'")):
        bag = tmp_path / f"bad_{key}"
        (bag).mkdir()
        for f in (FIXTURES / "v9_mcap").iterdir():
            (bag / f.name).write_bytes(f.read_bytes())
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())
        meta["rosbag2_bagfile_information"][key] = value
        (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
        with pytest.raises(BagError, match=message):
            check_bag(bag)


# --------------------------------------------------------------------------------------------
# ros2 bag play, to subscribers that exist before it starts
# --------------------------------------------------------------------------------------------
DOMAIN = fresh_domain(range(201, 233))
ENV = {**os.environ, "ROS_DOMAIN_ID": DOMAIN, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
       "ROBOFISH_ROS2CLI_STANDIN": "1", "PYTHONUNBUFFERED": "1", "ROBOFISH_ROS2CLI_PATIENCE": "20"}
ROS2 = [sys.executable, "-m", "robofish_ros.ros2cli.main"]

LISTENER = r"""
import functools, json, sys, threading
import rclpy
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from robofish_ros.ros2cli import msgutil

rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node("listener")
seen = {}
for spec in sys.argv[1:]:  # TOPIC=TYPE=FIELD=RELIABILITY[=DURABILITY]
    topic, msgtype, fieldname, reliability, *durability = spec.split("=")
    qos = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy[reliability.upper()],
                     durability=QoSDurabilityPolicy[(durability or ["volatile"])[0].upper()])
    key = f"{topic} {reliability}"
    seen[key] = []
    node.create_subscription(msgutil.get_message_class(msgtype), topic,
                             lambda m, k=key, f=fieldname: seen[k].append(functools.reduce(getattr, f.split("."), m)), qos)
stop = threading.Event()
threading.Thread(target=lambda: (sys.stdin.readline(), stop.set()), daemon=True).start()
print("ready", flush=True)
while not stop.is_set():
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps(seen), flush=True)
"""


class Listener:
    def __init__(self, *specs):
        self.proc = subprocess.Popen([sys.executable, "-c", LISTENER, *specs], env=ENV, cwd=ROOT, text=True,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        line = self.proc.stdout.readline()
        assert line == "ready\n", (line, self.proc.stderr.read() if self.proc.poll() is not None else "")

    def received(self):
        """What arrived, once the last messages had a moment to land."""
        import time

        time.sleep(1.0)
        out, err = self.proc.communicate("stop\n", timeout=20)
        assert self.proc.returncode == 0, err
        return json.loads(out.strip().splitlines()[-1])

    def close(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture
def listeners():
    made = []

    def make(*specs):
        made.append(Listener(*specs))
        return made[-1]

    yield make
    for listener in made:
        listener.close()


def play(*args, timeout=60):
    return subprocess.run([*ROS2, "bag", "play", *map(str, args)], env=ENV, cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.timeout(90)
@pytest.mark.parametrize("name", ["talker_mcap", "talker_sqlite3"])
def test_play_foxy_talker_delivers_all_20(name, listeners):
    listener = listeners("/topic=std_msgs/msg/String=data=reliable",
                         "/rosout=rcl_interfaces/msg/Log=msg=reliable=transient_local")
    r = play(FIXTURES / name, "--rate", "10")
    assert r.returncode == 0, r.stderr
    got = listener.received()
    assert got["/topic reliable"] == [f"Hello, world! {i}" for i in range(10)]
    assert [m for m in got["/rosout reliable"] if m.startswith("Publishing")] == \
        [f"Publishing: 'Hello, world! {i}'" for i in range(10)]


@pytest.mark.timeout(90)
def test_play_split_v9_bag_in_order(listeners):
    listener = listeners("/fish2/count=std_msgs/msg/Int32=data=reliable",
                         "/fish2/chatter=std_msgs/msg/String=data=best_effort")
    r = play(FIXTURES / "v9_split_sqlite3", "--rate", "4")
    assert r.returncode == 0, r.stderr
    got = listener.received()
    assert got["/fish2/count reliable"] == [i * i for i in range(12)]
    assert got["/fish2/chatter best_effort"] == [f"v9 message {i}" for i in range(12)]


@pytest.mark.timeout(60)
def test_play_that_cannot_publish_the_bag_says_so_and_fails():
    r = play(FIXTURES / "convert_a_sqlite3", "--no-wait-for-readers")  # test_msgs are not installed
    assert r.returncode == 1
    assert "Ignoring topic 'b_basictypes': message type 'test_msgs/msg/BasicTypes' is not available" in r.stderr
    assert "none of its 2 topics can be published (150 messages not played)" in r.stderr


class _FakeDirect:
    """Just enough of DirectNode for Player.wait_for_readers: one subscription with the
    publisher's QoS, one whose QoS no publisher of it can match (transient local vs volatile)."""

    def __init__(self, publisher, match_after):
        from rclpy.qos import DurabilityPolicy, QoSProfile

        self.publisher, self.match_after, self.polls = publisher, match_after, 0
        subscriptions = [QoSProfile(depth=10), QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)]
        self.node = type("Node", (), {
            "get_name": lambda _: "rosbag2_player", "get_namespace": lambda _: "/",
            "get_node_names_and_namespaces": lambda _: [("_ros2cli_1", "/"), ("rosbag2_player", "/")],
            "get_subscriptions_info_by_topic": lambda _, topic: [type("Info", (), {"qos_profile": q})()
                                                                  for q in subscriptions]})()

    def spin(self, seconds):
        pass

    def wait_for(self, predicate, timeout):
        for _ in range(20):
            self.polls += 1
            if self.polls >= self.match_after:
                self.publisher.matched = 1
            if predicate():
                return True
        return False


def test_play_waits_until_its_publishers_matched_the_subscriptions_it_can_match():
    from rclpy.qos import QoSProfile

    from robofish_ros.ros2cli.bag import Player

    publisher = type("Publisher", (), {"qos_profile": QoSProfile(depth=10), "matched": 0,
                                       "get_subscription_count": lambda self: self.matched})()
    for match_after, unmatched in ((5, {}), (99, {"/fish1/odom": (1, 0)})):
        publisher.matched = 0
        player = Player.__new__(Player)
        player.direct, player.publishers, player.skipped = _FakeDirect(publisher, match_after), {"/fish1/odom": publisher}, {}
        assert player.wait_for_readers(0.5, 20.0) == unmatched
        assert player.direct.polls >= min(match_after, 20)


@pytest.mark.timeout(90)
def test_own_bag_start_is_not_lost(tmp_path, listeners):
    """A subscriber already waiting gets every message of a project bag played fast (the 1,213 of
    1,360 odometry messages of the issue): play waits until its publisher has matched it."""
    ts = typestore()
    types = ts.types
    bag = tmp_path / "own"
    n = 200
    with BagWriter(bag, "mcap") as w:
        w.add_topic("/fish1/odom", "nav_msgs/msg/Odometry", [qos_like("reliable", "volatile", 10)])
        for i in range(n):
            odom = types["nav_msgs/msg/Odometry"](
                header=types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=i, nanosec=0),
                                                    frame_id="world"),
                child_frame_id="fish1/base_link",
                pose=types["geometry_msgs/msg/PoseWithCovariance"](
                    pose=types["geometry_msgs/msg/Pose"](
                        position=types["geometry_msgs/msg/Point"](x=float(i), y=0.0, z=0.0),
                        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
                    covariance=__import__("numpy").zeros(36)),
                twist=types["geometry_msgs/msg/TwistWithCovariance"](
                    twist=types["geometry_msgs/msg/Twist"](
                        linear=types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                        angular=types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
                    covariance=__import__("numpy").zeros(36)))
            w.write("/fish1/odom", 1_700_000_000_000_000_000 + i * 50_000_000,
                    bytes(ts.serialize_cdr(odom, "nav_msgs/msg/Odometry")))
    listener = listeners("/fish1/odom=nav_msgs/msg/Odometry=pose.pose.position.x=reliable",
                         "/fish1/odom=nav_msgs/msg/Odometry=pose.pose.position.x=best_effort")
    r = play(bag, "--rate", "10", "--wait-for-all-acked", "5000")  # 200 Hz for 1 s
    assert r.returncode == 0, r.stderr
    got = listener.received()
    assert check_bag(bag).counts["/fish1/odom"] == n
    assert got["/fish1/odom reliable"] == [float(i) for i in range(n)]
    assert got["/fish1/odom best_effort"] == [float(i) for i in range(n)]
