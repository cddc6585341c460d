"""The live view: the Foxglove WebSocket protocol as a client outside the project speaks it.

The client here is written from the protocol's description only (the ``websockets`` package, no
foxglove code): a JSON ``serverInfo`` and ``advertise`` messages, the client's ``subscribe``, binary
messageData frames (opcode 1, subscription id u32, receive time u64, payload; little endian). What
it receives is decoded twice, by rclpy (the graph's own type support) and by mcap_ros2 from the
advertised ``ros2msg`` schema text alone (what the Foxglove app does), so a wrong schema fails.

* the server module alone: channels with schemas, a message sent and received byte for byte, a
  latched message replayed to a late subscriber, a port that is taken is one clear error;
* ``run_stack.py --idle --foxglove 0``: every topic of the graph advertised as foxglove_bridge does,
  /odom received and decoded to a finite pose, every topic of the shipped layout served; a second
  bridge started after the episode began still serves the latched goal and obstacles;
* the bridge beside a publisher of the test's own: every topic advertised but subscribed in ROS only
  while a client watches it (counted on the graph, as ``ros2 topic info -v`` sees the bridge), /tf
  alone subscribing the odometry, a latched message published before the bridge started reaching a
  first and a second client, the subscriptions gone when the clients leave;
* ``ros2 bag play --foxglove 0`` of a bag written here: the bag's messages, with their recorded times;
* the layout file: the format Foxglove exports (configById + layout tree), panel settings named as
  foxglove-sdk's layout model names them, plot paths into the fields the graph publishes.
"""

import asyncio
import json
import math
import os
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
LAYOUT = ROOT / "config" / "foxglove_layout.json"
# foxglove_bridge >= 3 (and foxglove-sdk) speak "foxglove.sdk.v1", the same protocol as
# "foxglove.websocket.v1" renamed; the Foxglove app offers both, and so does this client.
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]

websockets = pytest.importorskip("websockets")
pytest.importorskip("foxglove")


