"""Open and check rosbag2 bag folders (MCAP or sqlite3), no rclpy.

``check_bag`` raises one ``BagError`` naming the path and the fault (empty folder, foreign files,
truncated or unfinalised storage, stale metadata) and otherwise returns a ``BagInfo``;
``open_bag`` checks and then reads through rosbags' AnyReader.
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from .metadata import (
    EXTENSIONS,
    METADATA_FILE,
    STORAGES,
    BagError,
    Topic,
    qos_profiles,
    read_metadata,
    topics_from_metadata,
    typestore,
)

MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
RECOVER_HINT = "recover it with `python -m robofish_ros.bag recover {folder}`"


@dataclass
class BagInfo:
    path: Path
    storage: str
    files: list[str]
    topics: dict[str, Topic] = field(default_factory=dict)
    message_count: int = 0
    start_ns: int = 0
    end_ns: int = 0

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9 if self.message_count else 0.0

    @property
    def counts(self) -> dict[str, int]:
        return {name: t.count for name, t in self.topics.items()}

    def __str__(self):
        head = (f"{self.path}: {self.storage}, {self.message_count} messages, {self.duration_s:.3f} s, "
                f"{len(self.topics)} topics")
        lines = [head]
        lines += [f"  {t.name}  {t.type}  {t.count}" for t in self.topics.values()]
        return "\n".join(lines)


# ---- storage-file inspection (shared with recover) ---------------------------------------------

def mcap_state(path: Path) -> str:
    """'complete' (footer present), 'truncated' (MCAP start, no footer), 'empty' or 'foreign'."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            if size == 0:
                return "empty"
            head = f.read(8)
            if not MCAP_MAGIC.startswith(head):
                return "foreign"
            if size < 8 + 37:
                return "truncated"
            f.seek(-37, 2)
            tail = f.read(37)
    except OSError as e:
        raise BagError(f"{path}: cannot read ({e.strerror})") from None
    ok = tail[-8:] == MCAP_MAGIC and tail[:9] == b"\x02" + struct.pack("<Q", 20)
    return "complete" if ok else "truncated"


