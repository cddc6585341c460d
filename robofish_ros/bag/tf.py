"""``/tf`` derived from odometry, serialized with rosbags' type store (tf2_msgs is not among the rclpy
wheels here). Foxglove then places ``base_link`` in the world and the fish moves in the 3D panel."""

from __future__ import annotations

import struct

from .metadata import BagError, qos_like, typestore

TF_TOPIC = "/tf"
TF_TYPE = "tf2_msgs/msg/TFMessage"
ODOM_TYPE = "nav_msgs/msg/Odometry"
# what tf2_ros.TransformBroadcaster offers: reliable, volatile, keep last 100
TF_QOS = [qos_like("reliable", "volatile", 100)]


def _pad(n: int, a: int) -> int:
    return (-n) % a


def _string(buf: bytearray, s: bytes) -> None:
    buf += b"\x00" * _pad(len(buf) - 4, 4)
    buf += struct.pack("<I", len(s) + 1) + s + b"\x00"


def tf_from_odometry(odom_cdr, parent: str | None = None, child: str | None = None) -> bytes:
    """CDR ``tf2_msgs/msg/TFMessage`` holding one transform parent -> child equal to the odometry pose.

    Frames default to the odometry's own (``header.frame_id`` -> ``child_frame_id``), else world -> base_link.
    Little-endian CDR (what every ROS 2 middleware here writes) is read and written directly, about 30x
    faster than through the type store (the recorder derives /tf in its receive callback); the result
    is byte-identical to rosbags' serialization (test_bag checks it). Other input goes through rosbags.
    """
    b = bytes(odom_cdr)
    if len(b) < 4 or b[:2] != b"\x00\x01":
        return _tf_via_typestore(b, parent, child)
    p = memoryview(b)[4:]  # CDR alignment counts from the end of the 4-byte encapsulation header
    sec, nsec, n = struct.unpack_from("<iII", p, 0)
    frame = bytes(p[12:12 + n - 1])
    o = 12 + n
    o += _pad(o, 4)
    (n,) = struct.unpack_from("<I", p, o)
    child_frame = bytes(p[o + 4:o + 4 + n - 1])
    o += 4 + n
    o += _pad(o, 8)
    pose = struct.unpack_from("<7d", p, o)  # position x y z, orientation x y z w
    out = bytearray(b"\x00\x01\x00\x00")
    out += struct.pack("<IiI", 1, sec, nsec)  # one transform; header.stamp
    _string(out, parent.encode() if parent else (frame or b"world"))
    _string(out, child.encode() if child else (child_frame or b"base_link"))
    out += b"\x00" * _pad(len(out) - 4, 8)
    out += struct.pack("<7d", *pose)
    return bytes(out)


def _tf_via_typestore(odom_cdr: bytes, parent: str | None, child: str | None) -> bytes:
    ts = typestore()
    odom = ts.deserialize_cdr(bytes(odom_cdr), ODOM_TYPE)
    T = ts.types
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    header = T["std_msgs/msg/Header"](stamp=odom.header.stamp,
                                      frame_id=parent or odom.header.frame_id or "world")
    tf = T["geometry_msgs/msg/TransformStamped"](
        header=header, child_frame_id=child or odom.child_frame_id or "base_link",
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=p.x, y=p.y, z=p.z),
            rotation=T["geometry_msgs/msg/Quaternion"](x=q.x, y=q.y, z=q.z, w=q.w)))
    return bytes(ts.serialize_cdr(T[TF_TYPE](transforms=[tf]), TF_TYPE))


def write_tf_from_odometry(writer, odom_cdr, log_time: int, *, topic: str = TF_TOPIC,
                           parent: str | None = None, child: str | None = None) -> None:
    """Append the ``/tf`` message derived from one odometry message (registers the topic on first use)."""
    if not writer.has_topic(topic):
        writer.add_topic(topic, TF_TYPE, TF_QOS)
    writer.write(topic, log_time, tf_from_odometry(odom_cdr, parent, child))


def add_tf_from_odometry(src_folder, dst_folder, odom_topic: str = "/odom", storage: str | None = None) -> dict:
    """Post-processing pass: copy a bag and add ``/tf`` derived from ``odom_topic``; returns the counts."""
    from .reader import open_bag
    from .writer import BagWriter

    with open_bag(src_folder) as bag:
        if TF_TOPIC in bag.info.topics:
            raise BagError(f"{src_folder}: already has {TF_TOPIC}; not deriving a second one")
        with BagWriter(dst_folder, storage or bag.info.storage) as w:
            for t in bag.info.topics.values():
                w.add_topic(t.name, t.type, t.offered_qos_profiles, t.serialization_format)
            for topic, log_time, raw in bag.raw_messages():
                w.write(topic, log_time, raw)
                if topic == odom_topic:
                    write_tf_from_odometry(w, raw, log_time)
        return w.counts
