"""Crash-tolerant rosbag2 writer (MCAP or sqlite3), no rclpy.

A background thread makes the written data durable every ``flush_interval`` seconds of wall time
(MCAP: the chunk in progress is closed and written; sqlite3: the transaction is committed, WAL mode),
then rewrites ``metadata.yaml`` atomically with the counts as of that flush. A SIGKILL therefore
loses at most the last ``flush_interval`` (plus the time of one flush); ``recover`` turns what is left
into a complete bag. ``close`` finalises the storage file (MCAP summary and footer) and the metadata.
"""

from __future__ import annotations

import os
import sqlite3
import threading
import time
from pathlib import Path

from .metadata import (
    EXTENSIONS,
    STORAGES,
    BagError,
    Topic,
    metadata_dict,
    normalize_type,
    qos_yaml,
    serialized_metadata,
    type_info,
    write_metadata,
)
from .metadata import qos_profiles as _qos_profiles

LIBRARY = "robofish_ros.bag"


def data_file_name(folder: Path, storage: str) -> str:
    """rosbag2's naming: ``<folder name>_0.mcap`` / ``_0.db3``."""
    return f"{Path(folder).name}_0{EXTENSIONS[storage]}"


class _Mcap:
    def __init__(self, path: Path, chunk_size: int, compression: str):
        import mcap
        from mcap.writer import CompressionType, Writer

        self.f = open(path, "xb")  # noqa: SIM115 - owned by the writer, closed in close()
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        self.w = Writer(self.f, chunk_size=chunk_size, compression=comp[compression])
        self.w.start(profile="ros2", library=f"{LIBRARY} (mcap-python {getattr(mcap, '__version__', '?')})")
        self.f.flush()  # the header reaches the file at once: a kill before the first chunk leaves a recoverable file
        self.schemas: dict[str, int] = {}

    def add_topic(self, t: Topic) -> None:
        sid = self.schemas.get(t.type)
        if sid is None:
            sid = self.schemas[t.type] = self.w.register_schema(
                name=t.type, encoding="ros2msg", data=t.msgdef.encode())
        t.id = self.w.register_channel(
            topic=t.name, message_encoding=t.serialization_format, schema_id=sid,
            metadata={"offered_qos_profiles": qos_yaml(t.offered_qos_profiles),
                      "topic_type_hash": t.type_description_hash})

    def write(self, t: Topic, log_time: int, data) -> None:
        self.w.add_message(channel_id=t.id, log_time=log_time, data=bytes(data), publish_time=log_time)

    def flush(self) -> None:
        self.w.flush()  # closes the chunk in progress, writes it and flushes the stream

    def close(self, meta: dict) -> None:
        self.w.flush()
        self.w.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata(meta),
                                        "ROS_DISTRO": meta["rosbag2_bagfile_information"]["ros_distro"]})
        self.w.finish()
        self.f.flush()
        os.fsync(self.f.fileno())
        self.f.close()


SQLITE_SCHEMA = """
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
  serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL,
  type_description_hash TEXT NOT NULL);
CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL,
  encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL, type_description_hash TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL,
  data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
"""  # rosbag2_storage_sqlite3 schema version 4 (Iron and later)


class _Sqlite:
    def __init__(self, path: Path, distro: str):
        if path.exists():
            raise FileExistsError(path)
        self.db = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        self.db.execute("PRAGMA journal_mode=WAL")  # commits append to the -wal file: a kill keeps them
        self.db.execute("PRAGMA synchronous=NORMAL")
        self.db.execute("BEGIN")
        for stmt in SQLITE_SCHEMA.split(";"):
            if stmt.strip():
                self.db.execute(stmt)
        self.db.execute("INSERT INTO schema(schema_version, ros_distro) VALUES (4, ?)", (distro,))
        self.db.execute("COMMIT")
        self.db.execute("BEGIN")
        self.types: set[str] = set()

    def add_topic(self, t: Topic) -> None:
        if t.type not in self.types:
            self.db.execute("INSERT INTO message_definitions(topic_type, encoding, encoded_message_definition,"
                            " type_description_hash) VALUES (?, 'ros2msg', ?, ?)",
                            (t.type, t.msgdef, t.type_description_hash))
            self.types.add(t.type)
        cur = self.db.execute("INSERT INTO topics(name, type, serialization_format, offered_qos_profiles,"
                              " type_description_hash) VALUES (?, ?, ?, ?, ?)",
                              (t.name, t.type, t.serialization_format, qos_yaml(t.offered_qos_profiles),
                               t.type_description_hash))
        t.id = cur.lastrowid

    def write(self, t: Topic, log_time: int, data) -> None:
        self.db.execute("INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)",
                        (t.id, log_time, bytes(data)))

    def flush(self) -> None:
        self.db.execute("COMMIT")
        self.db.execute("BEGIN")

    def close(self, meta: dict) -> None:
        self.db.execute("INSERT INTO metadata(metadata_version, metadata) VALUES (?, ?)",
                        (meta["rosbag2_bagfile_information"]["version"], serialized_metadata(meta)))
        self.db.execute("COMMIT")
        self.db.execute("PRAGMA journal_mode=DELETE")  # folds the WAL in: one self-contained .db3
        self.db.close()


