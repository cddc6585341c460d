"""``ros2 topic list | type | info | echo | hz | pub``."""

import collections
import math
import sys
import time

import yaml

from robofish_ros.ros2cli import msgutil
from robofish_ros.ros2cli.direct import (DISCOVERY_PATIENCE, ENDPOINT_SETTLE, DirectNode,
                                        add_spin_time_argument)

DEFAULT_WINDOW_SIZE = 10000
DEFAULT_WAIT_TIME = 0.1


def add_parser(commands):
    parser = commands.add_parser("topic", help="Various topic related sub-commands",
                                 description="Various topic related sub-commands")
    parser.add_argument("--include-hidden-topics", action="store_true",
                        help="Consider hidden topics as well")
    parser.set_defaults(func=lambda args: _print_help(parser))
    verbs = parser.add_subparsers(title="Commands", dest="_verb",
                                  metavar="Call `ros2 topic <command> -h` for more detailed usage.")
    _add_list(verbs)
    _add_type(verbs)
    _add_info(verbs)
    _add_echo(verbs)
    _add_hz(verbs)
    _add_pub(verbs)


def _add_list(verbs) -> None:
    """`ros2 topic list`: its flags, as ros2cli has them."""
    p = verbs.add_parser("list", help="Output a list of available topics")
    add_spin_time_argument(p)
    p.add_argument("-t", "--show-types", action="store_true", help="Additionally show the topic type")
    p.add_argument("-c", "--count-topics", action="store_true",
                   help="Only display the number of topics discovered")
    p.add_argument("--include-hidden-topics", action="store_true",
                   help="Consider hidden topics as well")
    p.add_argument("-v", "--verbose", action="store_true", help="List full details about each topic")
    p.set_defaults(func=list_main)


def _add_type(verbs) -> None:
    """`ros2 topic type`: its flags, as ros2cli has them."""
    p = verbs.add_parser("type", help="Print a topic's type")
    add_spin_time_argument(p)
    p.add_argument("topic_name", help="Name of the ROS topic to get type (e.g. '/chatter')")
    p.set_defaults(func=type_main)


def _add_info(verbs) -> None:
    """`ros2 topic info`: its flags, as ros2cli has them."""
    p = verbs.add_parser("info", help="Print information about a topic")
    add_spin_time_argument(p)
    p.add_argument("topic_name", help="Name of the ROS topic to get info (e.g. '/chatter')")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="Prints detailed information like the node name, node namespace, topic "
                        "type, GUID and QoS Profile of the publishers and subscribers to this topic")
    p.set_defaults(func=info_main)


