"""robofish_ros.bag offline (no ROS graph): write both storages and read them back with rosbags and
with the independent ``mcap`` reader + ``mcap_ros2`` decoder (sqlite: plain sqlite3); QoS in the
metadata; a writer killed with SIGKILL -> ``recover`` -> complete; clear errors for bad folders.
Run as a script (``python test/test_bag.py writer FOLDER STORAGE``) this file is the killed writer.
"""

import shutil
import signal
import sqlite3
import struct
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

HERE = Path(__file__).resolve()
FLOAT64 = "std_msgs/msg/Float64"


def float64_cdr(x: float) -> bytes:
    return b"\x00\x01\x00\x00" + struct.pack("<d", x)


def writer_child(folder: str, storage: str) -> int:
    """Float64 n at wall-clock log time, ~2 kHz, until killed; prints (n, time) every 100."""
    from robofish_ros.bag import BagWriter

    assert "rclpy" not in sys.modules, "robofish_ros.bag must not import rclpy"
    w = BagWriter(folder, storage)
    w.add_topic("/x", FLOAT64, [{"history": "keep_last", "depth": 10, "reliability": "reliable",
                                 "durability": "volatile", "deadline": {"sec": 0, "nsec": 0},
                                 "lifespan": {"sec": 0, "nsec": 0}, "liveliness": "automatic",
                                 "liveliness_lease_duration": {"sec": 0, "nsec": 0},
                                 "avoid_ros_namespace_conventions": False}])
    w.add_topic("/never", "std_msgs/msg/String", [])
    n = 0
    while True:
        w.write("/x", time.time_ns(), float64_cdr(float(n)))
        n += 1
        if n % 100 == 0:
            print(n, time.time_ns(), flush=True)
        time.sleep(0.0005)


if __name__ == "__main__" and len(sys.argv) > 1 and sys.argv[1] == "writer":
    sys.exit(writer_child(sys.argv[2], sys.argv[3]))


from robofish_ros.bag import (BagError, BagWriter, add_tf_from_odometry, check_bag,  # noqa: E402
                              open_bag, qos_like, qos_profiles, recover, tf_from_odometry,
                              write_tf_from_odometry)
from robofish_ros.bag.metadata import typestore  # noqa: E402

LATCHED = qos_like("reliable", "transient_local", 1)
DATA = qos_like("reliable", "volatile", 10)


def _odom(ts, i: int) -> bytes:
    T = ts.types
    m = T["nav_msgs/msg/Odometry"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=5),
                                        frame_id="world"),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=1.0 * i, y=-2.0, z=0.0),
                                             orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.6, w=0.8)),
            covariance=__import__("numpy").zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=0.1, y=0.0, z=0.0),
                                               angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
            covariance=__import__("numpy").zeros(36)))
    return bytes(ts.serialize_cdr(m, "nav_msgs/msg/Odometry"))


def _string(ts, text: str) -> bytes:
    S = ts.types["std_msgs/msg/String"]
    return bytes(ts.serialize_cdr(S(data=text), S.__msgtype__))


def _write_sample(folder: Path, storage: str, n: int = 50, **kw) -> None:
    ts = typestore()
    with BagWriter(folder, storage, **kw) as w:
        w.add_topic("/episode/event", "std_msgs/msg/String", [LATCHED])
        w.add_topic("/odom", "nav_msgs/Odometry", [DATA, DATA])  # two publishers, two profiles
        w.add_topic("/idle", FLOAT64, [])
        w.write("/episode/event", 1_000, _string(ts, '{"event": "start"}'))
        for i in range(n):
            t = 1_000 + (i + 1) * 10_000_000
            w.write("/odom", t, _odom(ts, i))
            write_tf_from_odometry(w, _odom(ts, i), t)