class BagWriter:
    """Write a rosbag2 bag folder: ``metadata.yaml`` + ``<name>_0.mcap`` (or ``.db3``).

    ``folder`` must not exist or be an empty folder (a bag is never overwritten). Thread-safe: the
    flush thread and any writer thread share one lock.
    """

    def __init__(self, folder, storage: str = "mcap", *, chunk_size: int = 256 * 1024,
                 compression: str = "zstd", flush_interval: float = 0.5, metadata_interval: float = 1.0,
                 custom_data: dict | None = None):
        if storage not in STORAGES:
            raise BagError(f"storage {storage!r}: expected one of {', '.join(STORAGES)}")
        self.folder = Path(folder)
        if self.folder.exists():
            if not self.folder.is_dir():
                raise BagError(f"{self.folder}: exists and is not a folder; not overwriting")
            if any(self.folder.iterdir()):
                raise BagError(f"{self.folder}: exists and is not empty; not overwriting a bag")
        else:
            self.folder.mkdir(parents=True)
        self.storage = storage
        self.file_name = data_file_name(self.folder, storage)
        self.path = self.folder / self.file_name
        self.custom_data = dict(custom_data or {})
        from .metadata import ROS_DISTRO

        self._backend = (_Mcap(self.path, chunk_size, compression) if storage == "mcap"
                         else _Sqlite(self.path, ROS_DISTRO))
        self._topics: dict[str, Topic] = {}
        self._start = 2**63 - 1
        self._end = 0
        self._lock = threading.Lock()
        self._dirty = False          # data written since the last flush
        self._meta_dirty = True      # metadata.yaml behind the last flushed state
        self._error: BaseException | None = None
        self._closed = False
        self.flush_interval = float(flush_interval)
        self.metadata_interval = float(metadata_interval)
        write_metadata(self.folder, self._metadata())
        self._meta_written = time.monotonic()
        self._stop = threading.Event()
        self._thread = None
        if self.flush_interval > 0:
            self._thread = threading.Thread(target=self._flusher, name="bag-flush", daemon=True)
            self._thread.start()

    # -- topics and messages --------------------------------------------------------------------

    def add_topic(self, name: str, type: str, offered_qos_profiles=None, serialization_format: str = "cdr", *,
                  msgdef: str | None = None, type_hash: str | None = None) -> None:
        """Register a topic (once; the same name and type again is a no-op).

        ``offered_qos_profiles``: the publishers' offered QoS, any form ``metadata.qos_profiles`` accepts.
        The message definition and type hash come from rosbags' Jazzy type store unless given.
        """
        msgtype = normalize_type(type)
        with self._lock:
            self._check_open()
            old = self._topics.get(name)
            if old is not None:
                if old.type != msgtype:
                    raise BagError(f"{self.folder}: topic {name} already recorded as {old.type}, not {msgtype}")
                return
            if msgdef is None or type_hash is None:
                d, h = type_info(msgtype)
                msgdef = d if msgdef is None else msgdef
                type_hash = h if type_hash is None else type_hash
            t = Topic(name=name, type=msgtype, offered_qos_profiles=_qos_profiles(offered_qos_profiles),
                      serialization_format=serialization_format, type_description_hash=type_hash,
                      msgdef=msgdef)
            self._backend.add_topic(t)
            self._topics[name] = t
            self._dirty = True

    def has_topic(self, name: str) -> bool:
        return name in self._topics

    def write(self, topic: str, log_time_ns: int, data) -> None:
        """Append one serialized message (CDR bytes) received at ``log_time_ns``."""
        with self._lock:
            self._check_open()
            t = self._topics.get(topic)
            if t is None:
                raise BagError(f"{self.folder}: topic {topic} was not added")
            log_time_ns = int(log_time_ns)
            self._backend.write(t, log_time_ns, data)
            t.count += 1
            self._start = min(self._start, log_time_ns)
            self._end = max(self._end, log_time_ns)
            self._dirty = True

    @property
    def counts(self) -> dict[str, int]:
        return {name: t.count for name, t in self._topics.items()}

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self._topics.values())

    # -- durability -----------------------------------------------------------------------------

    def flush(self) -> None:
        """Make everything written so far durable against a process kill, then refresh metadata.yaml."""
        with self._lock:
            self._check_open()
            meta = self._flush_locked()
        if meta is not None:
            self._write_meta(meta)

    def _flush_locked(self):
        if self._dirty:
            self._backend.flush()
            self._dirty = False
            self._meta_dirty = True
        if self._meta_dirty:
            self._meta_dirty = False
            return self._metadata()  # counts exactly as durable in the storage file
        return None

    def _write_meta(self, meta) -> None:
        write_metadata(self.folder, meta)
        self._meta_written = time.monotonic()

    def _flusher(self) -> None:
        while not self._stop.wait(self.flush_interval):
            try:
                with self._lock:
                    if self._closed:
                        return
                    if self._dirty:
                        self._backend.flush()
                        self._dirty = False
                        self._meta_dirty = True
                    meta = None
                    if self._meta_dirty and time.monotonic() - self._meta_written >= self.metadata_interval:
                        self._meta_dirty = False
                        meta = self._metadata()
                if meta is not None:
                    self._write_meta(meta)
            except BaseException as e:  # noqa: BLE001 - any failure is surfaced on the next write/close
                self._error = e
                return

    def _metadata(self) -> dict:
        return metadata_dict(self.storage, [self.file_name], list(self._topics.values()), self._start, self._end,
                             self.custom_data)

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"{self.folder}: bag writer is closed")
        if self._error is not None:
            raise BagError(f"{self.folder}: background flush failed: {self._error!r}")

    # -- close ----------------------------------------------------------------------------------

    def close(self) -> dict[str, int]:
        """Finalise the storage file and metadata.yaml; returns the message count per topic. Idempotent."""
        if self._closed:
            return self.counts
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        with self._lock:
            if self._closed:
                return self.counts
            self._closed = True
            meta = self._metadata()
            self._backend.close(meta)
        write_metadata(self.folder, meta)
        if self._error is not None:
            raise BagError(f"{self.folder}: background flush failed: {self._error!r}")
        return self.counts

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __repr__(self):
        return f"BagWriter({str(self.folder)!r}, storage={self.storage!r}, messages={self.message_count})"
