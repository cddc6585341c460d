"""A Foxglove WebSocket client in a thread: the viewer that ``robofish bench graph --foxglove``
connects while it measures (needs ``websockets``). It subscribes to every channel as it is advertised
(``all``: the worst case), or to the topics the shipped layout's panels show (``layout``: what a
person watching with config/foxglove_layout.json costs)."""

from __future__ import annotations

import asyncio
import json
import re
import struct
import sys
import threading
import time
from pathlib import Path

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]  # foxglove-sdk's name, and the protocol's older one
CLIENT_KINDS = ("layout", "all")
LAYOUT_NAME = "foxglove_layout.json"


def layout_file() -> Path:
    """config/foxglove_layout.json of the source tree, else of the installed share folder."""
    candidates = [Path(__file__).resolve().parents[2] / "config" / LAYOUT_NAME,
                  Path(sys.prefix) / "share" / "robofish_ros" / "config" / LAYOUT_NAME]
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f"no {LAYOUT_NAME}; looked in {', '.join(map(str, candidates))}")


def layout_topics(path: Path | None = None) -> set[str]:
    """The topics a Foxglove layout's panels subscribe to: a 3D panel's visible topics, every plot
    path's topic (``/odom.twist.twist.linear.x`` -> ``/odom``), a raw-messages panel's topic path."""
    path = Path(path) if path is not None else layout_file()
    try:
        panels = json.loads(path.read_text())["configById"]
    except (OSError, ValueError, KeyError) as e:
        raise ValueError(f"{path}: not a Foxglove layout ({type(e).__name__}: {e})") from None
    topics = set()
    for panel in panels.values():
        topics |= {t for t, settings in panel.get("topics", {}).items() if settings.get("visible", True)}
        topics |= {series["value"].split(".")[0] for series in panel.get("paths", [])}
        if panel.get("topicPath"):
            topics.add(panel["topicPath"].split(".")[0])
    return topics


def served_url(log: Path, timeout: float, alive=lambda: True) -> str:
    """The ``ws://HOST:PORT`` the bridge node logs once it listens (port 0 picks a free one)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and alive():
        m = re.search(r"serving on (ws://\S+:\d+)", log.read_text() if log.exists() else "")
        if m:
            return m.group(1)
        time.sleep(0.1)
    raise RuntimeError(f"the Foxglove bridge did not report its address in {log} within {timeout:.0f} s")


class Viewer:
    """Connects to the server the bridge names in ``log`` (as soon as it does) and subscribes to every
    channel (``topics`` None) or to the channels of ``topics``; counts what arrives (messages, bytes,
    per topic)."""

    def __init__(self, log: Path, topics: set[str] | None = None, timeout: float = 60.0):
        self.log = Path(log)
        self.topics = None if topics is None else set(topics)
        self.timeout = timeout
        self.url = ""
        self.messages = 0
        self.bytes = 0
        self.per_topic: dict[str, int] = {}
        self.subscribed_at: dict[str, float] = {}  # topic -> time.monotonic() of its subscribe
        self.refused: dict[int, int] = {}  # channel id -> subscribes the server refused as unknown
        self.error: BaseException | None = None
        self.closed_by_server = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="foxglove-client", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            self.url = served_url(self.log, self.timeout, alive=lambda: not self._stop.is_set())
            asyncio.run(self._client())
        except BaseException as e:  # noqa: BLE001 - reported by close()
            self.error = e

    async def _client(self) -> None:
        import websockets

        async with websockets.connect(self.url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=10) as ws:
            topics: dict[int, str] = {}
            while not self._stop.is_set():
                try:
                    raw = await asyncio.wait_for(ws.recv(), 0.2)
                except asyncio.TimeoutError:
                    continue
                except websockets.ConnectionClosed:  # the bridge stopped (the run ended)
                    self.closed_by_server = True
                    return
                if isinstance(raw, str):
                    frame = json.loads(raw)
                    refused = re.match(r"Unknown channel ID: (\d+)$", str(frame.get("message", "")))
                    if (frame.get("op") == "status" and refused and int(refused.group(1)) in topics
                            and self.refused.setdefault(int(refused.group(1)), 0) < 5):
                        # foxglove-sdk (0.30) can refuse a subscribe to a channel it has just advertised,
                        # when the answer comes before the server filed the channel: ask again (5 times)
                        await asyncio.sleep(0.05)
                        channel = int(refused.group(1))
                        self.refused[channel] += 1
                        await ws.send(json.dumps({"op": "subscribe",
                                                  "subscriptions": [{"id": channel, "channelId": channel}]}))
                    elif frame.get("op") == "advertise":
                        subs = []
                        for c in frame["channels"]:
                            if self.topics is not None and c["topic"] not in self.topics:
                                continue
                            topics[c["id"]] = c["topic"]
                            subs.append({"id": c["id"], "channelId": c["id"]})
                            self.subscribed_at[c["topic"]] = time.monotonic()
                        if subs:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif raw[:1] == b"\x01":
                    (sub,) = struct.unpack_from("<I", raw, 1)
                    topic = topics.get(sub, "?")
                    self.per_topic[topic] = self.per_topic.get(topic, 0) + 1
                    self.messages += 1
                    self.bytes += len(raw)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        if self.error is not None:
            raise RuntimeError(f"Foxglove client of {self.url or self.log}: {type(self.error).__name__}: {self.error}")