# ------------------------------------------------------------------------------- round trip
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip_rosbags_and_independent_reader(tmp_path, storage):
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "run1"
    _write_sample(bag, storage)
    ext = ".mcap" if storage == "mcap" else ".db3"
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", f"run1_0{ext}"]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == storage
    assert meta["relative_file_paths"] == [f"run1_0{ext}"] and meta["message_count"] == 101
    by_name = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert {k: v["message_count"] for k, v in by_name.items()} == {"/episode/event": 1, "/odom": 50, "/idle": 0,
                                                                   "/tf": 50}
    ev = by_name["/episode/event"]["topic_metadata"]
    assert ev["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert ev["offered_qos_profiles"][0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert len(by_name["/odom"]["topic_metadata"]["offered_qos_profiles"]) == 2
    assert by_name["/odom"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")

    with AnyReader([bag]) as r:
        conns = {c.topic: c for c in r.connections}
        assert conns["/episode/event"].ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        got = [(c.topic, t, r.deserialize(raw, c.msgtype)) for c, t, raw in r.messages()]
    assert len(got) == 101 and got[0][0] == "/episode/event" and got[0][2].data == '{"event": "start"}'
    odom = [m for topic, _, m in got if topic == "/odom"]
    assert [m.pose.pose.position.x for m in odom] == [float(i) for i in range(50)]

    if storage == "mcap":  # the independent reader: mcap + mcap_ros2, decoding from the stored schemas
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        with open(bag / "run1_0.mcap", "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            decoded = [(ch.topic, msg.log_time, d) for _, ch, msg, d in reader.iter_decoded_messages()]
            md = {m.name: m.metadata for m in reader.iter_metadata()}
        assert summary.statistics.message_count == 101
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas["nav_msgs/msg/Odometry"].encoding == "ros2msg"
        assert schemas["nav_msgs/msg/Odometry"].data.decode() == typestore().generate_msgdef(
            "nav_msgs/msg/Odometry", ros_version=2)[0]
        ch = {c.topic: c for c in summary.channels.values()}
        assert ch["/odom"].message_encoding == "cdr"
        assert qos_profiles(ch["/episode/event"].metadata["offered_qos_profiles"]) == [LATCHED]
        assert "serialized_metadata" in md["rosbag2"]
        tf = [d for topic, _, d in decoded if topic == "/tf"]
        assert tf[3].transforms[0].transform.translation.x == 3.0
        assert [d.pose.pose.position.x for topic, _, d in decoded if topic == "/odom"][:3] == [0.0, 1.0, 2.0]
    else:  # the independent reader: plain sqlite3
        db = sqlite3.connect(bag / "run1_0.db3")
        assert db.execute("SELECT schema_version FROM schema").fetchone()[0] == 4
        rows = dict(db.execute("SELECT name, offered_qos_profiles FROM topics"))
        assert qos_profiles(rows["/episode/event"]) == [LATCHED]
        n = db.execute("SELECT count(*) FROM messages JOIN topics ON topics.id = topic_id "
                       "WHERE name = '/odom'").fetchone()[0]
        assert n == 50
        assert db.execute("SELECT count(*) FROM metadata").fetchone()[0] == 1
        db.close()
        assert not list(bag.glob("*-wal"))

    info = check_bag(bag)
    assert info.message_count == 101 and info.counts["/idle"] == 0
    rep = recover(bag)
    assert rep.action == "none" and "nothing to recover" in str(rep)
    with open_bag(bag) as b:
        assert sum(1 for _ in b.messages("/tf")) == 50
        assert list(b.raw_messages("/nope")) == []


def test_qos_forms_agree():
    """rclpy-like profiles, v8 YAML (ints) and v9 dicts all give rosbag2's v9 list."""
    inf = SimpleNamespace(nanoseconds=9223372036854775807)
    rclpy_like = SimpleNamespace(history=SimpleNamespace(name="KEEP_LAST"), depth=1,
                                 reliability=SimpleNamespace(name="RELIABLE"),
                                 durability=SimpleNamespace(name="TRANSIENT_LOCAL"), deadline=inf, lifespan=inf,
                                 liveliness=SimpleNamespace(name="AUTOMATIC"), liveliness_lease_duration=inf,
                                 avoid_ros_namespace_conventions=False)
    v8 = ("- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n  deadline: {sec: 9223372036, "
          "nsec: 854775807}\n  lifespan: {sec: 9223372036, nsec: 854775807}\n  liveliness: 1\n"
          "  liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}\n"
          "  avoid_ros_namespace_conventions: false")
    assert qos_profiles(rclpy_like) == qos_profiles([LATCHED]) == qos_profiles(v8) == [LATCHED]
    assert qos_profiles(None) == qos_profiles("") == []


def test_never_overwrites(tmp_path):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "keep.txt").write_text("x")
    with pytest.raises(BagError, match="not empty"):
        BagWriter(tmp_path / "old")
    assert (tmp_path / "old" / "keep.txt").read_text() == "x"
    (tmp_path / "empty").mkdir()
    BagWriter(tmp_path / "empty", flush_interval=0).close()  # an empty folder is fine
    with pytest.raises(BagError, match="storage 'rosbag'"):
        BagWriter(tmp_path / "new", "rosbag")


def test_metadata_at_open_and_after_flush(tmp_path):
    w = BagWriter(tmp_path / "b", flush_interval=0)
    meta = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 0 and meta["topics_with_message_count"] == []
    w.add_topic("/x", FLOAT64, [DATA])
    for i in range(3):
        w.write("/x", 10 + i, float64_cdr(i))
    w.flush()
    meta = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 3 and meta["duration"]["nanoseconds"] == 2
    with pytest.raises(BagError, match="was not added"):
        w.write("/y", 0, b"")
    w.close()
    assert w.close() == {"/x": 3}  # idempotent
    with pytest.raises(BagError, match="closed"):
        w.write("/x", 0, b"")


def test_metadata_yaml_is_the_text_pythons_yaml_writes(tmp_path):
    """metadata.yaml is written with libyaml's emitter where PyYAML has it (bag.metadata.dump_yaml): the
    text of what the recorder writes must be exactly yaml.safe_dump's, for a bag's metadata with QoS profiles, custom data that
    needs quoting (a number, a boolean word, a colon, a long line, non-ASCII) and a topic name of 200
    characters."""
    from robofish_ros.bag.metadata import dump_metadata, serialized_metadata

    custom = {"run": "0042", "flag": "yes", "note": "a: b # c", "text": "a long line " * 20, "name": "Fisch \u00e4 \u2192"}
    with BagWriter(tmp_path / "b", flush_interval=0, custom_data=custom) as w:
        w.add_topic("/odom", "nav_msgs/msg/Odometry", [DATA, LATCHED])
        w.add_topic("/" + "t" * 199, FLOAT64, [])
        w.write("/odom", 5, _odom(typestore(), 0))
    meta = {"rosbag2_bagfile_information": yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]}
    text = (tmp_path / "b" / "metadata.yaml").read_text()
    assert text == yaml.safe_dump(meta, sort_keys=False, default_flow_style=False) == dump_metadata(meta)
    assert serialized_metadata(meta) == yaml.safe_dump(meta["rosbag2_bagfile_information"], sort_keys=False,
                                                       default_flow_style=False).strip()
    assert meta["rosbag2_bagfile_information"]["custom_data"] == custom


# ------------------------------------------------------------------------------- SIGKILL
@pytest.mark.timeout(60)
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkill_then_recover(tmp_path, storage):
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "killed"
    p = subprocess.Popen([sys.executable, str(HERE), "writer", str(bag), storage], stdout=subprocess.PIPE,
                         text=True)
    try:
        last = first = p.stdout.readline()  # writing has begun
        assert first, "writer child did not start"
        t0 = time.monotonic()
        # 1.5 s of writing and at least 1000 messages (a loaded machine writes slower): the child prints every 100
        while last and (time.monotonic() - t0 < 1.5 or int(last.split()[0]) < 1000):
            last = p.stdout.readline()
    finally:
        p.send_signal(signal.SIGKILL)
        t_kill = time.time_ns()
        out, _ = p.communicate(timeout=10)
    written = int((last + out).split()[-2])
    assert written >= 1000

    with pytest.raises(BagError, match="recover") as e:
        check_bag(bag)
    assert str(bag) in str(e.value)

    rep = recover(bag)
    assert rep.action == "rewritten" and f"recovered {rep.messages} messages" in str(rep)
    info = check_bag(bag)
    assert set(info.topics) == {"/x", "/never"}  # /never had no message: known from the stale metadata
    with AnyReader([bag]) as r:
        times, values = [], []
        for c, t, raw in r.messages():
            times.append(t)
            values.append(r.deserialize(raw, c.msgtype).data)
    assert len(times) == rep.messages == info.message_count == rep.counts["/x"]
    assert values == [float(i) for i in range(len(values))]  # a prefix, no hole
    assert t_kill - times[-1] < 1.0e9, f"lost {(t_kill - times[-1]) / 1e9:.2f} s before the kill"
    if storage == "mcap":
        from mcap.reader import make_reader

        with open(bag / "killed_0.mcap", "rb") as f:
            assert sum(1 for _ in make_reader(f).iter_messages()) == len(times)
    again = recover(bag)
    assert again.action == "none" and again.messages == rep.messages


# ------------------------------------------------------------------------------- bad folders
def test_clear_errors(tmp_path):
    with pytest.raises(BagError, match="no such bag folder"):
        check_bag(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match=r"empty.*empty folder"):
        check_bag(tmp_path / "empty")
    with pytest.raises(BagError, match="empty folder"):
        recover(tmp_path / "empty")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("hello")
    with pytest.raises(BagError, match=r"foreign: not a rosbag2 bag.*notes\.txt"):
        check_bag(foreign)
    with pytest.raises(BagError, match="not a rosbag2 bag"):
        recover(foreign)
    (foreign / "metadata.yaml").write_text("just: text\n")
    with pytest.raises(BagError, match="not rosbag2 metadata"):
        open_bag(foreign)

    _write_sample(tmp_path / "good", "mcap", n=5)
    with pytest.raises(BagError, match="data file of a bag"):
        check_bag(tmp_path / "good" / "good_0.mcap")
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "metadata.yaml").write_text((tmp_path / "good" / "metadata.yaml").read_text()
                                        .replace("good_0.mcap", "fake_0.mcap"))
    (fake / "fake_0.mcap").write_bytes(b"PK\x03\x04 a zip, not an MCAP file")
    with pytest.raises(BagError, match=r"fake_0\.mcap: not an MCAP file"):
        check_bag(fake)
    (fake / "fake_0.mcap").unlink()
    with pytest.raises(BagError, match=r"names fake_0\.mcap, which is missing"):
        check_bag(fake)


