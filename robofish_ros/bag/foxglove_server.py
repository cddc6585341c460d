"""A live view over the Foxglove WebSocket protocol: ROS 2 topics as foxglove_bridge serves them.

Each topic becomes one channel with message encoding ``cdr`` (the serialized message exactly as it
travels on DDS or lies in a bag) and a ``ros2msg`` schema named like the type (``nav_msgs/msg/Odometry``)
holding the message definition with its dependencies, the same text the bag writer stores as an MCAP
schema (``metadata.type_info``). The graph's bridge node (``robofish_ros.nodes.foxglove_bridge``) and
``ros2 bag play --foxglove`` both serve through this class, so it sits in the bag layer (no rclpy).

Bound to 127.0.0.1 unless another host is asked for: a viewer on this machine, nothing exposed.
Sending never waits for a client (foxglove-sdk queues per client and drops the oldest data when a
client falls behind), so a slow or stalled viewer cannot hold back whoever calls ``log``.
Latched topics (every publisher transient local: the goal, the obstacles) keep their newest message,
which is sent again when a client subscribes, as DDS would replay it to a late joiner.

Subscribing on demand (the graph's bridge): with ``on_subscription`` the owner hears of every client's
subscribe and unsubscribe (``on_subscription(topic, subscribed)``, called from foxglove-sdk's threads)
and decides itself when a latched message is sent again (``replay``): a reader created for the
first client gets the publishers' history from DDS, so only a client joining an existing reader
needs the copy kept here.

Client publish (foxglove_bridge's ``ClientPublish``, what the 3D panel's "Publish pose" tool uses):
with ``publishable`` (topic -> type) a client may advertise a channel on one of those topics, in
``cdr`` with that type's schema name, and send messages on it; each reaches ``on_client_message(topic,
data)`` (from foxglove-sdk's threads). Any other channel is refused with a status message to the
clients naming the topic and what is allowed, and its messages are dropped.
"""

from __future__ import annotations

import threading

from .metadata import BagError, normalize_type, type_info

DEFAULT_PORT = 8765  # foxglove_bridge's default
DEFAULT_HOST = "127.0.0.1"
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"
REPLAY_DELAY_S = 0.1  # a subscription is registered just after the listener hears of it


class LiveViewError(RuntimeError):
    """The server cannot start (port taken, unknown host) or a topic cannot be served; names which."""


class _Listener:
    """foxglove-sdk calls this from its own threads when a client subscribes or unsubscribes (also when
    it disconnects, or the channel is closed)."""

    def __init__(self, server: FoxgloveServer):
        self.server = server

    def on_subscribe(self, client, channel) -> None:
        if self.server.on_subscription is None:
            self.server._replay_later(channel.topic)
        elif not self.server.closed:
            self.server.on_subscription(channel.topic, True)

    def on_unsubscribe(self, client, channel) -> None:
        if self.server.on_subscription is not None and not self.server.closed:
            self.server.on_subscription(channel.topic, False)

    def on_client_advertise(self, client, channel) -> None:
        self.server._client_advertise(client.id, channel)

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        self.server._client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        self.server._client_data(client.id, client_channel_id, data)