class Client:
    """A minimal Foxglove WebSocket client: channels advertised, subscriptions, messageData frames."""

    def __init__(self, ws):
        self.ws = ws
        self.server_info: dict | None = None
        self.channels: dict[str, dict] = {}   # topic -> advertised channel
        self.subscribed: dict[int, str] = {}  # subscription id -> topic
        self.refused: dict[int, int] = {}     # channel id -> subscribes refused as unknown

    async def pump(self, until, timeout: float):
        """Read frames until ``until(frame)`` returns a value (frame: dict for JSON, tuple for data)."""
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"nothing wanted within {timeout} s; channels {sorted(self.channels)}")
            raw = await asyncio.wait_for(self.ws.recv(), left)
            if isinstance(raw, str):
                frame = json.loads(raw)
                if frame.get("op") == "serverInfo":
                    self.server_info = frame
                elif frame.get("op") == "advertise":
                    for c in frame["channels"]:
                        self.channels[c["topic"]] = c
                elif frame.get("op") == "unadvertise":
                    gone = set(frame["channelIds"])
                    self.channels = {t: c for t, c in self.channels.items() if c["id"] not in gone}
                elif frame.get("op") == "status" and re.match(r"Unknown channel ID: \d+$", frame.get("message", "")):
                    await self._resubscribe(int(frame["message"].rsplit(" ", 1)[1]))
            else:
                assert raw[0] == 1, f"binary opcode {raw[0]}, expected 1 (messageData)"
                sub, stamp = struct.unpack_from("<IQ", raw, 1)
                frame = (self.subscribed[sub], stamp, bytes(raw[13:]))
            got = until(frame)
            if got:
                return got

    async def subscribe(self, topics) -> None:
        subs = []
        for topic in topics:
            sid = len(self.subscribed) + 1
            self.subscribed[sid] = topic
            subs.append({"id": sid, "channelId": self.channels[topic]["id"]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def _resubscribe(self, channel_id: int) -> None:
        """foxglove-sdk (0.30) can refuse a subscribe to a channel it has just advertised, when the
        client answers before the server has filed the channel (seen on a loaded machine: "Unknown
        channel ID: 7"); a moment later it knows the channel. Not the bridge's doing: subscribe again."""
        subs = [{"id": sid, "channelId": channel_id} for sid, topic in self.subscribed.items()
                if self.channels.get(topic, {}).get("id") == channel_id]
        self.refused[channel_id] = self.refused.get(channel_id, 0) + 1
        if subs and self.refused[channel_id] <= 5:  # a channel it never files stays refused: the test fails
            await asyncio.sleep(0.05)
            await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def unsubscribe(self, topics) -> None:
        ids = [sid for sid, topic in self.subscribed.items() if topic in set(topics)]
        await self.ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": ids}))


def connect(url: str):
    return websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=10)


def decode_with_schema(channel: dict, payload: bytes):
    """Decode CDR with nothing but the advertised schema (mcap_ros2 builds its decoder from the text)."""
    from mcap_ros2._dynamic import generate_dynamic

    return generate_dynamic(channel["schemaName"], channel["schema"])[channel["schemaName"]](payload)


def odometry_bytes(x: float, y: float, stamp_s: int) -> bytes:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    m = Odometry()
    m.header.frame_id, m.child_frame_id = "world", "base_link"
    m.header.stamp.sec = stamp_s
    m.pose.pose.position.x, m.pose.pose.position.y = x, y
    m.pose.pose.orientation.w = 1.0
    return serialize_message(m)


# ---------------------------------------------------------------------------------- server alone
def test_server_advertises_sends_and_replays_latched():
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message

    from robofish_ros.bag.foxglove_server import FoxgloveServer, LiveViewError

    goal = PoseStamped()
    goal.header.frame_id = "world"
    goal.pose.position.x = 3.0
    goal_cdr = serialize_message(goal)
    odom_cdr = odometry_bytes(1.5, -2.0, 7)

    async def scenario(server):
        async with connect(server.url) as ws:
            assert ws.subprotocol in SUBPROTOCOLS
            client = Client(ws)
            await client.pump(lambda f: {"/odom", "/goal_pose"} <= set(client.channels), 5)
            assert client.server_info["supportedEncodings"] == ["cdr"]
            for topic, msgtype in (("/odom", "nav_msgs/msg/Odometry"), ("/goal_pose", "geometry_msgs/msg/PoseStamped")):
                c = client.channels[topic]
                assert (c["encoding"], c["schemaName"], c["schemaEncoding"]) == ("cdr", msgtype, "ros2msg")
            # the dependencies travel with the definition, as in an MCAP schema of ros2 bag record
            assert "MSG: geometry_msgs/PoseWithCovariance" in client.channels["/odom"]["schema"]
            await client.subscribe(["/odom", "/goal_pose"])
            # the goal was sent before anyone subscribed: it comes again, with its time
            latched = await client.pump(lambda f: isinstance(f, tuple) and f[0] == "/goal_pose" and f, 5)
            assert latched[1:] == (11, goal_cdr)
            await asyncio.sleep(0.2)
            server.log("/odom", odom_cdr, 123_456_789_000)
            topic, stamp, payload = await client.pump(lambda f: isinstance(f, tuple) and f[0] == "/odom" and f, 5)
            assert stamp == 123_456_789_000 and payload == odom_cdr
            assert deserialize_message(payload, Odometry).pose.pose.position.x == 1.5
            assert decode_with_schema(client.channels["/odom"], payload).pose.pose.position.y == -2.0

    with FoxgloveServer(port=0) as server:
        assert server.url.startswith("ws://127.0.0.1:")  # localhost unless asked
        server.advertise("/odom", "nav_msgs/msg/Odometry")
        server.advertise("/goal_pose", "geometry_msgs/msg/PoseStamped", latched=True)
        server.log("/goal_pose", goal_cdr, 11)
        with pytest.raises(LiveViewError, match="/odom: already served as nav_msgs/msg/Odometry"):
            server.advertise("/odom", "std_msgs/msg/String")
        with pytest.raises(LiveViewError, match="/x: message type 'no_msgs/msg/Nothing'"):
            server.advertise("/x", "no_msgs/msg/Nothing")
        with pytest.raises(LiveViewError, match=rf"127\.0\.0\.1:{server.port}: .*(in use|bind)"):
            FoxgloveServer(port=server.port)
        asyncio.run(scenario(server))


# ---------------------------------------------------------------------------------- the graph live
def _served_url(log: Path, proc, timeout: float) -> str:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise AssertionError(f"run_stack exited {proc.returncode}: {proc.stderr.read()[-2000:]}")
        m = re.search(r"serving on (ws://\S+:\d+)", log.read_text() if log.exists() else "")
        if m:
            return m.group(1)
        time.sleep(0.2)
    raise AssertionError(f"no 'serving on' line in {log} within {timeout} s")


def layout_topics() -> set[str]:
    cfg = json.loads(LAYOUT.read_text())["configById"]
    topics = set()
    for panel in cfg.values():
        topics |= {t for t in panel.get("topics", {})}
        topics |= {p["value"].split(".")[0] for p in panel.get("paths", [])}
        if panel.get("topicPath"):
            topics.add(panel["topicPath"].split(".")[0])
    return topics


@pytest.mark.slow  # ~11 s; a Foxglove client's goal through run_stack --foxglove: the test below
@pytest.mark.timeout(150)
def test_run_stack_foxglove_serves_the_graph(tmp_path):
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    sys.path.insert(0, str(ROOT / "test"))
    from test_graph import graph_env

    env = graph_env()
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--idle", "--foxglove", "0",
                             "--out", str(out)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wanted = layout_topics() | {"/odom"}

    async def scenario(url):
        async with connect(url) as ws:
            client = Client(ws)
            await client.pump(lambda f: wanted <= set(client.channels), 60)
            for topic, c in client.channels.items():
                assert c["encoding"] == "cdr" and c["schemaEncoding"] == "ros2msg", topic
                assert c["schemaName"].count("/msg/") == 1 and c["schema"].strip(), topic
            await client.subscribe(["/odom", "/cpg/state"])
            seen = {}
            await client.pump(lambda f: isinstance(f, tuple) and seen.setdefault(f[0], f) and len(seen) == 2, 30)
            return client.channels, seen

    async def latecomer(url):  # a bridge started after the episode began: the latched topics still come
        async with connect(url) as ws:
            client = Client(ws)
            await client.pump(lambda f: {"/goal_pose", "/obstacles"} <= set(client.channels), 60)
            await client.subscribe(["/goal_pose", "/obstacles"])
            seen = {}
            await client.pump(lambda f: isinstance(f, tuple) and seen.setdefault(f[0], f) and len(seen) == 2, 30)
            return client.channels, seen

    late = None
    try:
        url = _served_url(out / "logs" / "foxglove_bridge.log", proc, 60)
        assert url.startswith("ws://127.0.0.1:")
        channels, seen = asyncio.run(scenario(url))
        late_log = tmp_path / "late_bridge.log"
        with open(late_log, "w") as f:
            late = subprocess.Popen([sys.executable, "-m", "robofish_ros.nodes.foxglove_bridge", "--ros-args",
                                     "-p", "port:=0"], env=env, stdout=f, stderr=subprocess.STDOUT)
        late_channels, late_seen = asyncio.run(latecomer(_served_url(late_log, late, 60)))
        late.send_signal(signal.SIGINT)
        assert late.wait(timeout=20) == 0
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        for p in (late, proc):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)  # run_stack stops its nodes (a SIGKILL would orphan them)
                try:
                    p.communicate(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.communicate()
    assert proc.returncode == 130, err[-2000:]
    goal = decode_with_schema(late_channels["/goal_pose"], late_seen["/goal_pose"][2])
    assert goal.header.frame_id == "world" and math.isfinite(goal.pose.position.x)
    assert decode_with_schema(late_channels["/obstacles"], late_seen["/obstacles"][2]).markers  # DELETEALL at least
    _, stamp, payload = seen["/odom"]
    odom = deserialize_message(payload, Odometry)
    p = odom.pose.pose
    assert all(math.isfinite(v) for v in (p.position.x, p.position.y, p.orientation.z, p.orientation.w))
    assert (odom.header.frame_id, odom.child_frame_id) == ("world", "base_link")
    assert decode_with_schema(channels["/odom"], payload).pose.pose.position.x == p.position.x
    state = decode_with_schema(channels["/cpg/state"], seen["/cpg/state"][2]).data
    assert len(state) >= 5 and all(math.isfinite(v) for v in state)  # t, λ, κ, θ1_cmd, θ2_cmd, ...
    assert channels["/tf"]["schemaName"] == "tf2_msgs/msg/TFMessage"  # derived from /odom, as in the bag


# ---------------------------------------------------------------------------------- on demand
class GraphProbe:
    """An rclpy node of the test on a domain of its own: publishers, and the graph's view of who
    subscribes (``get_subscriptions_info_by_topic``, what ``ros2 topic info -v`` shows)."""

    def __init__(self, domain: int):
        import rclpy

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, args=[], domain_id=domain,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node("on_demand_probe", context=self.ctx)

    def bridge_readers(self, topic: str) -> int:
        return sum(i.node_name == "foxglove_bridge" for i in self.node.get_subscriptions_info_by_topic(topic))

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


async def _until(cond, timeout: float, what: str):
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"{what}: not within {timeout} s")
        await asyncio.sleep(0.05)