def mcap_topics(path: Path) -> tuple[list[Topic], int, int]:
    """Topics with counts and (start, end) log times from a complete MCAP's summary (scanning if it has none)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            counts: dict[int, int] = {}
            start, end = 2**63 - 1, 0
            for _, channel, message in reader.iter_messages():
                counts[channel.id] = counts.get(channel.id, 0) + 1
                start, end = min(start, message.log_time), max(end, message.log_time)
            summary = reader.get_summary() or summary
            channels, schemas = (summary.channels, summary.schemas) if summary else ({}, {})
        else:
            counts = dict(summary.statistics.channel_message_counts)
            start, end = summary.statistics.message_start_time, summary.statistics.message_end_time
            channels, schemas = summary.channels, summary.schemas
    topics = []
    for cid, ch in sorted(channels.items()):
        schema = schemas.get(ch.schema_id)
        topics.append(Topic(name=ch.topic, type=schema.name if schema else "",
                            offered_qos_profiles=qos_profiles(ch.metadata.get("offered_qos_profiles", "")),
                            serialization_format=ch.message_encoding,
                            type_description_hash=ch.metadata.get("topic_type_hash", ""),
                            msgdef=schema.data.decode() if schema else "", count=counts.get(cid, 0), id=cid))
    return topics, (start if topics and sum(counts.values()) else 0), end


def sqlite_leftovers(path: Path) -> list[Path]:
    """The -wal / -journal files a killed sqlite writer leaves beside the database."""
    return [p for p in (path.with_name(path.name + "-wal"), path.with_name(path.name + "-journal"))
            if p.exists() and p.stat().st_size > 0]


def sqlite_topics(db: sqlite3.Connection, path: Path) -> tuple[list[Topic], int, int]:
    try:
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not {"topics", "messages"} <= tables:
            raise BagError(f"{path}: an SQLite database without rosbag2's topics/messages tables")
        cols = [r[1] for r in db.execute("PRAGMA table_info(topics)")]
        has_hash = "type_description_hash" in cols
        defs = {}
        if "message_definitions" in tables:
            defs = dict(db.execute("SELECT topic_type, encoded_message_definition FROM message_definitions"))
        rows = db.execute(
            "SELECT topics.id, name, type, serialization_format, offered_qos_profiles, "
            + ("type_description_hash, " if has_hash else "'', ")
            + "count(messages.id) FROM topics LEFT JOIN messages ON topics.id = messages.topic_id "
              "GROUP BY topics.id ORDER BY topics.id").fetchall()
        start, end = db.execute("SELECT MIN(timestamp), MAX(timestamp) FROM messages").fetchone()
    except sqlite3.DatabaseError as e:
        raise BagError(f"{path}: unreadable SQLite database ({e})") from None
    topics = [Topic(name=n, type=ty, offered_qos_profiles=qos_profiles(q), serialization_format=sf,
                    type_description_hash=h, msgdef=defs.get(ty, ""), count=c, id=i)
              for i, n, ty, sf, q, h, c in rows]
    return topics, start or 0, end or 0


def _sqlite_ro(path: Path) -> sqlite3.Connection:
    return sqlite3.connect(f"file:{path}?mode=ro&immutable=1", uri=True)


# ---- check -------------------------------------------------------------------------------------

def _describe(entries: Iterable[Path]) -> str:
    names = sorted(e.name + ("/" if e.is_dir() else "") for e in entries)
    return ", ".join(names[:6]) + (f" and {len(names) - 6} more" if len(names) > 6 else "")


def check_bag(folder) -> BagInfo:
    """Validate a bag folder; a ``BagError`` names the path and what is wrong."""
    p = Path(folder)
    hint = RECOVER_HINT.format(folder=p)
    if not p.exists():
        raise BagError(f"{p}: no such bag folder")
    if not p.is_dir():
        if p.suffix in EXTENSIONS.values() and (p.parent / METADATA_FILE).exists():
            raise BagError(f"{p}: is the data file of a bag; pass its folder {p.parent}")
        raise BagError(f"{p}: is a file, not a rosbag2 bag folder")
    entries = list(p.iterdir())
    if not entries:
        raise BagError(f"{p}: empty folder, not a rosbag2 bag (no {METADATA_FILE}, no .mcap/.db3 file)")
    if not (p / METADATA_FILE).exists():
        data = [e for e in entries if e.suffix in EXTENSIONS.values()]
        if data:
            raise BagError(f"{p}: no {METADATA_FILE} beside {_describe(data)} (writer killed before "
                           f"writing it?); {hint}")
        raise BagError(f"{p}: not a rosbag2 bag: no {METADATA_FILE} and no .mcap/.db3 file "
                       f"(holds {_describe(entries)})")
    info = read_metadata(p)
    storage = info["storage_identifier"]
    if storage not in STORAGES:
        raise BagError(f"{p / METADATA_FILE}: storage {storage!r} not supported (expected mcap or sqlite3)")
    if int(info["version"]) > 9:
        raise BagError(f"{p / METADATA_FILE}: rosbag2 metadata version {info['version']} is newer than "
                       "rosbags reads (9)")
    files = [Path(f).name for f in info["relative_file_paths"] or []]
    if not files:
        raise BagError(f"{p / METADATA_FILE}: lists no data file")
    out = BagInfo(path=p, storage=storage, files=files)
    start, end = 2**63 - 1, 0
    stored: dict[str, Topic] = {}
    for name in files:
        f = p / name
        if not f.exists():
            raise BagError(f"{p}: {METADATA_FILE} names {name}, which is missing")
        if storage == "mcap":
            state = mcap_state(f)
            if state == "foreign":
                raise BagError(f"{f}: not an MCAP file (bad magic)")
            if state == "empty":
                raise BagError(f"{f}: empty file (writer killed before its first chunk?); {hint}")
            if state == "truncated":
                raise BagError(f"{f}: truncated, no MCAP footer/summary (writer killed or file cut); {hint}")
            topics, s, e = mcap_topics(f)
        else:
            with open(f, "rb") as fh:
                if fh.read(16) != SQLITE_MAGIC:
                    raise BagError(f"{f}: not an SQLite database (bad magic)")
            if left := sqlite_leftovers(f):
                raise BagError(f"{f}: not finalised ({_describe(left)} beside it: writer killed?); {hint}")
            db = _sqlite_ro(f)
            try:
                topics, s, e = sqlite_topics(db, f)
            finally:
                db.close()
        for t in topics:
            if t.name in stored:
                stored[t.name].count += t.count
            else:
                stored[t.name] = t
        if any(t.count for t in topics):
            start, end = min(start, s), max(end, e)
    meta_topics = {t.name: t for t in topics_from_metadata(info)}
    n_meta, n_store = int(info["message_count"]), sum(t.count for t in stored.values())
    stale = [name for name, t in stored.items() if t.count != (meta_topics[name].count if name in meta_topics else 0)]
    if n_meta != n_store or stale:
        raise BagError(f"{p}: {METADATA_FILE} is stale: it says {n_meta} messages, the storage holds {n_store}"
                       + (f" (differs on {', '.join(stale[:4])})" if stale else "") + f"; {hint}")
    for name, t in meta_topics.items():  # topics known to metadata only (no message, no channel)
        stored.setdefault(name, t)
    out.topics = {name: stored[name] for name in list(meta_topics) + [n for n in stored if n not in meta_topics]}
    out.message_count = n_store
    out.start_ns, out.end_ns = (start, end) if n_store else (0, 0)
    return out


# ---- read --------------------------------------------------------------------------------------

class Bag:
    """A checked bag, read through rosbags' AnyReader (messages in log-time order)."""

    def __init__(self, folder):
        from rosbags.highlevel import AnyReader

        self.info = check_bag(folder)
        self.path = self.info.path
        self._reader = AnyReader([self.path], default_typestore=typestore())
        try:
            self._reader.open()
        except Exception as e:  # noqa: BLE001 - rosbags' errors differ by storage; one BagError for all
            raise BagError(f"{self.path}: rosbags cannot read it ({type(e).__name__}: {e})") from None

    @property
    def reader(self):
        return self._reader

    def _connections(self, topics):
        conns = self._reader.connections
        if topics is None:
            return conns
        if isinstance(topics, str):
            topics = [topics]
        topics = set(topics)
        return [c for c in conns if c.topic in topics]

    def raw_messages(self, topics=None, start: int | None = None, stop: int | None = None
                     ) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, CDR bytes) in log-time order, optionally for some topics only."""
        conns = self._connections(topics)
        if not conns:
            return
        for conn, t, raw in self._reader.messages(connections=conns, start=start, stop=stop):
            yield conn.topic, t, raw

    def messages(self, topics=None, start: int | None = None, stop: int | None = None) -> Iterator[tuple]:
        """(topic, log time ns, message) with the message deserialized by rosbags."""
        conns = self._connections(topics)
        if not conns:
            return
        for conn, t, raw in self._reader.messages(connections=conns, start=start, stop=stop):
            yield conn.topic, t, self._reader.deserialize(raw, conn.msgtype)

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def open_bag(folder) -> Bag:
    """Check and open a bag folder for reading (use as a context manager)."""
    return Bag(folder)