def test_truncated_mcap_recovers_complete_chunks(tmp_path):
    bag = tmp_path / "cut"
    _write_sample(bag, "mcap", n=200, chunk_size=2048)
    f = bag / "cut_0.mcap"
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    with pytest.raises(BagError, match=r"cut_0\.mcap: truncated.*recover"):
        check_bag(bag)
    with pytest.raises(BagError, match="truncated"):
        open_bag(bag)
    rep = recover(bag)
    assert 50 < rep.messages < 401 and "dropped" in str(rep)
    with open_bag(bag) as b:
        odom = [m.pose.pose.position.x for _, _, m in b.messages("/odom")]
    assert odom == [float(i) for i in range(len(odom))]


def test_unfinalised_sqlite_and_foreign_db(tmp_path):
    bag = tmp_path / "db"
    w = BagWriter(bag, "sqlite3", flush_interval=0)
    w.add_topic("/x", FLOAT64, [DATA])
    for i in range(10):
        w.write("/x", i, float64_cdr(i))
    w.flush()  # committed into the WAL
    w.write("/x", 99, float64_cdr(99))  # not committed
    shutil.copytree(bag, snap := tmp_path / "snap")  # what a kill leaves: db3 + db3-wal
    (snap / "db_0.db3").rename(snap / "snap_0.db3")
    (snap / "db_0.db3-wal").rename(snap / "snap_0.db3-wal")
    (snap / "metadata.yaml").write_text((bag / "metadata.yaml").read_text().replace("db_0.db3", "snap_0.db3"))
    with pytest.raises(BagError, match=r"snap_0\.db3: not finalised.*-wal.*recover"):
        check_bag(snap)
    with pytest.raises(BagError, match="locked"):
        recover(bag)  # the writer still holds it
    rep = recover(snap)
    assert rep.messages == 10 and "folded snap_0.db3-wal" in str(rep)
    assert check_bag(snap).counts == {"/x": 10}
    w.close()
    assert check_bag(bag).counts == {"/x": 11}

    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "metadata.yaml").write_text((snap / "metadata.yaml").read_text().replace("snap_0.db3", "bad_0.db3"))
    (bad / "bad_0.db3").write_bytes(b"\x00" * 100)
    with pytest.raises(BagError, match=r"bad_0\.db3: not an SQLite database"):
        check_bag(bad)