@pytest.mark.timeout(90)
def test_bridge_subscribes_only_to_what_clients_watch(tmp_path):
    """Every topic advertised, none subscribed in ROS until a client subscribes; /tf alone needs the
    odometry; a latched topic subscribed late still brings its message (from DDS for the first
    client, from the bridge for the second); the last client leaving ends the subscription."""
    import threading

    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message

    sys.path.insert(0, str(ROOT / "test"))
    from test_graph import graph_env

    env = graph_env()
    probe = GraphProbe(int(env["ROS_DOMAIN_ID"]))
    node = probe.node
    odom_pub = node.create_publisher(Odometry, "/odom", 10)
    latched_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
    goal_pub = node.create_publisher(PoseStamped, "/goal_pose", latched_qos)
    goal = PoseStamped()
    goal.header.frame_id = "world"
    goal.pose.position.x = 4.25
    goal_pub.publish(goal)  # before the bridge exists: only DDS's history can bring it
    stop = threading.Event()

    def publish_odometry():
        odom = Odometry()
        odom.header.frame_id, odom.child_frame_id = "world", "base_link"
        odom.pose.pose.orientation.w = 1.0
        while not stop.wait(0.05):
            odom.pose.pose.position.x += 0.01
            odom_pub.publish(odom)

    publisher = threading.Thread(target=publish_odometry, daemon=True)
    publisher.start()
    log = tmp_path / "bridge.log"
    with open(log, "w") as f:
        bridge = subprocess.Popen([sys.executable, "-m", "robofish_ros.nodes.foxglove_bridge", "--ros-args",
                                   "-p", "port:=0", "-p", "nice:=0"], env=env, stdout=f, stderr=subprocess.STDOUT)

    def data(topic):
        return lambda f: isinstance(f, tuple) and f[0] == topic and f

    async def scenario(url):
        async with connect(url) as ws:
            client = Client(ws)
            await client.pump(lambda f: {"/odom", "/tf", "/goal_pose"} <= set(client.channels), 30)
            await asyncio.sleep(1.5)  # three discovery periods: nothing subscribed meanwhile
            assert (probe.bridge_readers("/odom"), probe.bridge_readers("/goal_pose")) == (0, 0)
            # /tf alone: the bridge needs /odom for it, and sends /tf but no /odom
            await client.subscribe(["/tf"])
            await _until(lambda: probe.bridge_readers("/odom") == 1, 10, "the bridge's /odom reader for /tf")
            got = []
            await client.pump(lambda f: isinstance(f, tuple) and got.append(f) is None and len(got) >= 5, 10)
            assert {f[0] for f in got} == {"/tf"}
            assert probe.bridge_readers("/goal_pose") == 0
            # /odom as well: still one reader, now its own messages come
            await client.subscribe(["/odom"])
            odom = await client.pump(data("/odom"), 10)
            assert deserialize_message(odom[2], Odometry).child_frame_id == "base_link"
            assert probe.bridge_readers("/odom") == 1
            # the latched goal, published before the bridge started, subscribed now
            await client.subscribe(["/goal_pose"])
            first = await client.pump(data("/goal_pose"), 10)
            assert deserialize_message(first[2], PoseStamped).pose.position.x == 4.25
            assert probe.bridge_readers("/goal_pose") == 1
            async with connect(url) as ws2:  # a second client joins the existing reader
                second = Client(ws2)
                await second.pump(lambda f: "/goal_pose" in second.channels, 10)
                await second.subscribe(["/goal_pose"])
                again = await second.pump(data("/goal_pose"), 10)
                assert again[2] == first[2]
            assert probe.bridge_readers("/goal_pose") == 1  # the first client still watches it
            await client.unsubscribe(["/tf", "/odom"])
            await _until(lambda: probe.bridge_readers("/odom") == 0, 10, "the /odom reader gone")
            assert probe.bridge_readers("/goal_pose") == 1
        await _until(lambda: probe.bridge_readers("/goal_pose") == 0, 10, "the /goal_pose reader gone")

    try:
        asyncio.run(scenario(_served_url(log, bridge, 30)))
        bridge.send_signal(signal.SIGINT)
        assert bridge.wait(timeout=20) == 0, log.read_text()[-2000:]
    finally:
        stop.set()
        publisher.join(timeout=5)
        if bridge.poll() is None:
            bridge.kill()
            bridge.wait()
        probe.close()
    assert "subscribed to 0 of" in log.read_text()


