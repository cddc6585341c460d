"""Open and check rosbag2 bag folders (MCAP or sqlite3), no rclpy.

``check_bag`` raises one ``BagError`` naming the path and the fault (empty folder, foreign files,
truncated or unfinalised storage, stale metadata) and otherwise returns a ``BagInfo``;
``open_bag`` checks and then reads the storage files themselves: MCAP with the ``mcap`` library,
sqlite3 with ``sqlite3``. That is the one reading path of the project (bag-eval, ``ros2 bag play``,
recovery's checks, the tests): rosbags' AnyReader yields nothing for some bags rosbag2 itself
wrote (its Foxy-era ``talker`` test bags, metadata version 4), so it is used only to decode CDR.
"""

from __future__ import annotations

import heapq
import os
import bisect
import sqlite3
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple


from .metadata import (
    EXTENSIONS,
    METADATA_FILE,
    STORAGES,
    BagError,
    Topic,
    normalize_type,
    qos_profiles,
    read_metadata,
    topics_from_metadata,
    typestore,
)

MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
RECOVER_HINT = "recover it with `python -m robofish_ros.bag recover {folder}`"
NEWEST_VERSION = 9  # the newest rosbag2 metadata version this reader knows (rosbag2 Jazzy writes 9)


@dataclass
class BagInfo:
    path: Path
    storage: str
    files: list[str]
    topics: dict[str, Topic] = field(default_factory=dict)
    message_count: int = 0
    start_ns: int = 0
    end_ns: int = 0
    version: int = 0  # metadata.yaml's version; 0 for a bare storage file without metadata.yaml
    ros_distro: str = ""
    #: storage files found damaged by the check (sqlite3: a database whose messages cannot all be read),
    #: by name, with why; their intact messages are read, their counts are those that can be
    damaged: dict[str, str] = field(default_factory=dict)

    @property
    def bag_size(self) -> int:
        """Bytes of the storage files (what ``ros2 bag info`` calls the bag size)."""
        folder = self.path if self.path.is_dir() else self.path.parent
        return sum((folder / f).stat().st_size for f in self.files if (folder / f).is_file())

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
        heads = db.execute(
            "SELECT id, name, type, serialization_format, offered_qos_profiles, "
            + ("type_description_hash " if has_hash else "'' ") + "FROM topics ORDER BY id").fetchall()
    except sqlite3.DatabaseError as e:
        raise BagError(f"{path}: unreadable SQLite database ({e})") from None
    # SQLite's own page check (every page read once, as MCAP's chunk CRCs are): a damaged page may still
    # answer a count through an index while the table's rows behind it are lost or garbled
    try:
        ((check, *_),) = db.execute("PRAGMA quick_check(1)").fetchall()
        damaged = None if check == "ok" else f"SQLite's quick_check: {str(check).splitlines()[-1][:120]}"
    except sqlite3.DatabaseError as e:
        damaged = f"SQLite: {e}"
    try:
        if damaged:
            raise sqlite3.DatabaseError(damaged)
        counts = dict(db.execute("SELECT topic_id, count(id) FROM messages GROUP BY topic_id").fetchall())
        start, end = db.execute("SELECT MIN(timestamp), MAX(timestamp) FROM messages").fetchone()
    except sqlite3.DatabaseError as e:  # the topics are known: what is intact of the messages can be read
        damaged = damaged or f"SQLite: {e}"
        rows, _ = sqlite_salvage(db, {i for i, *_ in heads})
        counts = {}
        for _, topic_id, _ in rows:
            counts[topic_id] = counts.get(topic_id, 0) + 1
        start, end = (min(r[2] for r in rows), max(r[2] for r in rows)) if rows else (0, 0)
    topics = [Topic(name=n, type=ty, offered_qos_profiles=qos_profiles(q), serialization_format=sf,
                    type_description_hash=h, msgdef=defs.get(ty, ""), count=counts.get(i, 0), id=i)
              for i, n, ty, sf, q, h in heads]
    return topics, start or 0, end or 0, damaged


SALVAGE_ROWS = 16  # a failed range of message ids this small is read one id at a time


