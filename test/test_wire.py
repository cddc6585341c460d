"""The loop's wire formats: Odometry read from its CDR bytes equals rclpy's deserialization; the
state rows round-trip."""

import math

import numpy as np
import pytest


# ("", "abc"): the child frame's end falls exactly on the pose's 8-byte boundary (no padding)
@pytest.mark.parametrize("frame,child", [("world", "base_link"), ("", ""), ("w" * 7, "c" * 13), ("odom", "a"), ("", "abc")])
def test_odometry_fields_match_rclpy(frame, child):
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    from robofish_ros.nodes.wire import odometry_fields

    rng = np.random.default_rng(len(frame) * 31 + len(child))
    o = Odometry()
    o.header.frame_id, o.child_frame_id = frame, child
    o.header.stamp.sec, o.header.stamp.nanosec = 12345, 678901234
    v = rng.normal(size=8)
    o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z = v[:3]
    o.pose.pose.orientation.z, o.pose.pose.orientation.w = math.sin(v[3]), math.cos(v[3])
    o.pose.covariance = list(rng.normal(size=36))
    o.twist.twist.linear.x, o.twist.twist.linear.y = v[4:6]
    o.twist.twist.angular.z = v[6]
    o.twist.covariance = list(rng.normal(size=36))
    got = odometry_fields(serialize_message(o))
    assert got == (12345 * 10**9 + 678901234, v[0], v[1], math.sin(v[3]), math.cos(v[3]), v[4], v[5], v[6])


def test_state_rows_round_trip():
    from robofish_ros.core import layout
    from robofish_ros.core.sim import FishModel
    from robofish_ros.nodes import wire
    m = FishModel.from_config()
    S = np.random.default_rng(0).normal(size=(1, layout.STATE_DIM))
    INP = m.inputs(1, lam=0.7, kappa=1.2)
    fish = np.array([[1.5, *wire.fish_row(S[0], (0.1, -0.2, 3.0, -4.0))]])
    cpg = np.array([[1.5, *wire.cpg_row(S[0], INP[0])]])
    S2, INP2 = wire.states_from_rows(fish, cpg, direct=False)
    np.testing.assert_array_equal(S2, S)
    np.testing.assert_array_equal(INP2, INP)
    np.testing.assert_array_equal(wire.joints_of(fish), [[0.1, -0.2, 3.0, -4.0]])


def test_a_timed_array_sent_as_bytes_is_the_message_rclpy_reads():
    """The loop publishes its arrays as CDR bytes it builds itself (common.timed_array_cdr): rclpy's own
    deserialiser must read them as timed_array's message, field for field, and rclpy's serialiser must
    give as many bytes, for labels of every length modulo 4 (their padding), none, and up to 80 values."""
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    from robofish_ros.nodes.common import timed_array
    from robofish_ros.nodes.wire import timed_array_cdr

    rng = np.random.default_rng(5)
    cases = [([], 0), ([("", 1)], 1), ([("a", 3)], 3), ([("stage", 20), ("cmd", 2)], 40),
             ([("xy", 2), ("abcdefg", 1), ("q", 2)], 4), ([("k", 80)], 80)]
    for dims, n in cases:
        values = list(rng.normal(size=n))
        sent = timed_array_cdr(-1.5e-3, values, dims)
        want = timed_array(-1.5e-3, values, dims)
        got = deserialize_message(sent, Float64MultiArray)
        assert got == want and list(got.data) == [-1.5e-3, *values], dims
        assert len(sent) == len(serialize_message(want)), dims
        assert timed_array(-1.5e-3, values, dims, serialized=True) == sent