def test_tf_from_odometry_and_post_pass(tmp_path):
    from robofish_ros.bag.tf import _tf_via_typestore

    ts = typestore()
    for frame, child in (("", ""), ("w", "c"), ("map", "fish1/base_link"), ("world12", "b")):
        m = ts.deserialize_cdr(_odom(ts, 3), "nav_msgs/msg/Odometry")
        m.header.frame_id, m.child_frame_id = frame, child
        cdr = bytes(ts.serialize_cdr(m, "nav_msgs/msg/Odometry"))
        for override in ((None, None), ("odom", "body")):  # the direct CDR path equals rosbags', byte for byte
            assert tf_from_odometry(cdr, *override) == _tf_via_typestore(cdr, *override)
    tf = ts.deserialize_cdr(tf_from_odometry(_odom(ts, 7)), "tf2_msgs/msg/TFMessage").transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id, tf.header.stamp.sec) == ("world", "base_link", 7)
    assert (tf.transform.translation.x, tf.transform.translation.y) == (7.0, -2.0)
    assert (tf.transform.rotation.z, tf.transform.rotation.w) == (0.6, 0.8)
    src = tmp_path / "src"
    with BagWriter(src, flush_interval=0) as w:
        w.add_topic("/odom", "nav_msgs/msg/Odometry", [DATA])
        for i in range(4):
            w.write("/odom", i, _odom(ts, i))
    counts = add_tf_from_odometry(src, tmp_path / "dst")
    assert counts == {"/odom": 4, "/tf": 4}
    with open_bag(tmp_path / "dst") as b:
        assert [m.transforms[0].transform.translation.x for _, _, m in b.messages("/tf")] == [0.0, 1.0, 2.0, 3.0]


def test_libyaml_reads_and_writes_metadata_as_pyyaml_does():
    """metadata.yaml is read with libyaml's parser and written with its emitter (a fifth to a tenth of the
    time): the same values as PyYAML's own safe loader for every bag rosbag2 itself wrote (test/fixtures),
    and text that PyYAML's own loader reads back as the same values (libyaml folds a double-quoted string
    with escapes, as older bags' QoS strings are, at other places than PyYAML's emitter: the text of those
    differs; the recorder's own is the same text, test_metadata_yaml_is_the_text_pythons_yaml_writes)."""
    from robofish_ros.bag import metadata

    if not getattr(yaml, "__with_libyaml__", False):
        pytest.skip("this PyYAML has no libyaml: both are PyYAML's own")
    assert metadata._LOADER is yaml.CSafeLoader and metadata._DUMPER is yaml.CSafeDumper
    files = sorted((Path(__file__).parent / "fixtures" / "rosbag2").glob("*/metadata.yaml"))
    assert len(files) >= 5
    for f in files:
        text = f.read_text()
        assert yaml.load(text, Loader=metadata._LOADER) == yaml.safe_load(text), f
        info = yaml.safe_load(text)
        assert yaml.safe_load(metadata.dump_metadata(info)) == info, f