def sqlite_salvage(db: sqlite3.Connection, topic_ids: set, with_data: bool = False
                   ) -> tuple[list[tuple], list[tuple[int, int]]]:
    """What is intact of a damaged rosbag2 database's messages table: its readable rows (id, topic_id,
    timestamp[, data]) in id order, and the id ranges that cannot be read (a row naming no topic counts
    as unreadable). A range query that fails is halved until its ids can be read one by one: the ids
    come from the table's own b-tree, so the cost grows with the damage, not with the bag."""
    cols = "id, topic_id, timestamp" + (", data" if with_data else "")
    exact = True
    try:
        (hi,) = db.execute("SELECT MAX(id) FROM messages").fetchone()
        hi = int(hi or 0)
    except sqlite3.DatabaseError:  # the rightmost path is damaged: every id a page could hold
        (pages,) = db.execute("PRAGMA page_count").fetchone()
        (size,) = db.execute("PRAGMA page_size").fetchone()
        hi, exact = int(pages) * int(size) // 16, False
    rows: list[tuple] = []
    bad: list[tuple[int, int]] = []

    def lost(a, b):
        if b < 1:  # a zeroed cell reads as row 0, which rosbag2 never writes
            return
        if bad and bad[-1][1] == a - 1:
            bad[-1] = (bad[-1][0], b)
        else:
            bad.append((a, b))

    stack = [(1, hi)] if hi >= 1 else []
    while stack:
        lo, up = stack.pop()
        try:
            got = db.execute(f"SELECT {cols} FROM messages WHERE id BETWEEN ? AND ? ORDER BY id", (lo, up)).fetchall()
        except sqlite3.DatabaseError:
            if up - lo + 1 <= SALVAGE_ROWS:
                for i in range(lo, up + 1):
                    try:
                        one = db.execute(f"SELECT {cols} FROM messages WHERE id = ?", (i,)).fetchall()
                    except sqlite3.DatabaseError:
                        lost(i, i)
                        continue
                    rows.extend(one)
            else:
                mid = (lo + up) // 2
                stack += [(mid + 1, up), (lo, mid)]  # the lower half first: ids in order
            continue
        for r in got:
            if r[1] in topic_ids and isinstance(r[2], int):
                rows.append(r)
            else:  # a garbled row: no topic of the bag's, no time
                lost(r[0], r[0])
    rows.sort(key=lambda r: r[0])
    return rows, _lost_ranges(rows, bad, exact)


def _lost_ranges(rows: list[tuple], bad: list[tuple[int, int]], exact: bool) -> list[tuple]:
    """The unreadable id ranges, merged, with the ids missing between readable rows added (rosbag2 numbers
    its rows 1, 2, ... in the order written: an id missing between readable ones is lost); without an
    ``exact`` last id, one open-ended range past the last readable row."""
    bad = list(bad)
    prev = 0
    for r in rows:
        if r[0] > prev + 1:
            bad.append((prev + 1, r[0] - 1))
        prev = r[0]
    merged: list[tuple] = []
    for a, b in sorted(set(bad)):
        if merged and a <= merged[-1][1] + 1:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    if exact:
        return merged
    top = rows[-1][0] if rows else 0  # past the last readable id the table's end is unknown
    past = any(b > top for _, b in merged)
    return [(a, min(b, top)) for a, b in merged if a <= top] + ([(top + 1, None)] if past else [])


def _sqlite_ro(path: Path) -> sqlite3.Connection:
    return sqlite3.connect(f"file:{path}?mode=ro&immutable=1", uri=True)


# ---- check -------------------------------------------------------------------------------------

def _describe(entries: Iterable[Path]) -> str:
    names = sorted(e.name + ("/" if e.is_dir() else "") for e in entries)
    return ", ".join(names[:6]) + (f" and {len(names) - 6} more" if len(names) > 6 else "")