class FoxgloveServer:
    """One Foxglove WebSocket server with its own foxglove-sdk context (several may run in one process)."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, name: str = "robofish_ros",
                 on_subscription=None, publishable: dict[str, str] | None = None, on_client_message=None,
                 on_client_advertise=None):
        """``on_subscription(topic, subscribed: bool)``: called from foxglove-sdk's threads on each
        client's subscribe (True) and unsubscribe (False); with it, latched messages are sent again only
        on ``replay``. Without it, a subscribing client gets the newest latched message by itself.
        ``publishable``: topic -> type a client may publish (client publish on; None: off), each message
        handed to ``on_client_message(topic, data)``; ``on_client_advertise(topic)`` on each channel taken
        (a writer made then has matched its readers by the first message, as foxglove_bridge's)."""
        import foxglove

        if not 0 <= int(port) <= 65535:
            raise LiveViewError(f"foxglove port {port}: expected 0..65535 (0 = any free port)")
        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._channels: dict[str, object] = {}
        self._types: dict[str, str] = {}
        self._latched: dict[str, bytes | None] = {}
        self._latched_time: dict[str, int] = {}
        self._lock = threading.Lock()
        self._timers: list[threading.Timer] = []
        self.host = host
        self.on_subscription = on_subscription
        self.publishable = {t: normalize_type(m) for t, m in (publishable or {}).items()}
        self.on_client_message = on_client_message
        self.on_client_advertise = on_client_advertise
        self._client_channels: dict[tuple[int, int], str | None] = {}  # (client, channel) -> topic; None: refused
        self.refused: list[str] = []  # the refusals sent to clients, in order
        self.closed = False
        from foxglove.websocket import Capability

        caps = [Capability.ClientPublish] if publishable is not None else []
        try:
            self._server = foxglove.start_server(name=name, host=host, port=int(port), context=self._context,
                                                 server_listener=_Listener(self), capabilities=caps,
                                                 supported_encodings=[MESSAGE_ENCODING])
        except RuntimeError as e:  # FoxgloveError: bind failed, host unknown
            raise LiveViewError(f"foxglove server on {host}:{port}: {e}") from None
        self.port = int(self._server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    # -- channels -------------------------------------------------------------------------------

    def advertise(self, topic: str, msgtype: str, *, msgdef: str | None = None, latched: bool = False) -> None:
        """Serve ``topic`` (once; the same topic and type again is a no-op). ``msgdef``: the ros2msg text
        when known (a bag's own); else the bag writer's from rosbags' Jazzy type store (LiveViewError
        when the type is not there)."""
        msgtype = normalize_type(msgtype)
        if topic in self._channels:
            if self._types[topic] != msgtype:
                raise LiveViewError(f"{topic}: already served as {self._types[topic]}, not {msgtype}")
            return
        if msgdef is None:
            try:
                msgdef, _ = type_info(msgtype)
            except BagError as e:
                raise LiveViewError(f"{topic}: {e}") from None
        schema = self._foxglove.Schema(name=msgtype, encoding=SCHEMA_ENCODING, data=msgdef.encode())
        self._channels[topic] = self._foxglove.Channel(topic, schema=schema, message_encoding=MESSAGE_ENCODING,
                                                       context=self._context)
        self._types[topic] = msgtype
        if latched:
            self._latched[topic] = None

    def has(self, topic: str) -> bool:
        return topic in self._channels

    @property
    def topics(self) -> dict[str, str]:
        """topic -> type of every channel served."""
        return dict(self._types)

    # -- messages -------------------------------------------------------------------------------

    def log(self, topic: str, data, log_time_ns: int) -> None:
        """Send one serialized (CDR) message received or recorded at ``log_time_ns`` to every subscribed
        client. A topic that was not advertised (its type refused) is not served: ignored."""
        channel = self._channels.get(topic)
        if channel is None:
            return
        data = bytes(data)
        if topic in self._latched:
            with self._lock:
                self._latched[topic] = data
                self._latched_time[topic] = int(log_time_ns)
        channel.log(data, log_time=int(log_time_ns))

    def replay(self, topic: str) -> None:
        """Send ``topic``'s newest latched message again (with its time) to its subscribed clients, a
        moment later (a client's subscription is registered just after ``on_subscription`` hears of
        it); a topic that is not latched, or has no message yet, sends nothing."""
        self._replay_later(topic)

    def forget(self, topic: str) -> None:
        """Drop ``topic``'s newest latched message (its source is gone: a new one will bring its own)."""
        with self._lock:
            if topic in self._latched:
                self._latched[topic] = None

    def _replay_later(self, topic: str) -> None:
        if topic not in self._latched or self.closed:
            return
        timer = threading.Timer(REPLAY_DELAY_S, self._replay, args=(topic,))
        timer.daemon = True
        self._timers = [t for t in self._timers if t.is_alive()] + [timer]
        timer.start()

    def _replay(self, topic: str) -> None:
        with self._lock:
            data, t = self._latched.get(topic), self._latched_time.get(topic, 0)
        if data is not None and not self.closed:
            self._channels[topic].log(data, log_time=t)

    # -- client publish -------------------------------------------------------------------------

    def _client_advertise(self, client_id: int, channel) -> None:
        """A client's channel: taken if its topic, encoding and schema are ones it may publish, else refused
        with a status message (its messages are then dropped)."""
        want = self.publishable.get(channel.topic)
        schema = normalize_type(channel.schema_name) if channel.schema_name else ""
        if want is not None and channel.encoding == MESSAGE_ENCODING and schema == want:
            self._client_channels[(client_id, channel.id)] = channel.topic
            if self.on_client_advertise is not None and not self.closed:
                self.on_client_advertise(channel.topic)
            return
        self._client_channels[(client_id, channel.id)] = None
        allowed = ", ".join(f"{t} ({m})" for t, m in sorted(self.publishable.items())) or "none"
        why = (f"encoding {channel.encoding!r} (cdr only)" if want is not None and channel.encoding != MESSAGE_ENCODING
               else f"type {channel.schema_name!r} (it takes {want})" if want is not None
               else "not a topic clients may publish")
        self._status(f"client channel {channel.id} on {channel.topic!r} refused: {why}; clients may publish: "
                     f"{allowed}")

    def _client_data(self, client_id: int, channel_id: int, data: bytes) -> None:
        topic = self._client_channels.get((client_id, channel_id))
        if topic is not None and self.on_client_message is not None and not self.closed:
            self.on_client_message(topic, bytes(data))

    def _status(self, text: str, warning: bool = True) -> None:
        from foxglove.websocket import StatusLevel

        self.refused.append(text)
        if not self.closed:
            self._server.publish_status(text, StatusLevel.Warning if warning else StatusLevel.Info)

    def refuse_message(self, topic: str, text: str) -> None:
        """A client's message the owner could not use (it does not decode): say so to the clients."""
        self._status(f"message on {topic!r} refused: {text}")

    # -- close ----------------------------------------------------------------------------------

    def close(self) -> None:
        """Stop serving (clients see the connection close). Idempotent."""
        if self.closed:
            return
        self.closed = True
        for timer in self._timers:
            timer.cancel()
        for channel in self._channels.values():
            channel.close()
        self._server.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def serve_topics(topics, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, warn=print) -> FoxgloveServer:
    """A server for a fixed set of topics (a bag's): ``topics`` are (name, type, ros2msg text or None,
    latched) tuples; a topic whose definition is unknown is ``warn``-ed about and not served."""
    server = FoxgloveServer(host=host, port=port, name="robofish_ros ros2 bag play")
    for name, msgtype, msgdef, is_latched in topics:
        try:
            server.advertise(name, msgtype, msgdef=msgdef or None, latched=is_latched)
        except LiveViewError as e:
            warn(f"{e}; not served over Foxglove")
    return server
