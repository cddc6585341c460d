"""``ros2 bag info | play`` on rosbag2 recordings (MCAP or sqlite3), read by ``robofish_ros.bag``.

A bag is a rosbag2 folder (``metadata.yaml`` + storage files, metadata versions 1 to 9, one file
or split into several), a single ``.mcap``/``.db3`` file, or a folder without ``metadata.yaml``
that holds one storage file (a recording cut short).

Playing is three steps, kept apart so other outputs can hook in: ``playback`` yields the bag's
``Record``s (topic, type, CDR bytes, log time) at their recorded timing scaled by the rate, a
``Player`` turns each into a ROS publication, and ``play_main`` compares what was published with
what the bag holds (fewer: it says which and exits 1).
"""

import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from robofish_ros.ros2cli import msgutil
from robofish_ros.ros2cli.direct import DISCOVERY_PATIENCE, ENDPOINT_SETTLE, DirectNode

# robofish_ros.bag (and yaml, mcap) are imported by the bag verbs only: every `ros2` call builds
# this parser, and the other verbs should not pay for them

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
    p.add_argument("--wait-for-all-acked", type=_nonnegative_int, default=-1, metavar="TIMEOUT",
                   help="Wait until all published messages are acknowledged by all subscribers or "
                        "until the timeout elapses in millisecond before play is terminated (0: "
                        "forever). Valid only for RELIABLE publishers. A timeout is an error (exit 1)")
    p.add_argument("--spin-time", type=_nonnegative_float, default=0.5,
                   help="seconds given to discovery between creating the publishers and the "
                        "first message (default: %(default)s); see --no-wait-for-readers")
    p.add_argument("--no-wait-for-readers", action="store_true",
                   help="publish right after --spin-time, as rosbag2 does; by default play first "
                        "waits (up to ROBOFISH_ROS2CLI_PATIENCE s) until the graph shows a node "
                        "and every subscription on a played topic is matched by its publisher")
    p.add_argument("--foxglove", nargs="?", const=8765, default=None, type=_port, metavar="PORT",
                   help="also serve the played topics over the Foxglove WebSocket protocol on PORT (default "
                        "8765; 0 = any free port), times as recorded; see docs/foxglove.md")
    p.add_argument("--foxglove-host", default="127.0.0.1", metavar="HOST",
                   help="address the --foxglove server listens on (default: 127.0.0.1, this machine only)")
    p.add_argument("--strict", action="store_true",
                   help="stop at a damaged chunk with one error (default: skip it, name it, play the rest)")
    p.set_defaults(func=play_main)


