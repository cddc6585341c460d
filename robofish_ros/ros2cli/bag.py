"""``ros2 bag info | play`` on rosbag2 recordings (MCAP or sqlite3), read with ``rosbags``.

A bag is a rosbag2 folder (``metadata.yaml`` + storage files), a single ``.mcap``/``.db3`` file,
or a folder without ``metadata.yaml`` that holds one storage file (a recording cut short).
"""

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from robofish_ros.ros2cli import msgutil

INDENT = 19  # ros2 bag info: the longest label ("Topic information: ") plus nothing


def add_parser(commands):
    parser = commands.add_parser("bag", help="Various rosbag related sub-commands",
                                 description="Various rosbag related sub-commands")
    parser.set_defaults(func=lambda args: parser.print_help() or 0)
    verbs = parser.add_subparsers(title="Commands", dest="_verb",
                                  metavar="Call `ros2 bag <command> -h` for more detailed usage.")

    p = verbs.add_parser("info", help="Print information about a bag to the screen")
    p.add_argument("bag_path", help="Bag to open")
    p.add_argument("-s", "--storage", default="",
                   help="Storage implementation of bag (accepted; detected from the files here)")
    p.add_argument("-t", "--topic-name", action="store_true", help="Only display topic names")
    p.set_defaults(func=info_main)

    p = verbs.add_parser("play", help="Play back ROS data from a bag")
    p.add_argument("bag_path", help="Bag to open")
    p.add_argument("-s", "--storage", default="",
                   help="Storage implementation of bag (accepted; detected from the files here)")
    p.add_argument("-r", "--rate", type=_positive_float, default=1.0,
                   help="rate at which to play back messages; valid range > 0.0")
    p.add_argument("--topics", nargs="+", default=[], metavar="TOPIC",
                   help="topics to replay, separated by space; all topics when not given")
    p.add_argument("-l", "--loop", action="store_true",
                   help="enables loop playback when playing a bagfile: it starts back at the "
                        "beginning on reaching the end and plays indefinitely")
    p.add_argument("-d", "--delay", type=_nonnegative_float, default=0.0,
                   help="Sleep duration before play (each loop), in seconds")
    p.add_argument("--start-offset", type=_nonnegative_float, default=0.0,
                   help="Start the playback player this many seconds into the bag file")
    p.add_argument("--disable-keyboard-controls", action="store_true",
                   help="accepted for compatibility (there are no keyboard controls here)")
    p.add_argument("--spin-time", type=float, default=0.5,
                   help="seconds given to discovery between creating the publishers and the "
                        "first message (default: %(default)s)")
    p.add_argument("--foxglove", nargs="?", const=8765, default=None, type=_port, metavar="PORT",
                   help="also serve the played topics over the Foxglove WebSocket protocol on PORT (default "
                        "8765; 0 = any free port), times as recorded; see docs/foxglove.md")
    p.add_argument("--foxglove-host", default="127.0.0.1", metavar="HOST",
                   help="address the --foxglove server listens on (default: 127.0.0.1, this machine only)")
    p.set_defaults(func=play_main)


