"""``/tf`` derived from odometry, serialized with rosbags' type store (tf2_msgs is not among the rclpy
wheels here). Foxglove then places ``base_link`` in the world and the fish moves in the 3D panel."""

from __future__ import annotations

from .metadata import BagError, qos_like, typestore

TF_TOPIC = "/tf"
TF_TYPE = "tf2_msgs/msg/TFMessage"
ODOM_TYPE = "nav_msgs/msg/Odometry"
# what tf2_ros.TransformBroadcaster offers: reliable, volatile, keep last 100
TF_QOS = [qos_like("reliable", "volatile", 100)]


def tf_from_odometry(odom_cdr, parent: str | None = None, child: str | None = None) -> bytes:
    """CDR ``tf2_msgs/msg/TFMessage`` holding one transform parent -> child equal to the odometry pose.

    Frames default to the odometry's own (``header.frame_id`` -> ``child_frame_id``), else world -> base_link.
    """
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
