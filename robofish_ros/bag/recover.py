"""Turn a bag folder left by a killed writer into a complete bag, no rclpy.

MCAP: a file without footer/summary is read record by record up to the first incomplete record;
every complete chunk's messages are rewritten into a complete MCAP (schemas, channels, summary,
footer) that replaces the damaged file. sqlite3: the database is opened read-write (SQLite replays
the WAL / rolls back a hot journal) and folded into one ``.db3``. Then ``metadata.yaml`` is
rewritten with the counts that are actually there. Running it again on the result changes nothing.
"""

from __future__ import annotations

import os
import sqlite3
import struct
from dataclasses import dataclass, field
from pathlib import Path

from .metadata import (
    EXTENSIONS,
    METADATA_FILE,
    STORAGES,
    BagError,
    Topic,
    metadata_dict,
    qos_profiles,
    qos_yaml,
    read_metadata,
    serialized_metadata,
    topics_from_metadata,
    type_info,
    write_metadata,
)
from .reader import check_bag, mcap_state, mcap_topics, sqlite_leftovers, sqlite_topics


@dataclass
class RecoveryReport:
    path: Path
    storage: str
    action: str                 # 'none' (already complete), 'metadata' (only metadata.yaml rewritten), 'rewritten'
    messages: int
    counts: dict = field(default_factory=dict)
    dropped_bytes: int = 0      # MCAP: bytes of the unfinished tail that held no complete record
    message: str = ""

    def __str__(self):
        return self.message


def _n(k: int, word: str) -> str:
    return f"{k} {word}{'' if k == 1 else 's'}"


def _locate(p: Path) -> tuple[str, Path, dict | None]:
    """(storage, data file, stale metadata or None) of a bag folder, whatever state it is in."""
    if not p.is_dir():
        raise BagError(f"{p}: no such bag folder" if not p.exists() else f"{p}: is a file, not a bag folder")
    info = None
    if (p / METADATA_FILE).exists():
        info = read_metadata(p)
        storage = info["storage_identifier"]
        if storage not in STORAGES:
            raise BagError(f"{p / METADATA_FILE}: storage {storage!r} not supported (expected mcap or sqlite3)")
        files = [Path(f).name for f in info["relative_file_paths"] or []]
        if len(files) != 1:
            raise BagError(f"{p / METADATA_FILE}: recovery handles one data file per bag, it lists {len(files)}")
        path = p / files[0]
        if not path.exists():
            raise BagError(f"{p}: {METADATA_FILE} names {files[0]}, which is missing; nothing to recover")
        return storage, path, info
    data = sorted(e for e in p.iterdir() if e.suffix in EXTENSIONS.values() and e.is_file())
    if not data:
        if not any(p.iterdir()):
            raise BagError(f"{p}: empty folder, nothing to recover")
        raise BagError(f"{p}: not a rosbag2 bag: no {METADATA_FILE} and no .mcap/.db3 file; nothing to recover")
    if len(data) > 1:
        raise BagError(f"{p}: no {METADATA_FILE} and several data files ({', '.join(d.name for d in data)})")
    storage = "mcap" if data[0].suffix == ".mcap" else "sqlite3"
    return storage, data[0], None


def recover(folder) -> RecoveryReport:
    """Make ``folder`` a complete, readable bag; returns what was done (``str(report)`` says it in words)."""
    p = Path(folder)
    storage, path, info = _locate(p)
    try:
        done = check_bag(p)
    except BagError:
        done = None
    if done is not None:
        return RecoveryReport(p, storage, "none", done.message_count, done.counts,
                              message=f"{p}: complete, {_n(done.message_count, 'message')} on "
                                      f"{_n(len(done.topics), 'topic')}; nothing to recover")
    stale = topics_from_metadata(info) if info else []
    custom = (info or {}).get("custom_data") or None
    if storage == "mcap":
        return _recover_mcap(p, path, stale, custom)
    return _recover_sqlite(p, path, stale, custom)


def _merge(found: list[Topic], stale: list[Topic]) -> list[Topic]:
    """Topics in the storage (with their counts), then those only the stale metadata knew (count 0)."""
    names = {t.name for t in found}
    out = list(found)
    for t in stale:
        if t.name not in names:
            out.append(Topic(name=t.name, type=t.type, offered_qos_profiles=t.offered_qos_profiles,
                             serialization_format=t.serialization_format,
                             type_description_hash=t.type_description_hash))
    return out


def _past_whole_chunk(f, at: int, size: int) -> int | None:
    """The offset past the chunk record at ``at`` when its header is a chunk's and its length fits the file
    (its body damaged), else None (a record cut short by the kill, or bytes that are no record)."""
    f.seek(at)
    head = f.read(9)
    if len(head) < 9 or head[0] != 0x06:
        return None
    (length,) = struct.unpack_from("<Q", head, 1)
    end = at + 9 + length
    return end if end < size else None