@pytest.mark.parametrize("frame,child", [("world", "base_link"), ("", ""), ("w" * 7, "fish12/base_link")])
def test_the_messages_a_node_writes_as_bytes_are_what_rclpy_reads(frame, child):
    """Odometry, JointState, LaserScan, TwistStamped, Clock and DiagnosticArray written by wire's CdrWriter: rclpy's deserialiser reads each as
    the message built the ordinary way and sent through rclpy's serialiser (a float32 field of a built
    message holds a Python float until then), for frame names of every length modulo 4 and odd counts."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from builtin_interfaces.msg import Time as TimeMsg
    from rosgraph_msgs.msg import Clock
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState, LaserScan

    from robofish_ros.nodes import common
    from robofish_ros.nodes.wire import (clock_cdr, diagnostic_array_cdr, joint_state_cdr, laser_scan_cdr, odometry_cdr,
                                         twist_stamped_cdr)

    rng = np.random.default_rng(len(frame) + 7 * len(child))
    ns = 1_234_567_890_123
    x, y, psi, vx, vy, wz = rng.normal(size=6)
    want = common.odometry(common.time_of_ns(ns), child, x, y, psi, (vx, vy), wz)
    want.header.frame_id = frame
    got = deserialize_message(odometry_cdr(ns, frame, child, x, y, math.sin(0.5 * psi), math.cos(0.5 * psi), vx, vy,
                                           wz), Odometry)
    assert got == want
    names = ["joint1", "joint2", "j3"][:1 + len(frame) % 3]
    pos, vel = list(rng.normal(size=len(names))), list(rng.normal(size=len(names)))
    js = JointState(name=names, position=pos, velocity=vel)
    js.header.stamp, js.header.frame_id = common.time_of_ns(ns), frame
    assert deserialize_message(joint_state_cdr(ns, frame, names, pos, vel), JointState) == js
    ranges = rng.uniform(0, 4, 11)
    scan = LaserScan(angle_min=-1.5, angle_max=1.5, angle_increment=0.3, range_min=0.0, range_max=4.0,
                     ranges=ranges.astype(np.float32).tolist())
    scan.header.stamp, scan.header.frame_id = common.time_of_ns(ns), frame
    sent = laser_scan_cdr(ns, frame, -1.5, 1.5, 0.3, 0.0, 4.0, ranges)
    assert deserialize_message(sent, LaserScan) == deserialize_message(serialize_message(scan), LaserScan)
    assert len(sent) == len(serialize_message(scan))
    tw = TwistStamped()
    tw.header.stamp, tw.header.frame_id = common.time_of_ns(ns), frame
    tw.twist.linear.x, tw.twist.linear.y = vx, vy
    sent = twist_stamped_cdr(ns, frame, vx, vy)
    assert deserialize_message(sent, TwistStamped) == tw and len(sent) == len(serialize_message(tw))
    assert deserialize_message(clock_cdr(ns), Clock) == Clock(clock=common.time_of_ns(ns))
    assert clock_cdr(ns) == serialize_message(Clock(clock=common.time_of_ns(ns)))
    assert deserialize_message(clock_cdr(7_000_000_003), Clock).clock == TimeMsg(sec=7, nanosec=3)  # just past 7 s
    pairs = [("rejected_" + frame, "3"), (child, "")][:len(frame) % 3]
    st = DiagnosticStatus(level=bytes([len(child) % 3]), name="/" + child, message=frame * 2, hardware_id=child[:3],
                          values=[KeyValue(key=k, value=v) for k, v in pairs])
    diag = DiagnosticArray(status=[st])
    diag.header.stamp = common.time_of_ns(ns)
    sent = diagnostic_array_cdr(ns, len(child) % 3, "/" + child, frame * 2, child[:3], pairs)
    assert deserialize_message(sent, DiagnosticArray) == diag and len(sent) == len(serialize_message(diag))


def test_the_templates_write_what_the_field_by_field_writer_writes():
    """Odometry, TwistStamped, JointState and LaserScan come from compiled templates (wire.CdrTemplate); the same
    messages written field by field with CdrWriter are the same bytes, for frame names of every length modulo 8,
    0 to 3 joints (positions and velocities of other counts too) and 0 to 12 beams, each layout twice (the
    second from the cache)."""
    from robofish_ros.nodes.wire import CdrWriter, joint_state_cdr, laser_scan_cdr, odometry_cdr, twist_stamped_cdr

    rng = np.random.default_rng(3)
    for k in range(16):
        frame, child, ns = "f" * (k % 8), "c" * (k // 2), int(rng.integers(0, 10**18))
        for _ in range(2):
            x, y, qz, qw, vx, vy, wz = rng.normal(size=7)
            want = (CdrWriter().stamp(ns).string(frame).string(child).f64(x, y, 0.0, 0.0, 0.0, qz, qw).f64(*[0.0] * 36)
                    .f64(vx, vy, 0.0, 0.0, 0.0, wz).f64(*[0.0] * 36).result())
            assert odometry_cdr(ns, frame, child, x, y, qz, qw, vx, vy, wz) == want, k
            assert twist_stamped_cdr(ns, frame, vx, vy) == CdrWriter().stamp(ns).string(frame).f64(
                vx, vy, 0.0, 0.0, 0.0, 0.0).result(), k
            names = ["joint1", "joint2", "j3"][:k % 4]
            pos, vel = list(rng.normal(size=len(names))), list(rng.normal(size=(len(names) + k) % 3))
            want = CdrWriter().stamp(ns).string(frame).strings(names).f64_seq(pos).f64_seq(vel).f64_seq(()).result()
            assert joint_state_cdr(ns, frame, names, pos, vel) == want, k
            ranges = rng.uniform(0, 4, k % 13)
            a = rng.normal(size=5)
            want = CdrWriter().stamp(ns).string(frame).f32(a[0], a[1], a[2], 0.0, 0.0, a[3], a[4]).f32_seq(ranges) \
                .f32_seq(()).result()
            assert laser_scan_cdr(ns, frame, *a[:3], a[3], a[4], ranges) == want, k


def test_odometry_fields_refuses_what_is_no_little_endian_cdr():
    from robofish_ros.nodes.wire import odometry_cdr, odometry_fields

    good = odometry_cdr(5, "world", "base_link", 1.0, 2.0, 0.0, 1.0, 0.1, 0.2, 0.3)
    assert odometry_fields(good)[:3] == (5, 1.0, 2.0)
    for bad in (b"", b"\x00\x01\x00", b"\x00\x00\x00\x00" + good[4:]):  # short, short, big-endian
        with pytest.raises(ValueError, match="^not a little-endian CDR message$"):
            odometry_fields(bad)
    # a header alone, inside the frame names, inside the pose, the twist's last byte gone (what follows the
    # twist, its covariance, is not read)
    for cut in (4, 10, 40, len(good) - 36 * 8 - 1):
        with pytest.raises(ValueError, match=f"^an Odometry cut short \\({cut} bytes\\)$"):
            odometry_fields(good[:cut])
    # a frame name whose length runs past the message
    with pytest.raises(ValueError, match="cut short"):
        odometry_fields(good[:12] + (10 ** 6).to_bytes(4, "little") + good[16:])


def test_cdr_writer_aligns_each_field_after_the_encapsulation():
    """Written out by hand: a string of 2 characters (4 + 3 bytes), a stamp after it (padded to 4) whose
    nanoseconds are fewer than its seconds (1234 s 5 ns), a float, and a double (padded to 8 from the
    start of the body, not of the buffer)."""
    import struct

    from robofish_ros.nodes.wire import CdrWriter

    got = CdrWriter().string("ab").stamp(1_234_000_000_005).f32(1.0).f64(0.5).result()
    want = (b"\x00\x01\x00\x00" + struct.pack("<I", 3) + b"ab\x00" + b"\x00" + struct.pack("<iI", 1234, 5)
            + struct.pack("<f", 1.0) + b"\x00" * 4 + struct.pack("<d", 0.5))
    assert got == want
    # a boolean is one byte, 1 or 0; a signed integer after two of them is padded to 4
    got = CdrWriter().boolean(True).boolean(False).i32(-2).f64_array(np.array([[1.5], [-2.0]])).result()
    assert got == b"\x00\x01\x00\x00" + b"\x01\x00" + b"\x00" * 2 + struct.pack("<i", -2) + struct.pack("<2d", 1.5, -2.0)


@pytest.mark.parametrize("label", ["", "fish1", "abc"])
def test_the_display_s_markers_sent_as_bytes_are_what_rclpy_reads(label):
    """The episode manager's MarkerArray (body, target, beams) written by wire.marker_cdr: rclpy's
    deserialiser reads the message FishDisplay.message builds, its serialiser gives as many bytes (every
    namespace length modulo 4); and the geometry is the fish's by an independent route: the hull points
    of core.observation, each beam from the sensor's origin along its direction to its range, the
    target's centre; a period without a scan leaves the beams where they were."""
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import Marker, MarkerArray

    from robofish_ros.core import observation
    from robofish_ros.core.sensor import RangeSensor
    from robofish_ros.core.sim import FishModel
    from robofish_ros.nodes import common
    from robofish_ros.nodes.display import FishDisplay

    model, sensor = FishModel.from_config(), RangeSensor.from_config()
    display = FishDisplay(model, sensor, 0.03, 0.15, label=label)
    x, y, psi, joints = np.array([0.4]), np.array([-1.2]), np.array([0.7]), np.array([[0.2, -0.3]])
    ranges = np.linspace(0.3, 2.0, sensor.beams)
    stamp = common.time_of_ns(3_000_000_123)
    sent = display.update((x, y, psi, joints), np.array([[2.5, 1.0]]), ranges, stamp)
    want = display.message(stamp)
    # (through rclpy's serialiser: a float32 field of a built message, a colour, holds a Python float until then)
    assert deserialize_message(sent, MarkerArray) == deserialize_message(serialize_message(want), MarkerArray)
    assert len(sent) == len(serialize_message(want))
    body, target, beams = deserialize_message(sent, MarkerArray).markers
    assert [m.ns for m in (body, target, beams)] == [f"{label}/" * bool(label) + n for n in ("fish", "target", "beams")]
    assert (body.type, target.type, beams.type) == (Marker.LINE_STRIP, Marker.CYLINDER, Marker.LINE_LIST)
    assert body.header.frame_id == "world" and body.header.stamp == stamp
    hull = observation.hull_points_world(x, y, psi, joints, model.P)[0]
    assert [(p.x, p.y, p.z) for p in body.points] == [(*hull[i], 0.0) for i in (0, 2, 3, 4)]
    assert (target.pose.position.x, target.pose.position.y, target.scale.x) == (2.5, 1.0, 0.3)
    ox, oy = sensor.origin(x[0], y[0], psi[0])
    for j, (a, b) in enumerate(zip(beams.points[0::2], beams.points[1::2])):
        heading = psi[0] + sensor.offsets[j]
        assert (a.x, a.y) == (ox, oy)
        assert math.hypot(b.x - ox, b.y - oy) == pytest.approx(ranges[j])
        assert math.atan2(b.y - oy, b.x - ox) == pytest.approx(math.atan2(math.sin(heading), math.cos(heading)))
    # the sizes and colours the display drew before its markers were bytes (float32 as the message holds them)
    assert (body.scale.x, beams.scale.x, target.scale.y, target.scale.z) == (0.06, 0.005, 0.3, 0.05)
    f32 = [float(np.float32(v)) for v in (1.0, 0.45, 0.1, 1.0, 0.1, 0.8, 0.2, 0.8, 0.2, 0.5, 1.0, 0.6)]
    assert [getattr(m.color, c) for m in (body, target, beams) for c in "rgba"] == f32
    assert all(m.pose.orientation.w == 1.0 and m.action == Marker.ADD and m.id == 0 for m in (body, target, beams))
    moved = display.update((x + 1.0, y, psi, joints), np.array([[2.5, 1.0]]), None, stamp)
    assert deserialize_message(moved, MarkerArray).markers[2] == beams
    display.reset()  # a new episode: no point of the last one is drawn again
    fresh = deserialize_message(display.update((x, y, psi, joints), np.array([[0.0, 0.0]]), None, stamp), MarkerArray)
    assert all((p.x, p.y, p.z) == (0.0, 0.0, 0.0) for p in fresh.markers[2].points) and not display.path.poses