def _storage_file_topics(f: Path, storage: str, hint: str) -> tuple[list[Topic], int, int, str | None]:
    """Topics with counts and the time range of one storage file, and why it is damaged (None: it is
    not), or a BagError naming its fault."""
    if storage == "mcap":
        state = mcap_state(f)
        if state == "foreign":
            raise BagError(f"{f}: not an MCAP file (bad magic)")
        if state == "empty":
            raise BagError(f"{f}: empty file (writer killed before its first chunk?); {hint}")
        if state == "truncated":
            raise BagError(f"{f}: truncated, no MCAP footer/summary (writer killed or file cut); {hint}")
        try:
            return (*mcap_topics(f), None)
        except BagError:
            raise
        except Exception as e:  # noqa: BLE001 - the mcap library's errors differ by fault; one BagError
            raise BagError(f"{f}: unreadable MCAP ({type(e).__name__}: {e}); {hint}") from None
    with open(f, "rb") as fh:
        if fh.read(16) != SQLITE_MAGIC:
            raise BagError(f"{f}: not an SQLite database (bad magic)")
    if left := sqlite_leftovers(f):
        raise BagError(f"{f}: not finalised ({_describe(left)} beside it: writer killed?); {hint}")
    db = _sqlite_ro(f)
    try:
        return sqlite_topics(db, f)
    finally:
        db.close()


def _merge_topics(stored: dict[str, Topic], topics: list[Topic]) -> None:
    for t in topics:
        if t.name in stored:
            stored[t.name].count += t.count
        else:
            stored[t.name] = t


def _storage_distro(f: Path, storage: str) -> str:
    """The ROS distro a storage file names (MCAP ``rosbag2`` metadata record, sqlite ``schema``)."""
    try:
        if storage == "mcap":
            from mcap.reader import make_reader

            with open(f, "rb") as fh:
                for record in make_reader(fh).iter_metadata():
                    if record.name == "rosbag2" and record.metadata.get("ROS_DISTRO"):
                        return record.metadata["ROS_DISTRO"]
            return ""
        db = _sqlite_ro(f)
        try:
            row = db.execute("SELECT ros_distro FROM schema").fetchone()
        finally:
            db.close()
        return row[0] if row else ""
    except Exception:  # noqa: BLE001 - the distro is informative only; older storages lack it
        return ""


def bare_storage_file(path) -> Path | None:
    """The storage file of a bag given without metadata.yaml: a ``.mcap``/``.db3`` itself, or a
    folder without metadata.yaml that holds exactly one (a recording cut short); else None."""
    p = Path(path)
    if p.is_file() and p.suffix in EXTENSIONS.values():
        return p
    if p.is_dir() and not (p / METADATA_FILE).exists():
        files = sorted(e for e in p.iterdir() if e.is_file() and e.suffix in EXTENSIONS.values())
        if len(files) == 1:
            return files[0]
    return None


def check_storage_file(path) -> BagInfo:
    """A ``BagInfo`` from one storage file alone (no metadata.yaml: counts from the file itself)."""
    f = Path(path)
    storage = {suffix: name for name, suffix in EXTENSIONS.items()}.get(f.suffix)
    if storage is None or not f.is_file():
        raise BagError(f"{f}: not a .mcap or .db3 storage file")
    hint = RECOVER_HINT.format(folder=f.parent)
    topics, start, end, damaged = _storage_file_topics(f, storage, hint)
    stored: dict[str, Topic] = {}
    _merge_topics(stored, topics)
    out = BagInfo(path=f, storage=storage, files=[f.name], topics=stored,
                  ros_distro=_storage_distro(f, storage), damaged={f.name: damaged} if damaged else {})
    out.message_count = sum(t.count for t in stored.values())
    out.start_ns, out.end_ns = (start, end) if out.message_count else (0, 0)
    return out