def _positive_float(text):
    import argparse

    value = float(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError("Value must be positive")
    return value


def _port(text):
    import argparse

    value = int(text)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError("Value must be a TCP port 0..65535")
    return value


def _nonnegative_float(text):
    import argparse

    value = float(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError("Value must be non-negative")
    return value


# --------------------------------------------------------------------------------------------
# opening a bag
# --------------------------------------------------------------------------------------------
_STORAGE_BY_SUFFIX = {".mcap": "mcap", ".db3": "sqlite3"}


def _storage_path(path):
    """What rosbags opens: the folder with metadata.yaml, or the one storage file."""
    if path.is_file():
        return path
    if not path.is_dir():
        raise RuntimeError(f"Bag '{path}' does not exist")
    if (path / "metadata.yaml").is_file():
        return path
    files = sorted(p for p in path.iterdir() if p.suffix in _STORAGE_BY_SUFFIX)
    if len(files) != 1:
        raise RuntimeError(f"'{path}' has no metadata.yaml and not exactly one .mcap/.db3 file")
    return files[0]


def _open_reader(path):
    from rosbags.highlevel import AnyReader

    try:
        return AnyReader([_storage_path(Path(path))])
    except Exception as e:  # noqa: BLE001 - rosbags' errors differ by storage; report them all
        raise RuntimeError(f"Could not open bag '{path}': {e}") from None


# --------------------------------------------------------------------------------------------
# info
# --------------------------------------------------------------------------------------------
@dataclass
class BagSummary:
    files: list
    bag_size: int
    storage_id: str
    ros_distro: str
    duration_ns: int
    start_ns: int
    message_count: int
    topics: list = field(default_factory=list)  # (name, type, count, serialization format)


def _is_service_event(name, msgtype):
    return name.endswith("/_service_event") and "/srv/" in msgtype and msgtype.endswith("_Event")


def summarize(path):
    """The fields ``ros2 bag info`` prints: from metadata.yaml when there is one, else the file."""
    path = Path(path)
    target = _storage_path(path)
    if target.is_dir():
        meta = yaml.safe_load((target / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        files = list(meta.get("relative_file_paths") or [])
        return BagSummary(
            files=files,
            bag_size=sum((target / f).stat().st_size for f in files if (target / f).is_file()),
            storage_id=meta.get("storage_identifier", ""),
            ros_distro=meta.get("ros_distro") or "unknown",
            duration_ns=int(meta["duration"]["nanoseconds"]),
            start_ns=int(meta["starting_time"]["nanoseconds_since_epoch"]),
            message_count=int(meta.get("message_count", 0)),
            topics=[(t["topic_metadata"]["name"], t["topic_metadata"]["type"],
                     int(t["message_count"]), t["topic_metadata"].get("serialization_format", ""))
                    for t in meta.get("topics_with_message_count") or []],
        )
    with _open_reader(target) as reader:
        count = reader.message_count
        topics = [(c.topic, c.msgtype, c.msgcount, getattr(c.ext, "serialization_format", "cdr"))
                  for c in reader.connections]
        distro = getattr(reader.readers[0], "ros_distro", None) or "unknown"
        return BagSummary(
            files=[target.name],
            bag_size=target.stat().st_size,
            storage_id=_STORAGE_BY_SUFFIX.get(target.suffix, target.suffix.lstrip(".")),
            ros_distro=distro,
            duration_ns=max(reader.duration - 1, 0) if count else 0,  # rosbags counts end + 1
            start_ns=reader.start_time if count else 0,
            message_count=count,
            topics=topics,
        )


def _file_size(n):
    size = float(n)
    units = ["B", "KiB", "MiB", "GiB", "TiB"]
    i = 0
    while size >= 1024 and i < len(units) - 1:
        size /= 1024
        i += 1
    return f"{size:.0f} {units[i]}" if i == 0 else f"{size:.1f} {units[i]}"


def _seconds(ns):
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def _time_point(ns):
    local = time.localtime(ns // 1_000_000_000)
    return (f"{time.strftime('%b %e %Y', local)} {time.strftime('%H:%M:%S', local)}."
            f"{ns % 1_000_000_000:09d} ({_seconds(ns)})")


def format_summary(s):
    """``ros2 bag info``'s text (rosbag2_py's format_bag_meta_data layout)."""
    pad = " " * INDENT
    topics = [t for t in s.topics if not _is_service_event(t[0], t[1])]
    services = [t for t in s.topics if _is_service_event(t[0], t[1])]
    lines = [""]
    lines.append("Files:             " + (f"\n{pad}".join(s.files)))
    lines.append(f"Bag size:          {_file_size(s.bag_size)}")
    lines.append(f"Storage id:        {s.storage_id}")
    lines.append(f"ROS Distro:        {s.ros_distro}")
    lines.append(f"Duration:          {_seconds(s.duration_ns)}s")
    lines.append(f"Start:             {_time_point(s.start_ns)}")
    lines.append(f"End:               {_time_point(s.start_ns + s.duration_ns)}")
    lines.append(f"Messages:          {s.message_count - sum(t[2] for t in services)}")
    rows = [f"Topic: {n} | Type: {t} | Count: {c} | Serialization Format: {f}"
            for n, t, c, f in topics]
    lines.append("Topic information: " + f"\n{pad}".join(rows))
    lines.append(f"Service:           {len(services)}")
    rows = [f"Service: {n.removesuffix('/_service_event')} | "
            f"Type: {t.removesuffix('_Event')} | Event Count: {c} | Serialization Format: {f}"
            for n, t, c, f in services]
    lines.append("Service information: " + f"\n{' ' * (INDENT + 2)}".join(rows))
    return "\n".join(lines)


def info_main(args):
    summary = summarize(args.bag_path)
    if args.topic_name:
        for name, msgtype, _, _ in summary.topics:
            if not _is_service_event(name, msgtype):
                print(name)
    else:
        print(format_summary(summary))
    return 0


# --------------------------------------------------------------------------------------------
# play
# --------------------------------------------------------------------------------------------
def _publisher_qos(offers):
    """ros2 bag play's choice from the recorded offers: reliable / transient local only if all
    publishers offered it; history KEEP_LAST with the largest recorded depth (10 without offers)."""
    from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

    if not offers:
        return QoSProfile(depth=10)
    reliable = all(q.reliability.name == "RELIABLE" for q in offers)
    latched = all(q.durability.name == "TRANSIENT_LOCAL" for q in offers)
    depth = max((q.depth for q in offers if q.depth > 0), default=10)
    return QoSProfile(
        history=QoSHistoryPolicy.KEEP_LAST, depth=depth,
        reliability=QoSReliabilityPolicy.RELIABLE if reliable else QoSReliabilityPolicy.BEST_EFFORT,
        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL if latched else QoSDurabilityPolicy.VOLATILE,
    )


def _warn(text):
    print(f"[WARN] [ros2bag]: {text}", file=sys.stderr)


def play_main(args):
    import rclpy

    from robofish_ros.ros2cli.direct import DirectNode

    with _open_reader(args.bag_path) as reader:
        wanted = set(args.topics)
        by_topic = {}
        for conn in reader.connections:
            if not wanted or conn.topic in wanted:
                by_topic.setdefault(conn.topic, []).append(conn)
        for topic in sorted(wanted - set(by_topic)):
            _warn(f"Topic '{topic}' is not in the bag")

        with DirectNode(0.0, node_name="rosbag2_player") as direct:
            node = direct.node
            publishers = {}
            for topic, conns in by_topic.items():
                msgtype = conns[0].msgtype
                try:
                    cls = msgutil.get_message_class(msgtype)
                except ValueError:
                    _warn(f"Ignoring topic '{topic}': message type '{msgtype}' is not available")
                    continue
                offers = [q for c in conns for q in getattr(c.ext, "offered_qos_profiles", [])]
                publishers[topic] = node.create_publisher(cls, topic, _publisher_qos(offers))
            if not publishers:
                return "No topics to play"
            selected = [c for conns in by_topic.values() for c in conns if c.topic in publishers]
            live = _foxglove(args, by_topic, publishers)
            direct.spin(args.spin_time)  # let the subscribers discover the publishers

            start = reader.start_time + int(args.start_offset * 1e9)
            while rclpy.ok():
                if args.delay:
                    time.sleep(args.delay)
                t0 = time.monotonic()
                for conn, stamp, raw in reader.messages(connections=selected, start=start):
                    due = t0 + (stamp - start) / 1e9 / args.rate
                    wait = due - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)
                    try:
                        publishers[conn.topic].publish(bytes(raw))
                        if live is not None:
                            live.log(conn.topic, raw, stamp)
                    except Exception:
                        if not rclpy.ok():  # Ctrl-C reached rclpy's handler between the check and this publish
                            from rclpy.executors import ExternalShutdownException
                            raise ExternalShutdownException() from None
                        raise
                if not args.loop:
                    break
            time.sleep(0.2)  # let the last messages reach the wire
            if live is not None:
                live.close()
    return 0


def _foxglove(args, by_topic, publishers):
    """``--foxglove``: the played topics served live (robofish_ros.bag.foxglove_server), or None."""
    if args.foxglove is None:
        if args.foxglove_host != "127.0.0.1":
            raise RuntimeError("--foxglove-host needs --foxglove")
        return None
    from rclpy.qos import QoSDurabilityPolicy

    from robofish_ros.bag.foxglove_server import serve_topics

    def definition(conn):
        msgdef = getattr(conn, "msgdef", None)
        return msgdef.data if msgdef is not None and getattr(msgdef.format, "name", "") == "MSG" else None

    live = serve_topics([(t, by_topic[t][0].msgtype, definition(by_topic[t][0]),
                          pub.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL)
                         for t, pub in publishers.items()], host=args.foxglove_host, port=args.foxglove, warn=_warn)
    print(f"[INFO] [ros2bag]: serving {len(live.topics)} topics over the Foxglove WebSocket protocol on {live.url}",
          flush=True)
    return live