# layouts rclpy writes: no dimension, labels whose lengths put the next field at every alignment, a data
# offset other than 1, no values, one value (the 8-byte padding before the data both ways)
ARRAYS = [([], 0, []), ([("x", 3, 3)], 1, [0.5, -1.0, 2.0, 7.0]), ([("", 1, 1)], 1, [np.pi]),
          ([("ab", 2, 6), ("cde", 3, 3)], 1, list(np.linspace(-1, 1, 7))), ([("abcd", 5, 5)], 4, []),
          ([("é", 1, 1), ("k" * 13, 2, 2)], 2, [1e300, -0.0, 5e-324]), ([("a", 0, 0)] * 3, 7, [1.0]),
          ([("", 0, 0)] * 20, 0, [])]  # the fewest bytes 20 dimensions take: the bound on their count exactly


@pytest.mark.parametrize("dims, offset, data", ARRAYS)
def test_a_float64_multi_array_read_from_its_bytes_is_what_rclpy_reads(dims, offset, data):
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from robofish_ros.nodes.wire import float64_multi_array

    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label=a, size=b, stride=c) for a, b, c in dims]
    m.layout.data_offset, m.data = offset, data
    cdr = serialize_message(m)
    got, want = float64_multi_array(cdr), deserialize_message(cdr, Float64MultiArray)
    assert [(d.label, d.size, d.stride) for d in got.layout.dim] == [(d.label, d.size, d.stride) for d in want.layout.dim]
    assert [(d.label, d.size, d.stride) for d in got.layout.dim] == dims
    assert got.layout.data_offset == offset
    assert got.data.dtype == np.float64 and got.data.tobytes() == np.array(data, dtype=np.float64).tobytes()
    got.data[:] = 0.0  # its own copy: a reader may change it; the bytes stay
    assert float64_multi_array(cdr).data.tobytes() == np.array(data, dtype=np.float64).tobytes()