def check_bag(folder, *, bare_ok: bool = False) -> BagInfo:
    """Validate a bag folder; a ``BagError`` names the path and what is wrong.

    Any rosbag2 bag: metadata versions 1 to 9, split into several files, MCAP or sqlite3. With
    ``bare_ok`` a single storage file (or a folder holding just one, without metadata.yaml) is
    accepted too, as ``ros2 bag`` accepts it; by default that is refused with a recovery hint.
    """
    p = Path(folder)
    if bare_ok and (bare := bare_storage_file(p)) is not None:
        return check_storage_file(bare)
    hint = RECOVER_HINT.format(folder=p)
    _check_folder(p, hint)
    info = read_metadata(p)
    storage, version = _check_metadata(p, info)
    files = [Path(f).name for f in info["relative_file_paths"] or []]
    if not files:
        raise BagError(f"{p / METADATA_FILE}: lists no data file")
    out = BagInfo(path=p, storage=storage, files=files, version=version,
                  ros_distro=str(info.get("ros_distro") or ""))
    start, end = 2**63 - 1, 0
    stored: dict[str, Topic] = {}
    for name in files:
        f = p / name
        if not f.exists():
            raise BagError(f"{p}: {METADATA_FILE} names {name}, which is missing")
        topics, s, e, damaged = _storage_file_topics(f, storage, hint)
        if damaged:
            out.damaged[name] = damaged
        _merge_topics(stored, topics)
        if any(t.count for t in topics):
            start, end = min(start, s), max(end, e)
    meta_topics = {t.name: t for t in topics_from_metadata(info)}
    n_meta, n_store = int(info["message_count"]), sum(t.count for t in stored.values())
    stale = [name for name, t in stored.items() if t.count != (meta_topics[name].count if name in meta_topics else 0)]
    # a damaged file holds fewer messages than the metadata says: the damage lost them, and the readers name it
    lost_to_damage = bool(out.damaged) and n_store <= n_meta and all(
        t.count <= (meta_topics[n].count if n in meta_topics else 0) for n, t in stored.items())
    if (n_meta != n_store or stale) and not lost_to_damage:
        raise BagError(f"{p}: {METADATA_FILE} is stale: it says {n_meta} messages, the storage holds {n_store}"
                       + (f" (differs on {', '.join(stale[:4])})" if stale else "") + f"; {hint}")
    for name, t in meta_topics.items():  # topics known to metadata only (no message, no channel)
        stored.setdefault(name, t)
    out.topics = {name: stored[name] for name in list(meta_topics) + [n for n in stored if n not in meta_topics]}
    out.message_count = n_store
    out.start_ns, out.end_ns = (start, end) if n_store else (0, 0)
    return out


def _check_folder(p: Path, hint: str) -> None:
    """Refuse what is not a bag folder: a missing path, a file, an empty folder, one without metadata."""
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


def _check_metadata(p: Path, info: dict) -> tuple[str, int]:
    """Refuse metadata this reader cannot follow; (storage, version)."""
    storage = info["storage_identifier"]
    if storage not in STORAGES:
        raise BagError(f"{p / METADATA_FILE}: storage {storage!r} not supported (expected mcap or sqlite3)")
    try:
        version = int(info["version"])
    except (TypeError, ValueError):
        raise BagError(f"{p / METADATA_FILE}: version {info['version']!r} is not an integer (1 to "
                       f"{NEWEST_VERSION})") from None
    if not 1 <= version <= NEWEST_VERSION:
        raise BagError(f"{p / METADATA_FILE}: rosbag2 metadata version {version} is outside the versions "
                       f"this reader knows (1 to {NEWEST_VERSION})")
    if info.get("compression_format") or info.get("compression_mode"):
        raise BagError(f"{p / METADATA_FILE}: compressed bag (compression_format "
                       f"{info.get('compression_format')!r}, mode {info.get('compression_mode')!r}) not "
                       "supported; decompress it first (rosbag2: `ros2 bag convert`)")
    return storage, version


# ---- read --------------------------------------------------------------------------------------

class Record(NamedTuple):
    """One stored message, as a player publishes it and a reader decodes it."""

    topic: str
    type: str  # pkg/msg/Type
    data: bytes  # the serialized message as stored (CDR for serialization format cdr)
    log_time: int  # ns, the storage's timestamp (rosbag2: reception time at the recorder)


_CHUNK, _MESSAGE = 0x06, 0x05  # MCAP opcodes


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise BagError(f"MCAP chunk compression {compression!r} not supported (zstd, lz4 or none)")


class ChunkDamage(ValueError):
    """One MCAP chunk that cannot be read as written (bad bytes, a bogus length, a failed CRC)."""