class _McapCopy:
    """The records of an MCAP file that lack a summary (or whose summary is damaged), copied into a new writer:
    its schemas and channels each once, its messages, metadata and attachments, in file order. ``scan`` goes
    past a damaged chunk whose record lies whole in the file (named in ``damaged``) and stops at the first
    record cut short (the unfinished tail after ``good``)."""

    def __init__(self, w, good: int):
        self.w, self.good = w, good
        self.topics: dict[int, Topic] = {}      # old channel id -> topic
        self.schemas: dict = {}
        self.new_schema: dict[int, int] = {}
        self.new_channel: dict[int, int] = {}
        self.start, self.end, self.skipped = 2**63 - 1, 0, 0
        self.damaged: list[int] = []  # byte offsets of chunks skipped as damaged (their CRC, sizes or bytes)

    def scan(self, f, size: int) -> None:
        from mcap.exceptions import McapError
        from mcap.stream_reader import StreamReader

        pos, first = 0, True
        while True:  # from the start, and again past each damaged chunk
            f.seek(pos)
            reader = StreamReader(f, skip_magic=not first, validate_crcs=True)
            first = False
            try:
                for rec in reader.records:
                    if not self.record(rec):
                        return
                    self.good = f.tell()
                return
            except (McapError, ValueError, EOFError, OSError, struct.error):
                # a chunk whose whole record is in the file but not as written (the reader's own chunk
                # check): skipped and named, the scan goes on after it; anything else is the unfinished tail
                nxt = _past_whole_chunk(f, self.good, size)
                if nxt is None:
                    return
                self.damaged.append(self.good)
                pos = self.good = nxt

    def record(self, rec) -> bool:
        """Copy one record; False at the end of the data section (the summary after it is not data)."""
        from mcap.records import Attachment, Channel, DataEnd, Footer, Message, Metadata, Schema

        w = self.w
        if isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            s = self.schemas.get(rec.schema_id)
            if (rec.schema_id and s is None) or rec.id in self.new_channel:
                return True
            if s is not None and s.id not in self.new_schema:
                self.new_schema[s.id] = w.register_schema(s.name, s.encoding, s.data)
            self.new_channel[rec.id] = w.register_channel(rec.topic, rec.message_encoding,
                                                          self.new_schema.get(rec.schema_id, 0), dict(rec.metadata))
            self.topics[rec.id] = Topic(
                name=rec.topic, type=s.name if s else "",
                offered_qos_profiles=qos_profiles(rec.metadata.get("offered_qos_profiles", "")),
                serialization_format=rec.message_encoding, type_description_hash=rec.metadata.get("topic_type_hash", ""),
                msgdef=s.data.decode() if s else "")
        elif isinstance(rec, Message):
            t = self.topics.get(rec.channel_id)
            if t is None:
                self.skipped += 1
                return True
            w.add_message(self.new_channel[rec.channel_id], rec.log_time, rec.data, rec.publish_time, rec.sequence)
            t.count += 1
            self.start, self.end = min(self.start, rec.log_time), max(self.end, rec.log_time)
        elif isinstance(rec, Metadata) and rec.name != "rosbag2":
            w.add_metadata(rec.name, dict(rec.metadata))
        elif isinstance(rec, Attachment):
            w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        elif isinstance(rec, (DataEnd, Footer)):
            return False
        return True


def _register_lost_channels(w, topics: list[Topic]) -> None:
    """Topics registered before the kill whose chunk never reached the file: their channels, from the
    metadata's types (a type not installed here is left out)."""
    for t in topics:
        try:
            msgdef, h = type_info(t.type)
        except BagError:
            continue
        sid = w.register_schema(t.type, "ros2msg", msgdef.encode())
        w.register_channel(t.name, t.serialization_format, sid,
                           {"offered_qos_profiles": qos_yaml(t.offered_qos_profiles),
                            "topic_type_hash": t.type_description_hash or h})