def test_arrays_of_one_length_are_each_read_with_their_own_layout():
    """The reader keeps the layout of a length it has read; messages of that length with another label, size,
    stride or data offset (every byte of the head in turn) and other values are read as rclpy reads them."""
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from robofish_ros.nodes.wire import float64_multi_array

    def message(label, size, stride, offset, data):
        m = Float64MultiArray(data=data)
        m.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)]
        m.layout.data_offset = offset
        return serialize_message(m)
    first = message("abc", 3, 3, 1, [1.0, 2.0, 3.0])
    others = [message("abd", 3, 3, 1, [1.0, 2.0, 3.0]), message("abc", 4, 3, 1, [1.0, 2.0, 3.0]),
              message("abc", 3, 5, 1, [1.0, 2.0, 3.0]), message("abc", 3, 3, 0, [1.0, 2.0, 3.0]),
              message("abc", 3, 3, 1, [4.0, -5.0, 6.5]), first]
    for cdr in [first, *others, first]:
        assert len(cdr) == len(first)
        got, want = float64_multi_array(cdr), deserialize_message(cdr, Float64MultiArray)
        assert [(d.label, d.size, d.stride) for d in got.layout.dim] == [(d.label, d.size, d.stride) for d in want.layout.dim]
        assert got.layout.data_offset == want.layout.data_offset and got.data.tolist() == list(want.data)
    a, b = float64_multi_array(first), float64_multi_array(first)
    a.layout.dim[0].label, a.data[0] = "changed", 9.0  # each read its own objects
    assert b.layout.dim[0].label == "abc" and b.data[0] == 1.0 and float64_multi_array(first).layout.dim[0].label == "abc"