def _chunk_messages(f, index, wanted: dict[int, str] | None, start, stop, size: int) -> list[tuple]:
    """(log time, sequence in file, topic, data) of one chunk's messages that pass the filters; a chunk that is
    not as written raises ChunkDamage (every length is checked against what the file holds before anything is
    read or allocated, and the records against the chunk's CRC)."""
    at = index.chunk_start_offset
    if not 0 <= at <= size - 9:
        raise ChunkDamage(f"the chunk index names offset {at}, outside the file ({size} bytes)")
    f.seek(at)
    head = f.read(9)
    if len(head) < 9 or head[0] != _CHUNK:
        raise ChunkDamage(f"no chunk at offset {at} named by the chunk index")
    (length,) = struct.unpack_from("<Q", head, 1)
    if length > size - at - 9:
        raise ChunkDamage(f"chunk length {length} runs past the end of the file")
    body = f.read(length)
    try:
        pos = 8 + 8 + 8  # message start/end time, uncompressed size
        (crc,) = struct.unpack_from("<I", body, pos)
        (n,) = struct.unpack_from("<I", body, pos + 4)
        compression = body[pos + 8:pos + 8 + n].decode()
        pos += 8 + n
        (n,) = struct.unpack_from("<Q", body, pos)
        if n > len(body) - pos - 8 or index.uncompressed_size > max(256 * n, 16 << 20):
            raise ChunkDamage(f"chunk sizes {n} (compressed) / {index.uncompressed_size} (records) are not its own")
        records = _decompress(compression, body[pos + 8:pos + 8 + n], index.uncompressed_size)
    except ChunkDamage:
        raise
    except BagError:
        raise
    except Exception as e:  # zstd / lz4 / struct / unicode: the bytes are not what was written
        raise ChunkDamage(f"{type(e).__name__}: {e}") from None
    if crc and zlib.crc32(records) != crc:
        raise ChunkDamage("its records fail the chunk's CRC")
    out, pos, end = [], 0, len(records)
    base = index.chunk_start_offset << 24  # file order of equal log times: chunk, then place in it
    while pos + 9 <= end:
        opcode = records[pos]
        (length,) = struct.unpack_from("<Q", records, pos + 1)
        pos += 9
        if length > end - pos:
            raise ChunkDamage(f"a record of length {length} runs past the chunk's end")
        if opcode == _MESSAGE:
            channel, _, log_time = struct.unpack_from("<HIQ", records, pos)
            topic = wanted.get(channel) if wanted is not None else channel
            if topic is not None and (start is None or log_time >= start) and (stop is None or log_time < stop):
                out.append((log_time, base + pos, topic, records[pos + 22:pos + length]))
        pos += length
    return out


def _mcap_records(path: Path, topics: list[str] | None, start: int | None, stop: int | None,
                  damage: list | None = None) -> Iterator[tuple[str, bytes, int]]:
    """Messages in log-time order. With chunk indexes (rosbag2 and BagWriter write them) the chunks
    are read here, in start-time order, through one heap of tuples (the mcap library's own
    log-time ordering compares Python objects and was 5x slower); otherwise by the mcap library."""
    import heapq

    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or not summary.chunk_indexes:
            for _, channel, message in reader.iter_messages(topics=topics, start_time=start, end_time=stop,
                                                            log_time_order=True):
                yield channel.topic, message.data, message.log_time
            return
        names = {cid: ch.topic for cid, ch in summary.channels.items()}
        wanted = names if topics is None else {cid: t for cid, t in names.items() if t in set(topics)}
        chunks = sorted((c for c in summary.chunk_indexes
                         if (stop is None or c.message_start_time < stop)
                         and (start is None or c.message_end_time >= start)),
                        key=lambda c: (c.message_start_time, c.chunk_start_offset))
        pending: list[tuple] = []
        size = os.fstat(f.fileno()).st_size
        for index in chunks:
            # nothing in this or a later chunk is older than its start time: yield what is older
            while pending and pending[0][0] < index.message_start_time:
                log_time, _, topic, data = heapq.heappop(pending)
                yield topic, data, log_time
            try:
                items = _chunk_messages(f, index, wanted, start, stop, size)
            except ChunkDamage as e:
                where = {"file": str(path), "offset": int(index.chunk_start_offset),
                         "where": f"the chunk at byte {int(index.chunk_start_offset)}",
                         "start_ns": int(index.message_start_time), "end_ns": int(index.message_end_time),
                         "reason": str(e)}
                if damage is None:  # strict: one clear error
                    raise BagError(f"{path}: chunk at byte {where['offset']} (log times {where['start_ns']} to "
                                   f"{where['end_ns']} ns) is damaged: {e}") from None
                damage.append(where)
                continue
            for item in items:
                heapq.heappush(pending, item)
        while pending:
            log_time, _, topic, data = heapq.heappop(pending)
            yield topic, data, log_time