def _positive_float(text):
    import argparse

    value = float(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError("Value must be positive")
    return value


def _nonnegative_int(text):
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError("Value must be non-negative")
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
    """The fields ``ros2 bag info`` prints: from metadata.yaml when there is one (as rosbag2 does,
    any version), else from the one storage file."""
    from robofish_ros.bag import BagError, check_bag
    from robofish_ros.bag.metadata import read_metadata
    from robofish_ros.bag.reader import bare_storage_file, check_storage_file

    path = Path(path)
    bare = bare_storage_file(path)
    if bare is None:
        if not path.exists():
            raise BagError(f"Bag '{path}' does not exist")
        if not (path / "metadata.yaml").is_file():
            check_bag(path)  # raises the one error that names what the folder holds instead
        meta = read_metadata(path)
        files = [Path(f).name for f in meta.get("relative_file_paths") or []]
        return BagSummary(
            files=files,
            bag_size=sum((path / f).stat().st_size for f in files if (path / f).is_file()),
            storage_id=meta.get("storage_identifier", ""),
            ros_distro=meta.get("ros_distro") or "unknown",
            duration_ns=int((meta.get("duration") or {}).get("nanoseconds", 0)),
            start_ns=int((meta.get("starting_time") or {}).get("nanoseconds_since_epoch", 0)),
            message_count=int(meta.get("message_count", 0)),
            topics=[(t["topic_metadata"]["name"], t["topic_metadata"]["type"],
                     int(t.get("message_count", 0)), t["topic_metadata"].get("serialization_format", ""))
                    for t in meta.get("topics_with_message_count") or []],
        )
    info = check_storage_file(bare)
    return BagSummary(
        files=list(info.files), bag_size=info.bag_size, storage_id=info.storage,
        ros_distro=info.ros_distro or "unknown",
        duration_ns=info.end_ns - info.start_ns, start_ns=info.start_ns,
        message_count=info.message_count,
        topics=[(t.name, t.type, t.count, t.serialization_format) for t in info.topics.values()],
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
def playback(bag, topics: Iterable[str], start_ns: int, rate: float, *, clock=time.monotonic,
             sleep=time.sleep) -> Iterator:
    """The bag's ``Record``s of ``topics`` from log time ``start_ns`` on, each yielded when it is due:
    its recorded distance from ``start_ns``, divided by ``rate``, after the first ``next()``."""
    t0 = clock()
    for record in bag.records(list(topics), start=start_ns):
        wait = t0 + (record.log_time - start_ns) / 1e9 / rate - clock()
        if wait > 0:
            sleep(wait)
        yield record


def publisher_qos(offers):
    """ros2 bag play's choice from the recorded offers (rosbag2 dicts, any metadata version):
    reliable / transient local only if all publishers offered it; history KEEP_LAST with the
    largest recorded depth (10 without offers or depths)."""
    from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

    if not offers:
        return QoSProfile(depth=10)
    reliable = all(q.get("reliability") == "reliable" for q in offers)
    latched = all(q.get("durability") == "transient_local" for q in offers)
    depth = max((int(q.get("depth") or 0) for q in offers), default=0) or 10
    return QoSProfile(
        history=QoSHistoryPolicy.KEEP_LAST, depth=depth,
        reliability=QoSReliabilityPolicy.RELIABLE if reliable else QoSReliabilityPolicy.BEST_EFFORT,
        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL if latched else QoSDurabilityPolicy.VOLATILE,
    )


def _warn(text):
    print(f"[WARN] [ros2bag]: {text}", file=sys.stderr)


class Player:
    """The ROS side of ``bag play``: one publisher per playable topic of a bag, on the node
    ``rosbag2_player``, with the QoS the bag recorded as offered. ``skipped`` maps each topic that
    cannot be published to the reason."""

    def __init__(self, direct, bag, topics):
        self.direct = direct
        self.publishers = {}
        self.skipped = {}
        for name in topics:
            topic = bag.info.topics[name]
            msgtype = bag.type_of(name)
            if topic.serialization_format != "cdr":
                self.skipped[name] = f"serialization format '{topic.serialization_format}' is not cdr"
                continue
            try:
                cls = msgutil.get_message_class(msgtype)
            except ValueError:
                self.skipped[name] = f"message type '{msgtype}' is not available"
                continue
            self.publishers[name] = direct.node.create_publisher(
                cls, name, publisher_qos(topic.offered_qos_profiles))

    def unmatched(self):
        """{topic: (subscriptions the graph shows with a compatible QoS, matched ones)} where the
        publisher has not matched them all yet."""
        from robofish_ros.bag.qos import compatible

        out = {}
        node = self.direct.node
        for name, pub in self.publishers.items():
            # (rclpy's qos_check_compatible reads a graph entry's infinite deadline against the player's
            # unset one as a mismatch: every reader was incompatible, and play waited for none)
            wanted = sum(1 for sub in node.get_subscriptions_info_by_topic(name)
                         if compatible(pub.qos_profile, sub.qos_profile, publisher=True))
            matched = pub.get_subscription_count()
            if matched < wanted:
                out[name] = (wanted, matched)
        return out

    def wait_for_readers(self, spin_time, patience, expect_nodes: bool = True):
        """Let discovery find the subscribers that already exist before the first message: spin
        ``spin_time``; if the graph shows no other node yet, wait for one (an empty graph is more
        likely undiscovered than empty); then until each publisher has matched every subscription
        on its topic with a compatible QoS. Returns what is still unmatched after ``patience``.
        ``expect_nodes`` False (the Foxglove clients are the audience): no wait for a first node."""
        direct, node = self.direct, self.direct.node
        start = time.monotonic()
        direct.spin(spin_time)

        def others():  # every node but the player, hidden ones too (`ros2 topic echo`'s _ros2cli_...)
            return [n for n in node.get_node_names_and_namespaces()
                    if n != (node.get_name(), node.get_namespace())]

        if expect_nodes and not others() and direct.wait_for(others, patience - (time.monotonic() - start)):
            direct.spin(ENDPOINT_SETTLE)
        left = max(patience - (time.monotonic() - start), 0.0)
        if direct.wait_for(lambda: not self.unmatched(), left):
            return {}
        return self.unmatched()

    def publish(self, record):
        import rclpy

        try:
            self.publishers[record.topic].publish(record.data)
        except Exception:
            if not rclpy.ok():  # Ctrl-C reached rclpy's handler between the check and this publish
                from rclpy.executors import ExternalShutdownException
                raise ExternalShutdownException() from None
            raise

    def wait_for_all_acked(self, timeout_s):
        """Topics whose reliable publisher still has unacknowledged messages after ``timeout_s``
        (None: wait forever)."""
        from rclpy.duration import Duration
        from rclpy.qos import QoSReliabilityPolicy

        late = []
        for name, pub in self.publishers.items():
            if pub.qos_profile.reliability != QoSReliabilityPolicy.RELIABLE:
                continue
            timeout = Duration(nanoseconds=-1) if timeout_s is None else Duration(seconds=timeout_s)
            if not pub.wait_for_all_acked(timeout):
                late.append(name)
        return late


def _plural(n, word):
    return f"{n} {word}" + ("" if n == 1 else "s")


def play_main(args):
    import rclpy

    from robofish_ros.bag import open_bag

    bag = open_bag(args.bag_path, bare_ok=True, strict=getattr(args, "strict", False))
    # like rosbag2, service events (``<service>/_service_event``) are not played unless named
    wanted = list(dict.fromkeys(args.topics)) or [
        name for name, topic in bag.info.topics.items() if not _is_service_event(name, bag.type_of(name))]
    for topic in wanted:
        if topic not in bag.info.topics:
            _warn(f"Topic '{topic}' is not in the bag")
    selected = [t for t in wanted if t in bag.info.topics]
    start = bag.info.start_ns + int(args.start_offset * 1e9)
    # what one pass must publish: every message of the chosen topics from the start offset on,
    # counted by the bag's metadata (checked against the storage when the bag was opened)
    before = sum(1 for _ in bag.records(selected, stop=start)) if args.start_offset else 0
    expected = sum(bag.info.topics[t].count for t in selected) - before

    with DirectNode(0.0, node_name="rosbag2_player") as direct:
        player = Player(direct, bag, selected)
        for name, reason in player.skipped.items():
            _warn(f"Ignoring topic '{name}': {reason}")
        if not player.publishers:
            return (f"No topics to play in '{args.bag_path}': none of its {len(selected)} topics "
                    f"can be published ({expected} messages not played)" if expected else
                    f"No topics to play in '{args.bag_path}'")
        live = _foxglove(args, bag, player.publishers)
        if not args.no_wait_for_readers:
            for name, (want, have) in player.wait_for_readers(args.spin_time, DISCOVERY_PATIENCE,
                                                              expect_nodes=live is None).items():
                _warn(f"Topic '{name}': {have} of {want} subscriptions matched after "
                      f"{DISCOVERY_PATIENCE:g} s; playing anyway")
        else:
            direct.spin(args.spin_time)

        played_topics = list(player.publishers)
        shortfall = []
        while rclpy.ok():
            if args.delay:
                time.sleep(args.delay)
            published = 0
            for record in playback(bag, played_topics, start, args.rate):
                player.publish(record)
                if live is not None:
                    live.log(record.topic, record.data, record.log_time)
                published += 1
            if published < expected:
                shortfall.append(published)
            if not args.loop:
                break
        # the last messages must reach the wire before the publishers go
        acked = args.wait_for_all_acked
        late = player.wait_for_all_acked(1.0 if acked < 0 else (None if acked == 0 else acked / 1000))
        if live is not None:
            live.close()
        bag.close()
    problems = [f"skipped {d['where']} of {d['file']}, damaged (log times {d['start_ns']} to "
                f"{d['end_ns']} ns, its messages not played): {d['reason']}" for d in bag.damage]
    if shortfall and bag.damage:
        problems.append(f"played {min(shortfall)} of the {expected} messages in '{args.bag_path}'")
    elif shortfall:
        lost = {name: bag.info.topics[name].count for name in player.skipped}
        detail = "; ".join(f"{name}: {_plural(n, 'message')} ({player.skipped[name]})"
                           for name, n in lost.items() if n)
        problems.append(f"played {min(shortfall)} of the {expected} messages in '{args.bag_path}'"
                        + (f" (not played: {detail})" if detail else ""))
    if late and acked >= 0:
        problems.append(f"not every subscriber acknowledged the messages on {', '.join(late)} "
                        f"within {acked} ms")
    return "; ".join(problems) if problems else 0


def _foxglove(args, bag, publishers):
    """``--foxglove``: the played topics served live (robofish_ros.bag.foxglove_server), or None."""
    if args.foxglove is None:
        if args.foxglove_host != "127.0.0.1":
            raise RuntimeError("--foxglove-host needs --foxglove")
        return None
    from rclpy.qos import QoSDurabilityPolicy

    from robofish_ros.bag.foxglove_server import serve_topics

    live = serve_topics([(t, bag.type_of(t), bag.info.topics[t].msgdef or None,
                          pub.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL)
                         for t, pub in publishers.items()], host=args.foxglove_host, port=args.foxglove, warn=_warn)
    print(f"[INFO] [ros2bag]: serving {len(live.topics)} topics over the Foxglove WebSocket protocol on {live.url}",
          flush=True)
    return live