def test_a_float64_multi_array_refuses_every_cut_and_every_lie_with_a_value_error():
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from robofish_ros.nodes.wire import float64_multi_array

    m = Float64MultiArray(data=[1.0, 2.0, 3.0])
    m.layout.dim = [MultiArrayDimension(label="abc", size=3, stride=3)]
    good = serialize_message(m)  # header 0-3, count 4-7, label 8-15 ("abc" + NUL), size, stride, offset, count 28-31,
    assert len(good) == 60       # padding 32-35, the values 36-59
    for bad in (b"", b"\x00\x01\x00", b"\x00\x00\x00\x00" + good[4:]):  # short, short, big-endian
        with pytest.raises(ValueError, match="^not a little-endian CDR message$"):
            float64_multi_array(bad)
    for cut in range(4, len(good)):  # every length short of the whole: a ValueError, never another exception
        if cut < 8:  # the count of dimensions itself cut
            want = f"^a Float64MultiArray cut short \\({cut} bytes\\)$"
        elif cut < 32:  # too short for the one dimension, a data offset and a count
            want = f"^1 dimensions do not fit in {cut} bytes$"
        else:
            want = f"^3 values do not fit in {cut} bytes$"
        with pytest.raises(ValueError, match=want):
            float64_multi_array(good[:cut])
    lies = {"^1000000 dimensions do not fit in 60 bytes$": good[:4] + (10 ** 6).to_bytes(4, "little") + good[8:],
            "^3 dimensions do not fit in 60 bytes$": good[:4] + (3).to_bytes(4, "little") + good[8:],
            "^a dimension label that is no NUL-terminated string$":           # a label past the end
            good[:8] + (10 ** 6).to_bytes(4, "little") + good[12:],
            "^a dimension label that is no NUL-terminated string$ ":          # a label with no NUL
            good[:15] + b"x" + good[16:],
            "^a dimension label that is no NUL-terminated string$  ":         # a label of length 0 (no NUL at all)
            good[:8] + (0).to_bytes(4, "little") + good[12:],
            "utf-8": good[:12] + b"\xff" + good[13:],                        # no text
            "^1000000 values do not fit in 60 bytes$": good[:28] + (10 ** 6).to_bytes(4, "little") + good[32:]}
    float64_multi_array(good)  # its layout now read from the cache of heads: a lie of the same length is still refused
    for what, bad in lies.items():
        assert len(bad) == len(good), what
        with pytest.raises(ValueError, match=what.rstrip()):
            float64_multi_array(bad)
    # two dimensions claimed where one is (its bytes enough for two): the second's label read from the offset and
    # count, a length of 0 -> refused as a label
    two = good[:4] + (2).to_bytes(4, "little") + good[8:]
    with pytest.raises(ValueError):
        float64_multi_array(two)
    # no dimension and nothing after the count of them: cut short
    with pytest.raises(ValueError, match="^a Float64MultiArray cut short \\(8 bytes\\)$"):
        float64_multi_array(good[:4] + bytes(4))
    # a label that ends (with its NUL) exactly at the last byte: a whole label, then nothing for its size
    head = good[:4] + (1).to_bytes(4, "little")
    with pytest.raises(ValueError, match="^a Float64MultiArray cut short \\(36 bytes\\)$"):
        float64_multi_array(head + (24).to_bytes(4, "little") + b"a" * 23 + b"\0")
    for n in range(25, 33):  # a label's length 1 to 8 bytes past the end
        with pytest.raises(ValueError, match="^a dimension label that is no NUL-terminated string$"):
            float64_multi_array(head + n.to_bytes(4, "little") + b"a" * 23 + b"\0")