def _sqlite_records(path: Path, topics: list[str] | None, start: int | None, stop: int | None
                    ) -> Iterator[tuple[str, bytes, int]]:
    db = _sqlite_ro(path)
    try:
        names = dict(db.execute("SELECT id, name FROM topics"))
        if topics is not None:
            names = {i: n for i, n in names.items() if n in set(topics)}
        where, params = [f"topic_id IN ({', '.join('?' * len(names))})"], list(names)
        if start is not None:
            where.append("timestamp >= ?")
            params.append(start)
        if stop is not None:
            where.append("timestamp < ?")
            params.append(stop)
        query = ("SELECT topic_id, data, timestamp FROM messages WHERE " + " AND ".join(where)
                 + " ORDER BY timestamp, id")
        for topic_id, data, stamp in db.execute(query, params):
            yield names[topic_id], bytes(data), stamp
    finally:
        db.close()


def _sqlite_salvaged_records(path: Path, topics: list[str] | None, start: int | None, stop: int | None,
                             damage: list) -> Iterator[tuple[str, bytes, int]]:
    """The intact messages of a damaged database (:func:`sqlite_salvage`) in log-time order; each range of
    ids that cannot be read goes into ``damage``, with the log times of the readable rows around it."""
    db = _sqlite_ro(path)
    try:
        names = dict(db.execute("SELECT id, name FROM topics"))
        rows, bad = sqlite_salvage(db, set(names), with_data=True)
    finally:
        db.close()
    stamps = [r[2] for r in rows]
    ids = [r[0] for r in rows]
    for a, b in bad:
        i = bisect.bisect_left(ids, a)
        damage.append({"file": str(path), "offset": None,
                       "where": f"message ids {a} to {'the end' if b is None else b}",
                       "start_ns": int(stamps[i - 1]) if i > 0 else 0,
                       "end_ns": int(stamps[i]) if i < len(stamps) else 2**63 - 1,
                       "reason": "rows of the messages table cannot be read (a damaged database page)"})
    wanted = None if topics is None else set(topics)
    for _, topic_id, stamp, data in sorted(rows, key=lambda r: (r[2], r[0])):
        name = names[topic_id]
        if (wanted is None or name in wanted) and (start is None or stamp >= start) and (stop is None or stamp < stop):
            yield name, bytes(data), stamp


def _definition_types(msgtype: str, msgdef: str) -> dict:
    """rosbags type definitions from a bag's ros2msg text (the type and its ``MSG:`` dependencies)."""
    from rosbags.typesys import get_types_from_msg

    return get_types_from_msg(msgdef, msgtype)