# ---------------------------------------------------------------------------------- bag play
@pytest.mark.timeout(90)
def test_bag_play_foxglove_serves_the_bag(tmp_path):
    from robofish_ros.bag import BagWriter

    bag = tmp_path / "bag"
    sent = {}
    with BagWriter(bag) as w:
        w.add_topic("/odom", "nav_msgs/msg/Odometry", [])
        for i in range(20):
            t = 1_000_000_000 * 100 + i * 50_000_000  # 20 Hz from t = 100 s
            sent[t] = odometry_bytes(0.1 * i, 0.0, 100)
            w.write("/odom", t, sent[t])
    # play waits up to ROBOFISH_ROS2CLI_PATIENCE for ROS readers before the first message; none will
    # come here (the Foxglove client is no ROS reader), and the suite's 20 s (conftest) would use up
    # the client's whole wait below
    env = dict(os.environ, ROBOFISH_ROS2CLI_PATIENCE="2")
    proc = subprocess.Popen([str(BIN / "ros2"), "bag", "play", str(bag), "--loop", "--foxglove", "0"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    async def scenario(url):
        async with connect(url) as ws:
            client = Client(ws)
            await client.pump(lambda f: "/odom" in client.channels, 10)
            assert client.channels["/odom"]["schemaName"] == "nav_msgs/msg/Odometry"
            await client.subscribe(["/odom"])
            got = []
            await client.pump(lambda f: isinstance(f, tuple) and got.append(f) is None and len(got) >= 5, 20)
            return client.channels["/odom"], got

    try:
        url = None
        end = time.monotonic() + 30
        lines = []
        while url is None and time.monotonic() < end and proc.poll() is None:
            line = proc.stdout.readline()
            lines.append(line)
            m = re.search(r"(ws://\S+:\d+)", line)
            url = m.group(1) if m else None
        assert url, "".join(lines)
        channel, got = asyncio.run(scenario(url))
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    for _, stamp, payload in got:
        assert sent[stamp] == payload  # the recorded time and the recorded bytes
    assert decode_with_schema(channel, got[-1][2]).header.frame_id == "world"


# ---------------------------------------------------------------------------------- the layout
def _snake(key: str) -> str:
    return re.sub(r"([A-Z])", lambda m: "_" + m.group(1).lower(), key)


def check_against_sdk(where: str, settings: dict, *models) -> None:
    """Every key of ``settings`` is a field of one of foxglove-sdk's layout ``models`` (its camelCase JSON
    name), and a value of a field typed as a set of choices (Literal) is one of them."""
    import typing

    hints = {}
    for model in models:
        for name, hint in typing.get_type_hints(model).items():
            hints.setdefault(name, []).append(hint)
    for key, value in settings.items():
        assert _snake(key) in hints, f"{where}: {key!r} is not a setting of {[m.__name__ for m in models]}"
        choices = [a for hint in hints[_snake(key)] for part in (typing.get_args(hint) or (hint,))
                   if typing.get_origin(part) is typing.Literal for a in typing.get_args(part)]
        if choices:
            assert value in choices, f"{where}.{key} = {value!r}: expected one of {choices}"


def test_layout_is_a_foxglove_layout_of_the_graph():
    import foxglove.layouts as fl

    layout = json.loads(LAYOUT.read_text())
    assert {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"} <= set(layout)
    cfg = layout["configById"]

    def leaves(node):  # the layout tree: a panel id, or {first, second, direction, splitPercentage}
        if isinstance(node, str):
            return [node]
        assert node["direction"] in ("row", "column") and 0 < node.get("splitPercentage", 50) < 100
        return leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(cfg)  # every panel placed, none missing
    models = {"3D": fl.ThreeDeeConfig, "Plot": fl.PlotConfig, "RawMessages": fl.RawMessagesConfig}
    topic_models = [m for m in vars(fl).values() if isinstance(m, type) and m.__name__.startswith("BaseRenderer")
                    and m.__name__.endswith("TopicSettings")]
    kinds = {}
    for pid, panel in cfg.items():
        kind = pid.split("!")[0]
        kinds.setdefault(kind, []).append(panel)
        assert kind in models, f"{pid}: panel type {kind} not checked here"
        check_against_sdk(pid, panel, models[kind])
        for topic, settings in panel.get("topics", {}).items():
            check_against_sdk(f"{pid}.topics.{topic}", settings, *topic_models)
        for i, series in enumerate(panel.get("paths", [])):
            check_against_sdk(f"{pid}.paths[{i}]", series, fl.PlotSeries)
        for name, settings in panel.get("layers", {}).items():
            check_against_sdk(f"{pid}.layers.{name}", settings, fl.BaseRendererGridLayerSettings)
        if "cameraState" in panel:
            check_against_sdk(f"{pid}.cameraState", panel["cameraState"], fl.ThreeDeeCameraState)
        if "publish" in panel:
            check_against_sdk(f"{pid}.publish", panel["publish"], fl.ThreeDeePublishSettings)
    (three_d,) = kinds["3D"]
    assert three_d["followTf"] == "world"
    # "Publish pose" sends a PoseStamped in the followed frame, world, on the goal (what the bridge takes)
    assert three_d["publish"] == {"type": "pose", "poseTopic": "/goal_pose"}
    assert {"/markers", "/obstacles", "/path", "/tf", "/scan"} <= set(three_d["topics"])
    plotted = {p["value"] for panel in kinds["Plot"] for p in panel["paths"]}
    # README "Topics": /cpg/state data[0] is t, then λ, κ; /joint_states position; /odom twist
    assert {"/cpg/state.data[1]", "/cpg/state.data[2]"} <= plotted
    assert any(v.startswith("/joint_states.position[") for v in plotted)
    assert any(v.startswith("/odom.twist.twist.linear.x") for v in plotted)
    assert "/scan.ranges[:]" in plotted  # the latest scan, range per beam


# ---------------------------------------------------------------------------------- flags
def test_foxglove_flags(capsys):
    from robofish_ros.apps.run_stack import parse

    assert parse([]).foxglove is None
    a = parse(["--foxglove"])
    assert (a.foxglove, a.foxglove_host) == (8765, "127.0.0.1")  # foxglove_bridge's port, this machine only
    assert parse(["--foxglove", "0", "--foxglove-host", "0.0.0.0"]).foxglove == 0
    for bad, says in ((["--foxglove", "70000"], "TCP port 0..65535, got '70000'"),
                      (["--foxglove-host", "0.0.0.0"], "--foxglove-host needs --foxglove")):
        with pytest.raises(SystemExit) as e:
            parse(bad)
        assert e.value.code == 2 and says in capsys.readouterr().err


# ---------------------------------------------------------------------------------- client publish
async def _advertise(ws, channels):
    await ws.send(json.dumps({"op": "advertise", "channels": channels}))


async def _client_message(ws, channel_id: int, payload: bytes):
    await ws.send(b"\x01" + struct.pack("<I", channel_id) + payload)


def _goal_cdr(x: float, y: float, frame: str = "world") -> bytes:
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import serialize_message

    g = PoseStamped()
    g.header.frame_id = frame
    g.pose.position.x, g.pose.position.y = x, y
    g.pose.orientation.w = 1.0
    return serialize_message(g)


def test_server_takes_client_messages_on_the_topics_it_offers_and_refuses_the_rest():
    """A client advertises a channel and sends CDR (opcode 1, its channel id, the payload): on an offered
    topic, with its type, each message reaches the owner byte for byte; any other channel is refused with a
    status message naming the topic and what may be published, and its messages go nowhere."""
    from robofish_ros.bag.foxglove_server import FoxgloveServer

    got = []
    goal = _goal_cdr(1.0, -2.5)

    async def scenario(server):
        async with connect(server.url) as ws:
            client = Client(ws)
            await client.pump(lambda f: client.server_info, 5)
            assert "clientPublish" in client.server_info["capabilities"]
            await _advertise(ws, [{"id": 1, "topic": "/fish1/goal_pose", "encoding": "cdr",
                                   "schemaName": "geometry_msgs/msg/PoseStamped"},
                                  {"id": 2, "topic": "/cmd_vel", "encoding": "cdr", "schemaName": "geometry_msgs/msg/Twist"},
                                  {"id": 3, "topic": "/fish1/goal_pose", "encoding": "json",
                                   "schemaName": "geometry_msgs/msg/PoseStamped"},
                                  {"id": 4, "topic": "/fish1/goal_pose", "encoding": "cdr",
                                   "schemaName": "geometry_msgs/msg/PointStamped"}])
            statuses = []
            await client.pump(lambda f: isinstance(f, dict) and f.get("op") == "status"
                              and (statuses.append(f) or len(statuses) == 3), 5)
            for cid in (1, 2, 3, 4):
                await _client_message(ws, cid, goal)
            await asyncio.sleep(0.5)
            return [s["message"] for s in statuses]

    with FoxgloveServer(port=0, publishable={"/fish1/goal_pose": "geometry_msgs/msg/PoseStamped"},
                        on_client_message=lambda t, d: got.append((t, d))) as server:
        messages = asyncio.run(scenario(server))
    assert got == [("/fish1/goal_pose", goal)]
    allowed = "clients may publish: /fish1/goal_pose (geometry_msgs/msg/PoseStamped)"
    assert f"client channel 2 on '/cmd_vel' refused: not a topic clients may publish; {allowed}" in messages
    assert f"client channel 3 on '/fish1/goal_pose' refused: encoding 'json' (cdr only); {allowed}" in messages
    assert (f"client channel 4 on '/fish1/goal_pose' refused: type 'geometry_msgs/msg/PointStamped' (it takes "
            f"geometry_msgs/msg/PoseStamped); {allowed}") in messages
    with FoxgloveServer(port=0) as server:  # no publishable topics: the capability is not offered

        async def info():
            async with connect(server.url) as ws:
                client = Client(ws)
                return await client.pump(lambda f: client.server_info, 5)

        assert "clientPublish" not in asyncio.run(info())["capabilities"]


@pytest.mark.timeout(90)
def test_a_goal_sent_before_the_graph_reads_it_is_held_until_it_does(tmp_path):
    """A viewer connects as soon as the bridge listens, so a goal can come while no episode_manager reads
    goal_pose yet (a stack still coming up: seen in a loaded CI run, the fish never turned). The bridge
    holds it and sends it once the manager's reader is there and matched; a volatile writer's message
    sent at once would reach no one. Another topic a client may publish on is not held behind it; a goal
    sent after that goes at once."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    sys.path.insert(0, str(ROOT / "test"))
    from test_graph import graph_env

    env = graph_env()
    log = tmp_path / "bridge.log"
    with open(log, "w") as f:
        bridge = subprocess.Popen([sys.executable, "-m", "robofish_ros.nodes.foxglove_bridge", "--ros-args",
                                   "-p", "port:=0", "-p", "nice:=0",
                                   "-p", "client_publish:=[/goal_pose, '/note:std_msgs/msg/String']"],
                                  env=env, stdout=f, stderr=subprocess.STDOUT)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[], domain_id=int(env["ROS_DOMAIN_ID"]),
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    ex = SingleThreadedExecutor(context=ctx)
    got, notes = [], []
    reader = rclpy.create_node("note_reader", context=ctx)
    note_sub = reader.create_subscription(String, "/note", lambda m: notes.append(m.data), 10)
    ex.add_node(reader)

    async def spin_until(cond, timeout, what):
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise AssertionError(f"{what}: not within {timeout} s")
            ex.spin_once(timeout_sec=0.02)
            await asyncio.sleep(0.02)

    async def scenario(url):
        async with connect(url) as ws:
            await _advertise(ws, [{"id": 7, "topic": "/goal_pose", "encoding": "cdr",
                                   "schemaName": "geometry_msgs/msg/PoseStamped"},
                                  {"id": 8, "topic": "/note", "encoding": "cdr", "schemaName": "std_msgs/msg/String"}])
            # the bridge makes a channel's writer as the client advertises it; a message on a topic it does not
            # hold goes as it comes, so this one waits for the match (DDS discovery can take seconds here)
            await spin_until(lambda: note_sub.get_publisher_count() >= 1, 15, "the bridge's /note writer")
            t_ready = time.monotonic() + 0.5  # the writer's side of the match too
            await spin_until(lambda: time.monotonic() >= t_ready, 5, "half a second")
            await _client_message(ws, 7, _goal_cdr(1.0, -2.5))
            await _until(lambda: "held until the graph's episode_manager reads it" in log.read_text(), 10, "the hold")
            await _client_message(ws, 8, serialize_message(String(data="beside the goal")))
            await spin_until(lambda: notes, 10, "the other topic's message while the goal is held")
            await asyncio.sleep(1.0)  # still held: no manager yet
            assert not got
            manager = rclpy.create_node("episode_manager", context=ctx)  # its reader as the graph's: default QoS
            manager.create_subscription(PoseStamped, "/goal_pose", lambda m: got.append(m.pose.position.x), 10)
            ex.add_node(manager)
            await spin_until(lambda: got, 15, "the held goal at the manager")
            await _client_message(ws, 7, _goal_cdr(2.0, 0.5))
            await spin_until(lambda: len(got) == 2, 10, "the next goal")

    try:
        asyncio.run(scenario(_served_url(log, bridge, 30)))
        bridge.send_signal(signal.SIGINT)
        assert bridge.wait(timeout=20) == 0, log.read_text()[-2000:]
    finally:
        if bridge.poll() is None:
            bridge.kill()
            bridge.wait()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)
    assert got == [1.0, 2.0] and notes == ["beside the goal"]
    assert "with no episode_manager reading it" not in log.read_text()


@pytest.mark.timeout(180)
def test_a_goal_published_from_foxglove_steers_the_fish(tmp_path):
    """run_stack.py --idle --foxglove: the 3D panel's "Publish pose" (a PoseStamped in world, CDR, on
    /goal_pose) steers the fish; a message that is not a PoseStamped is refused with a status; a goal in
    another frame is refused by the graph's readers."""
    sys.path.insert(0, str(ROOT / "test"))
    from test_goals import _closest_in_bag
    from test_graph import graph_env
    from test_interop import stop

    env = graph_env()
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--idle", "--foxglove", "0",
                             "--real-time-factor", "4", "--out", str(out)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))

    async def scenario(url):
        async with connect(url) as ws:
            client = Client(ws)
            await client.pump(lambda f: "/odom" in client.channels, 60)
            await _advertise(ws, [{"id": 7, "topic": "/goal_pose", "encoding": "cdr",
                                   "schemaName": "geometry_msgs/msg/PoseStamped"}])
            await asyncio.sleep(0.3)
            await _client_message(ws, 7, b"\x00\x01\x00\x00garbage")  # not a PoseStamped
            status = await client.pump(lambda f: isinstance(f, dict) and f.get("op") == "status" and f, 10)
            await _client_message(ws, 7, _goal_cdr(1.0, -2.5))
            await asyncio.sleep(8.0)  # 32 s simulated: the goal is 2.7 m away
            return status["message"]

    try:
        refused = asyncio.run(scenario(_served_url(out / "logs" / "foxglove_bridge.log", proc, 90)))
    finally:
        stop(proc)
    assert refused.startswith("message on '/goal_pose' refused: not a geometry_msgs/msg/PoseStamped in CDR"), refused
    assert _closest_in_bag(out / "bag", (1.0, -2.5)) <= 0.3
    log = (out / "logs" / "foxglove_bridge.log").read_text()
    assert "clients may publish on /goal_pose" in log and "a client publishes on /goal_pose" in log