@pytest.mark.timeout(60)
def test_an_array_reader_gets_what_was_sent_and_counts_bytes_that_are_no_array(monkeypatch):
    """GraphNode.subscribe_array in a live node: a Float64MultiArray sent the ordinary way arrives with its
    layout and values; bytes that are no Float64MultiArray never reach the callback, are counted as
    rejected_NAME (the topic's slashes as underscores) and leave the node running."""
    import time

    from graph_domains import fresh_domain

    monkeypatch.setenv("ROS_DOMAIN_ID", fresh_domain())
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from robofish_ros.nodes import common

    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        reader, writer = common.GraphNode("reader"), Node("writer")
        got = []
        reader.subscribe_array("some/values", got.append, common.QOS_DATA)
        pub = writer.create_publisher(Float64MultiArray, "some/values", common.QOS_DATA)
        ex = rclpy.executors.SingleThreadedExecutor()
        ex.add_node(reader)
        ex.add_node(writer)
        deadline = time.monotonic() + 20
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        m = Float64MultiArray(data=[2.5, -1.0])
        m.layout.dim, m.layout.data_offset = [MultiArrayDimension(label="t,v", size=2, stride=2)], 1
        pub.publish(b"\x00\x01\x00\x00\x05")  # a dimension count cut short
        pub.publish(m)
        while (not got or not reader.counters) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert reader.counters == {"rejected_some_values": 1}
        assert len(got) == 1 and got[0].data.tolist() == [2.5, -1.0] and got[0].layout.data_offset == 1
        assert [(d.label, d.size, d.stride) for d in got[0].layout.dim] == [("t,v", 2, 2)]
        reader.destroy_node()
        writer.destroy_node()
    finally:
        rclpy.try_shutdown()