def _add_echo(verbs) -> None:
    """`ros2 topic echo`: its flags, as ros2cli has them."""
    p = verbs.add_parser("echo", help="Output messages from a topic")
    add_spin_time_argument(p)
    p.add_argument("topic_name", help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument("message_type", nargs="?",
                   help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    _add_qos_arguments(p, "subscribe", "sensor_data")
    p.add_argument("--csv", action="store_true",
                   help="Output all recursive fields separated by commas (e.g. for plotting)")
    p.add_argument("--field", type=str, default=None,
                   help="Echo a selected field of a message. Use '.' to select sub-fields "
                        "(e.g. 'pose.pose.position')")
    p.add_argument("--full-length", "-f", action="store_true",
                   help="Output all elements for arrays, bytes, and strings longer than "
                        "--truncate-length")
    p.add_argument("--truncate-length", "-l", type=_unsigned_int,
                   default=msgutil.DEFAULT_TRUNCATE_LENGTH,
                   help="The length to truncate arrays, bytes, and strings to (default: %(default)s)")
    p.add_argument("--no-arr", action="store_true", help="Don't print array fields of messages")
    p.add_argument("--no-str", action="store_true", help="Don't print string fields of messages")
    p.add_argument("--flow-style", action="store_true", help="Print collections in the flow style")
    p.add_argument("--raw", action="store_true", help="Echo the raw binary representation")
    p.add_argument("--filter", dest="filter_expr",
                   help="Python expression to filter messages that are printed; "
                        "it can use m (the message)")
    p.add_argument("--once", action="store_true",
                   help="Print the first message received and then exit")
    p.add_argument("--timeout", metavar="N", type=_positive_float, default=None,
                   help="Set a timeout in seconds for waiting")
    p.add_argument("--include-message-info", "-i", action="store_true",
                   help="Shows the associated message info")
    p.set_defaults(func=echo_main)


def _add_hz(verbs) -> None:
    """`ros2 topic hz`: its flags, as ros2cli has them."""
    p = verbs.add_parser("hz", help="Print the average publishing rate to screen")
    add_spin_time_argument(p)
    p.add_argument("topic_name", help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument("--window", "-w", dest="window_size", type=_positive_int,
                   default=DEFAULT_WINDOW_SIZE, metavar="WINDOW",
                   help="window size, in # of messages, for calculating rate (default: %(default)s)")
    p.add_argument("--filter", dest="filter_expr", default=None, metavar="EXPR",
                   help="only measure messages matching the specified Python expression")
    p.add_argument("--wall-time", dest="use_wtime", action="store_true",
                   help="accepted for compatibility: rates are always measured in wall time here")
    p.set_defaults(func=hz_main)


def _add_pub(verbs) -> None:
    """`ros2 topic pub`: its flags, as ros2cli has them."""
    p = verbs.add_parser("pub", help="Publish a message to a topic")
    p.add_argument("topic_name", help="Name of the ROS topic to publish to (e.g. '/chatter')")
    p.add_argument("message_type", help="Type of the ROS message (e.g. 'std_msgs/String')")
    group = p.add_mutually_exclusive_group()
    group.add_argument("values", nargs="?", default="{}",
                       help="Values to fill the message with in YAML format "
                            "(e.g. 'data: Hello World'), otherwise defaults")
    group.add_argument("--stdin", action="store_true", help="Read values from standard input")
    p.add_argument("-r", "--rate", metavar="N", type=_positive_float, default=1.0,
                   help="Publishing rate in Hz (default: 1)")
    p.add_argument("-p", "--print", metavar="N", type=int, default=1,
                   help="Only print every N-th published message (default: 1)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("-1", "--once", action="store_true", help="Publish one message and exit")
    group.add_argument("-t", "--times", type=_nonnegative_int, default=0,
                       help="Publish this number of times and then exit")
    p.add_argument("-w", "--wait-matching-subscriptions", type=_nonnegative_int, default=None,
                   help="Wait until finding the specified number of matching subscriptions "
                        "(default: 1 with --once/--times, else 0)")
    p.add_argument("--max-wait-time-secs", type=_positive_float, default=None,
                   help="Maximum wait time for the matching subscriptions")
    p.add_argument("--keep-alive", metavar="N", type=_positive_float, default=0.1,
                   help="Keep publishing node alive for N seconds after the last msg (default: 0.1)")
    p.add_argument("-n", "--node-name", help="Name of the created publishing node")
    _add_qos_arguments(p, "publish", "default")
    p.set_defaults(func=pub_main)


def _print_help(parser):
    parser.print_help()
    return 0


# --------------------------------------------------------------------------------------------
# argument helpers
# --------------------------------------------------------------------------------------------
def _positive_int(text):
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = -1
    if value <= 0:
        raise argparse.ArgumentTypeError("value must be a positive integer")
    return value


def _unsigned_int(text):
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError("value must be non-negative integer")
    return value


_nonnegative_int = _unsigned_int


def _positive_float(text):
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError("Expects a floating point number") from None
    if value <= 0.0:
        raise argparse.ArgumentTypeError("Value must be positive")
    return value


_QOS_PROFILES = ["unknown", "default", "system_default", "sensor_data", "services_default",
                 "parameters", "parameter_events", "action_status_default", "best_available"]
_HISTORY = ["system_default", "keep_last", "keep_all", "unknown"]
_RELIABILITY = ["system_default", "reliable", "best_effort", "unknown", "best_available"]
_DURABILITY = ["system_default", "transient_local", "volatile", "unknown", "best_available"]
_LIVELINESS = ["system_default", "automatic", "manual_by_topic", "unknown", "best_available"]


def _add_qos_arguments(parser, verb, default_profile):
    parser.add_argument("--qos-profile", choices=_QOS_PROFILES, default=default_profile,
                        help=f"Quality of service preset profile to {verb} with "
                             f"(default: {default_profile})")
    parser.add_argument("--qos-depth", metavar="N", type=int,
                        help=f"Queue size setting to {verb} with (overrides --qos-profile)")
    parser.add_argument("--qos-history", choices=_HISTORY,
                        help=f"History of samples setting to {verb} with")
    parser.add_argument("--qos-reliability", choices=_RELIABILITY,
                        help=f"Quality of service reliability setting to {verb} with "
                             "(default: compatible with the running endpoints)")
    parser.add_argument("--qos-durability", choices=_DURABILITY,
                        help=f"Quality of service durability setting to {verb} with "
                             "(default: compatible with the running endpoints)")
    parser.add_argument("--qos-liveliness", choices=_LIVELINESS,
                        help=f"Quality of service liveliness setting to {verb} with")
    parser.add_argument("--qos-liveliness-lease-duration-seconds", type=float,
                        help=f"Quality of service liveliness lease duration to {verb} with")


def _qos_overridden(args):
    return any(getattr(args, k) is not None for k in (
        "qos_reliability", "qos_durability", "qos_depth", "qos_history", "qos_liveliness",
        "qos_liveliness_lease_duration_seconds"))


def _qos_from_args(args):
    """The --qos-profile preset with the explicit --qos-* overrides applied."""
    from rclpy.duration import Duration
    from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSLivelinessPolicy,
                           QoSPresetProfiles, QoSReliabilityPolicy)

    profile = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    if args.qos_history:
        profile.history = QoSHistoryPolicy.get_from_short_key(args.qos_history)
    if args.qos_durability:
        profile.durability = QoSDurabilityPolicy.get_from_short_key(args.qos_durability)
    if args.qos_reliability:
        profile.reliability = QoSReliabilityPolicy.get_from_short_key(args.qos_reliability)
    if args.qos_liveliness:
        profile.liveliness = QoSLivelinessPolicy.get_from_short_key(args.qos_liveliness)
    lease = args.qos_liveliness_lease_duration_seconds
    if lease is not None and lease >= 0:
        profile.liveliness_lease_duration = Duration(seconds=lease)
    if args.qos_depth is not None and args.qos_depth >= 0:
        profile.depth = args.qos_depth
    elif profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL and profile.depth == 0:
        profile.depth = 1
    return profile


def _subscription_qos(node, topic, args):
    """ros2cli's choice: the preset, made reliable / transient local when every publisher is."""
    from rclpy.qos import QoSDurabilityPolicy, QoSReliabilityPolicy

    if _qos_overridden(args):
        return _qos_from_args(args)
    profile = _qos_from_args(args)
    pubs = node.get_publishers_info_by_topic(topic)
    if not pubs:
        return profile
    reliable = sum(p.qos_profile.reliability == QoSReliabilityPolicy.RELIABLE for p in pubs)
    latched = sum(p.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
    if reliable == len(pubs):
        profile.reliability = QoSReliabilityPolicy.RELIABLE
    else:
        if reliable:
            print("Some, but not all, publishers are offering QoSReliabilityPolicy.RELIABLE. "
                  "Falling back to QoSReliabilityPolicy.BEST_EFFORT as it will connect to all "
                  "publishers")
        profile.reliability = QoSReliabilityPolicy.BEST_EFFORT
    if latched == len(pubs):
        profile.durability = QoSDurabilityPolicy.TRANSIENT_LOCAL
    else:
        if latched:
            print("Some, but not all, publishers are offering QoSDurabilityPolicy.TRANSIENT_LOCAL. "
                  "Falling back to QoSDurabilityPolicy.VOLATILE as it will connect to all "
                  "publishers")
        profile.durability = QoSDurabilityPolicy.VOLATILE
    return profile


# --------------------------------------------------------------------------------------------
# graph helpers
# --------------------------------------------------------------------------------------------
def _names_and_types(node, include_hidden):
    from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

    return [(n, t) for n, t in node.get_topic_names_and_types()
            if include_hidden or not topic_or_service_is_hidden(n)]


def _expand(node, topic):
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name

    try:
        name = expand_topic_name(topic, node.get_name(), node.get_namespace())
        validate_full_topic_name(name)
    except Exception as e:  # noqa: BLE001 - rclpy raises several kinds; all mean "bad name"
        raise RuntimeError(str(e)) from None
    return name


def _topic_class(node, topic):
    """The message class of ``topic`` from the graph, or None while the topic is unknown."""
    for name, types in node.get_topic_names_and_types():
        if name == topic:
            if len(types) > 1:
                raise RuntimeError(f"Cannot echo topic '{topic}', as it contains more than one "
                                   f"type: [{', '.join(types)}]")
            try:
                return msgutil.get_message_class(types[0])
            except ValueError:
                raise RuntimeError(f"The message type '{types[0]}' is invalid") from None
    return None


def _wait_for_topic_class(direct, topic, timeout=None):
    cls = _topic_class(direct.node, topic)
    if cls is None:
        print(f"WARNING: topic [{topic}] does not appear to be published yet")
        cls = direct.wait_for(lambda: _topic_class(direct.node, topic), timeout)
    return cls


def _class_from_arg(name):
    try:
        return msgutil.get_message_class(name)
    except ValueError:
        raise RuntimeError("The passed message type is invalid") from None


def _expr(expr):
    code = compile(expr, "<filter>", "eval")
    return lambda m: eval(code, {}, {"m": m})  # noqa: S307 - the user's own expression, as in ros2cli


# --------------------------------------------------------------------------------------------
# verbs
# --------------------------------------------------------------------------------------------
def list_main(args):
    with DirectNode(0.0) as direct:
        direct.discover(args.spin_time)
        node = direct.node
        entries = []
        for name, types in _names_and_types(node, args.include_hidden_topics):
            counts = (node.count_publishers(name), node.count_subscribers(name)) if args.verbose \
                else (0, 0)
            entries.append((name, types, *counts))
    if args.count_topics:
        print(len(entries))
        return 0
    if args.verbose:
        for is_pub in (True, False):
            lines = ["Published topics:" if is_pub else "Subscribed topics:"]
            for name, types, pubs, subs in entries:
                count = pubs if is_pub else subs
                if count:
                    what = "publisher" if is_pub else "subscriber"
                    lines.append(f" * {name} [{', '.join(types)}] {count} {what}"
                                 + ("s" if count > 1 else ""))
            print("\n".join(lines) + "\n")
        return 0
    for name, types, _, _ in entries:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def _known_types(direct, topic, spin_time):
    """The types of ``topic`` once the graph shows it (waiting up to DISCOVERY_PATIENCE s)."""
    direct.spin(spin_time)

    def types():
        return dict(direct.node.get_topic_names_and_types()).get(topic)

    if types() is None and direct.wait_for(types, DISCOVERY_PATIENCE - spin_time) is not None:
        direct.spin(ENDPOINT_SETTLE)  # the topic's other endpoints
    return types()


def type_main(args):
    with DirectNode(0.0) as direct:
        types = _known_types(direct, _expand(direct.node, args.topic_name), args.spin_time)
    if types is None:
        return f"Unknown topic '{args.topic_name}'"
    print("\n".join(types))
    return 0


UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"  # rmw's name for an endpoint whose node it has not heard of yet


def info_main(args):
    with DirectNode(0.0) as direct:
        node = direct.node
        topic = _expand(node, args.topic_name)
        types = _known_types(direct, topic, args.spin_time)
        if types is None:
            return f"Unknown topic '{args.topic_name}'"
        end = "\n\n" if args.verbose else "\n"
        if args.verbose:  # an endpoint is discovered before its node's name (a second discovery message)
            direct.wait_for(lambda: all(i.node_name != UNKNOWN_NODE_NAME for i in
                                        node.get_publishers_info_by_topic(topic)
                                        + node.get_subscriptions_info_by_topic(topic)), DISCOVERY_PATIENCE)
        print(f"Type: {types[0] if len(types) == 1 else types}", end=end)
        print(f"Publisher count: {node.count_publishers(topic)}", end=end)
        if args.verbose:
            for info in node.get_publishers_info_by_topic(topic):
                print(info, end=end)
        print(f"Subscription count: {node.count_subscribers(topic)}", end=end)
        if args.verbose:
            for info in node.get_subscriptions_info_by_topic(topic):
                print(info, end=end)
    return 0


def echo_main(args):
    import rclpy

    field = None
    if args.field is not None:
        field = [f for f in args.field.split(".") if f]
        if not field:
            return f"Invalid field value '{args.field}'"
    truncate = None if args.full_length else args.truncate_length
    keep = _expr(args.filter_expr) if args.filter_expr else None

    with DirectNode(args.spin_time) as direct:
        node = direct.node
        topic = _expand(node, args.topic_name)
        started = time.monotonic()
        if args.message_type is not None:
            cls = _class_from_arg(args.message_type)
        else:
            cls = _wait_for_topic_class(direct, topic, args.timeout)
            if cls is None:
                return 0  # --timeout while waiting for the topic
        qos = _subscription_qos(node, topic, args)
        done = False

        def on_message(msg, info):  # two required parameters: rclpy then passes the info
            nonlocal done
            if done:
                return
            value = msg
            for name in field or ():
                try:
                    value = getattr(value, name)
                except AttributeError as e:
                    raise RuntimeError(f"Invalid field '{'.'.join(field)}': {e}") from None
            if keep is not None and not keep(value):
                return
            if args.once:
                done = True
            _print_message(value, info, args, truncate)

        callback = on_message if args.include_message_info else (lambda msg: on_message(msg, None))
        node.create_subscription(cls, topic, callback, qos, raw=args.raw)
        while rclpy.ok() and not done:
            if args.timeout is not None and time.monotonic() - started >= args.timeout:
                break
            rclpy.spin_once(node, timeout_sec=0.1)
    return 0


def _print_message(value, info, args, truncate) -> None:
    """One received message (or field) as `ros2 topic echo` prints it: raw bytes, a CSV line, or YAML."""
    if isinstance(value, bytes) and args.raw:
        if info is not None:
            print(f"---Got new message, message info:---\n{info}\n---Message data:---")
        print(value, end="\n---\n")
        return
    if args.csv:
        line = msgutil.to_csv(value, truncate_length=truncate, no_arr=args.no_arr, no_str=args.no_str)
        if info is not None:  # ros2cli: the info values first
            line = ",".join(str(x) for x in info.values()) + "," + line
        print(line)
        return
    if info is not None:
        print(yaml.dump(dict(info)), end="---\n")
    if msgutil.is_message(value) or msgutil.is_sequence(value):
        print(msgutil.to_yaml(value, truncate_length=truncate, no_arr=args.no_arr, no_str=args.no_str,
                              flow_style=args.flow_style), end="---\n")
    else:
        print(msgutil.to_plain(value, truncate_length=truncate, no_str=args.no_str), end="\n---\n")


class _RateMeter:
    """Inter-arrival statistics over a sliding window, printed once a second like ros2cli's hz."""

    def __init__(self, window):
        self.deltas = collections.deque(maxlen=window)
        self.last = None
        self.last_printed = None

    def tick(self, now_ns):
        if self.last is not None and now_ns >= self.last:
            self.deltas.append(now_ns - self.last)
        self.last = now_ns

    def report(self):
        if not self.deltas:
            return None
        if self.last_printed is None:
            self.last_printed = self.last
            return None
        if self.last < self.last_printed + 1e9:
            return None
        self.last_printed = self.last
        n = len(self.deltas)
        mean = sum(self.deltas) / n
        rate = 1e9 / mean if mean > 0 else 0.0
        std = math.sqrt(sum((d - mean) ** 2 for d in self.deltas) / n)
        return ("average rate: %.3f\n\tmin: %.3fs max: %.3fs std dev: %.5fs window: %s"
                % (rate, min(self.deltas) * 1e-9, max(self.deltas) * 1e-9, std * 1e-9, n))


def hz_main(args):
    import rclpy
    from rclpy.qos import qos_profile_sensor_data

    keep = _expr(args.filter_expr) if args.filter_expr else None
    with DirectNode(args.spin_time) as direct:
        node = direct.node
        topic = _expand(node, args.topic_name)
        cls = _wait_for_topic_class(direct, topic)
        meter = _RateMeter(args.window_size)

        def on_message(msg):
            if keep is None or keep(msg):
                meter.tick(time.time_ns())

        node.create_subscription(cls, topic, on_message, qos_profile_sensor_data,
                                 raw=keep is None)
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
            line = meter.report()
            if line:
                print(line)
    return 0


def _wait_for_subscriptions(node, pub, wanted: int, max_wait: float | None) -> str | None:
    """Wait for ``wanted`` matched subscriptions as ros2cli does (its message every second, a timeout after
    ``max_wait``); the refusal's text, or None."""
    waited = 0.0
    ticks = 0
    while pub.get_subscription_count() < wanted:
        if not ticks:
            print(f"Waiting for at least {wanted} matching subscription(s)...")
        if max_wait is not None and waited >= max_wait:
            return (f"Timed out waiting for subscribers: Expected {wanted} subcribers but "
                    f"only got {pub.get_subscription_count()} subscribers")
        ticks = (ticks + 1) % 10
        time.sleep(DEFAULT_WAIT_TIME)
        waited += DEFAULT_WAIT_TIME
    if wanted:
        # ros2cli stops waiting at the first N; a --once sent then reaches only the readers matched
        # so far (RViz's goal tool has the same race). The stand-in gives the readers the graph
        # already shows for the topic a moment more to match (at most 1 s).
        end = time.monotonic() + 1.0
        while time.monotonic() < end and pub.get_subscription_count() < len(
                [i for i in node.get_subscriptions_info_by_topic(pub.topic_name) if i.node_name != node.get_name()]):
            time.sleep(0.05)
    return None


def pub_main(args):
    import rclpy

    qos = _qos_from_args(args)
    times = 1 if args.once else args.times
    wait_subs = args.wait_matching_subscriptions
    if wait_subs is None:
        wait_subs = int(times != 0)
    if wait_subs == 0 and args.max_wait_time_secs is not None:
        return ("--max-wait-time-secs option is only effective with "
                "--wait-matching-subscriptions, --once or --times")
    cls = _class_from_arg(args.message_type)
    try:
        values = yaml.safe_load(sys.stdin.read() if args.stdin else args.values)
    except yaml.YAMLError as e:
        return f"The passed value is not valid YAML: {e}"
    if values is None:
        values = {}
    if not isinstance(values, dict):
        return "The passed value needs to be a dictionary in YAML format"

    with DirectNode(0.0, node_name=args.node_name) as direct:
        node = direct.node
        pub = node.create_publisher(cls, args.topic_name, qos)
        refused = _wait_for_subscriptions(node, pub, wait_subs, args.max_wait_time_secs)
        if refused:
            return refused

        msg = cls()
        stamp_setters = []
        try:
            msgutil.fill_message(msg, values, stamp_setters=stamp_setters)
        except Exception as e:  # noqa: BLE001 - any mismatch is the user's input, reported as such
            return f"Failed to populate field: {e}"
        print("publisher: beginning loop")
        count = 0

        def publish_once():
            nonlocal count
            now = node.get_clock().now().to_msg()
            for setter in stamp_setters:
                setter(now)
            count += 1
            if args.print and count % args.print == 0:
                print(f"publishing #{count}: {msg!r}\n")
            pub.publish(msg)

        publish_once()
        if times != 1:
            timer = node.create_timer(1.0 / args.rate, publish_once)
            while rclpy.ok() and (times == 0 or count < times):
                rclpy.spin_once(node, timeout_sec=0.1)
            node.destroy_timer(timer)
        time.sleep(args.keep_alive)  # let the last message reach the wire
    return 0