def _recover_mcap(p: Path, path: Path, stale: list[Topic], custom) -> RecoveryReport:
    from mcap.writer import CompressionType, Writer

    state = mcap_state(path)
    if state == "foreign":
        raise BagError(f"{path}: not an MCAP file (bad magic); nothing to recover")
    summary = None
    if state == "complete":
        try:
            summary = mcap_topics(path)
        except Exception:  # noqa: BLE001 - a damaged summary: the data section is scanned as for a cut file
            summary = None
    if summary is not None:  # the storage is whole, only metadata.yaml is missing or stale
        found, start, end = summary
        all_topics = _merge(found, stale)
        write_metadata(p, metadata_dict("mcap", [path.name], all_topics, start, end, custom))
        n = sum(t.count for t in all_topics)
        return RecoveryReport(p, "mcap", "metadata", n, {t.name: t.count for t in all_topics},
                              message=f"{p}: {path.name} was complete ({_n(n, 'message')} on "
                                      f"{_n(len(all_topics), 'topic')}); metadata.yaml rewritten")
    size = path.stat().st_size
    tmp = path.with_name(path.name + ".recovering")
    with open(tmp, "wb") as out:
        w = Writer(out, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="robofish_ros.bag recover")
        copy = _McapCopy(w, 8 if size >= 8 else 0)
        if state != "empty":
            with open(path, "rb") as f:
                copy.scan(f, size)
        topics, start, end, good, skipped, damaged = (copy.topics, copy.start, copy.end, copy.good, copy.skipped,
                                                      copy.damaged)
        found = list(topics.values())
        known = {t.name for t in found}
        _register_lost_channels(w, [t for t in stale if t.name not in known])
        all_topics = _merge(found, stale)
        meta = metadata_dict("mcap", [path.name], all_topics, start, end, custom)
        w.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata(meta),
                                   "ROS_DISTRO": meta["rosbag2_bagfile_information"]["ros_distro"]})
        w.finish()
        out.flush()
        os.fsync(out.fileno())
    os.replace(tmp, path)
    write_metadata(p, meta)
    n = sum(t.count for t in all_topics)
    dropped = 0 if state == "complete" else max(0, size - good)  # a damaged summary is rebuilt, not dropped
    why = ("the file was empty" if state == "empty" else "its summary was damaged" if state == "complete"
           else "the file had no footer: its writer did not close it")
    msg = (f"{p}: recovered {_n(n, 'message')} on {_n(len(all_topics), 'topic')} into {path.name} ({why}"
           + (f"; {dropped} trailing bytes of an unfinished record dropped" if dropped else "")
           + (f"; {skipped} messages of unknown channels skipped" if skipped else "")
           + (f"; {_n(len(damaged), 'damaged chunk')} skipped (at byte {', '.join(map(str, damaged))}), their "
              "messages lost" if damaged else "")
           + "; messages still in the writer's memory at the kill are lost); metadata.yaml rewritten")
    return RecoveryReport(p, "mcap", "rewritten", n, {t.name: t.count for t in all_topics}, dropped, msg)


def _recover_sqlite(p: Path, path: Path, stale: list[Topic], custom) -> RecoveryReport:
    with open(path, "rb") as fh:
        if fh.read(16) != b"SQLite format 3\x00":
            raise BagError(f"{path}: not an SQLite database (bad magic); nothing to recover")
    leftovers = [x.name for x in sqlite_leftovers(path)]
    try:
        db = sqlite3.connect(path, isolation_level=None)
        try:
            db.execute("PRAGMA journal_mode=DELETE")  # replays/checkpoints the WAL, removes it
            topics, start, end, damaged = sqlite_topics(db, path)
            all_topics = _merge(topics, stale)
            meta = metadata_dict("sqlite3", [path.name], all_topics, start, end, custom)
            db.execute("BEGIN")
            db.execute("CREATE TABLE IF NOT EXISTS metadata(id INTEGER PRIMARY KEY, "
                       "metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL)")
            db.execute("DELETE FROM metadata")
            db.execute("INSERT INTO metadata(metadata_version, metadata) VALUES (?, ?)",
                       (meta["rosbag2_bagfile_information"]["version"], serialized_metadata(meta)))
            db.execute("COMMIT")
        finally:
            db.close()
    except sqlite3.OperationalError as e:
        if "locked" in str(e):
            raise BagError(f"{path}: database is locked: is its writer still running?") from None
        raise BagError(f"{path}: unreadable SQLite database ({e}); nothing to recover") from None
    except sqlite3.DatabaseError as e:
        raise BagError(f"{path}: unreadable SQLite database ({e}); nothing to recover") from None
    write_metadata(p, meta)
    n = sum(t.count for t in all_topics)
    what = (f"folded {', '.join(leftovers)} into {path.name}" if leftovers
            else f"{path.name} was intact" if not damaged else f"{path.name} is damaged ({damaged}): its readable "
            "messages counted, the readers skip and name the rest")
    msg = f"{p}: recovered {_n(n, 'message')} on {_n(len(all_topics), 'topic')} ({what}); metadata.yaml rewritten"
    action = "rewritten" if leftovers else "metadata"
    return RecoveryReport(p, "sqlite3", action, n, {t.name: t.count for t in all_topics}, 0, msg)