class Bag:
    """A checked bag read from its storage files (``mcap`` library / ``sqlite3``), in log-time order
    across split files; CDR decoded by rosbags with ROS 2 Jazzy's types, and with the bag's own
    message definitions for types Jazzy lacks."""

    def __init__(self, folder, *, bare_ok: bool = False, strict: bool = False):
        """``strict``: a damaged chunk is one BagError; otherwise it is skipped and listed in ``damage`` (file,
        byte offset, log-time range, why), and the rest is read."""
        self.strict = bool(strict)
        #: the chunks skipped as damaged, each once: {"file", "offset", "start_ns", "end_ns", "reason"}
        self.damage: list[dict] = []
        self.info = check_bag(folder, bare_ok=bare_ok)
        self.path = self.info.path
        if self.strict and self.info.damaged:
            name, why = next(iter(self.info.damaged.items()))
            raise BagError(f"{self.path}: storage file {name} is damaged ({why})")
        folder = self.path if self.path.is_dir() else self.path.parent
        self._files = [folder / name for name in self.info.files]
        self._typestore = None
        self._open = True

    def _names(self, topics) -> list[str] | None:
        if topics is None:
            return None
        if isinstance(topics, str):
            topics = [topics]
        return [t for t in dict.fromkeys(topics) if t in self.info.topics]

    def type_of(self, topic: str) -> str:
        return normalize_type(self.info.topics[topic].type)

    def records(self, topics=None, start: int | None = None, stop: int | None = None) -> Iterator[Record]:
        """Every stored message (``Record``: topic, type, data, log time) in log-time order, optionally
        for some topics and for log times in [start, stop) only."""
        if not self._open:
            raise BagError(f"{self.path}: bag is closed")
        names = self._names(topics)
        if names == []:
            return
        found: list[dict] = []
        if self.info.storage == "mcap":
            streams = [_mcap_records(f, names, start, stop, None if self.strict else found) for f in self._files]
        else:
            streams = [_sqlite_salvaged_records(f, names, start, stop, found) if f.name in self.info.damaged
                       else _sqlite_records(f, names, start, stop) for f in self._files]
        types: dict[str, str] = {}
        # split files are consecutive in rosbag2, but a merge costs little and is right either way
        for topic, data, stamp in heapq.merge(*streams, key=lambda item: item[2]):
            msgtype = types.get(topic)
            if msgtype is None:
                msgtype = types[topic] = self.type_of(topic) if topic in self.info.topics else ""
            yield Record(topic, msgtype, data, stamp)
        for d in found:  # each damaged chunk named once, however often the bag is read
            if d not in self.damage:
                self.damage.append(d)

    def raw_messages(self, topics=None, start: int | None = None, stop: int | None = None
                     ) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, CDR bytes) in log-time order, optionally for some topics only."""
        for r in self.records(topics, start, stop):
            yield r.topic, r.log_time, r.data

    @property
    def typestore(self):
        """rosbags' ROS 2 Jazzy type store, plus the bag's own definitions of types it lacks."""
        if self._typestore is None:
            jazzy = typestore()
            missing = [t for t in self.info.topics.values()
                       if normalize_type(t.type) not in jazzy.types and t.msgdef]
            if not missing:
                self._typestore = jazzy
            else:
                from rosbags.typesys import Stores, get_typestore

                store = get_typestore(Stores.ROS2_JAZZY)  # a fresh instance: the shared one stays Jazzy's
                for t in missing:
                    try:
                        store.register(_definition_types(normalize_type(t.type), t.msgdef))
                    except Exception:  # noqa: BLE001 - a definition rosbags cannot parse: that topic stays undecodable
                        continue
                self._typestore = store
        return self._typestore

    def decode(self, record: Record):
        """The message of a ``Record``, deserialized by rosbags; a BagError naming topic and type if it cannot be."""
        topic = self.info.topics.get(record.topic)
        if topic is not None and topic.serialization_format != "cdr":
            raise BagError(f"{self.path}: topic {record.topic}: serialization format "
                           f"{topic.serialization_format!r} cannot be decoded (only cdr)")
        store = self.typestore
        if record.type not in store.types:
            raise BagError(f"{self.path}: topic {record.topic}: message type {record.type!r} is neither a "
                           "ROS 2 Jazzy type nor defined in the bag")
        try:
            return store.deserialize_cdr(record.data, record.type)
        except Exception as e:  # noqa: BLE001 - rosbags' errors differ by fault; one BagError for all
            raise BagError(f"{self.path}: topic {record.topic}: a {record.type} message at {record.log_time} "
                           f"ns does not decode ({type(e).__name__}: {e})") from None

    def messages(self, topics=None, start: int | None = None, stop: int | None = None) -> Iterator[tuple]:
        """(topic, log time ns, message) with the message deserialized by rosbags."""
        for r in self.records(topics, start, stop):
            yield r.topic, r.log_time, self.decode(r)

    def close(self) -> None:
        self._open = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def open_bag(folder, *, bare_ok: bool = False, strict: bool = False) -> Bag:
    """Check and open a bag for reading (use as a context manager); ``bare_ok`` as in ``check_bag``; ``strict``:
    a damaged chunk is an error instead of skipped (``Bag.damage``)."""
    return Bag(folder, bare_ok=bare_ok, strict=strict)
