"""rosbag2 metadata: QoS profiles, ``metadata.yaml`` (version 9, as rosbag2 Jazzy writes it), type info.

No rclpy here: offline tools (bag-eval, recovery) import this package without a ROS installation.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import yaml

METADATA_VERSION = 9  # rosbag2 Jazzy; the newest rosbags (0.11) reads
METADATA_FILE = "metadata.yaml"
STORAGES = ("mcap", "sqlite3")
EXTENSIONS = {"mcap": ".mcap", "sqlite3": ".db3"}
ROS_DISTRO = os.environ.get("ROS_DISTRO", "jazzy")


class BagError(RuntimeError):
    """A bag folder that cannot be written, read or recovered; the message names the path and the fault."""


@lru_cache(maxsize=1)
def typestore():
    """rosbags' ROS 2 Jazzy type store (message definitions, hashes, CDR (de)serialization)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def full_type_name(cls_or_msg) -> str:
    """The ``pkg/msg/Type`` name of a generated message class or instance, as the graph and a bag name it."""
    cls = cls_or_msg if isinstance(cls_or_msg, type) else type(cls_or_msg)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def normalize_type(msgtype: str) -> str:
    """``std_msgs/String`` -> ``std_msgs/msg/String``; full names pass unchanged."""
    parts = msgtype.strip("/").split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return "/".join(parts)


def type_info(msgtype: str) -> tuple[str, str]:
    """(ros2msg message definition with its dependencies, RIHS01 hash) of ``msgtype``, as ros2 bag stores them."""
    ts = typestore()
    if msgtype not in ts.types:
        raise BagError(f"message type {msgtype!r} is not in rosbags' ROS 2 Jazzy type store; "
                       "pass msgdef= and type_hash= to add_topic")
    msgdef, _ = ts.generate_msgdef(msgtype, ros_version=2)
    return msgdef, ts.hash_rihs01(msgtype)


# ---- QoS --------------------------------------------------------------------------------------

_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE as rosbag2 writes it


def _duration(d) -> dict:
    if isinstance(d, dict):
        return {"sec": int(d["sec"]), "nsec": int(d["nsec"])}
    ns = getattr(d, "nanoseconds", None)  # rclpy.duration.Duration
    if ns is None:
        sec, nsec = d  # a (sec, nsec) pair, e.g. rosbags' QosTime
        return {"sec": int(sec), "nsec": int(nsec)}
    ns = int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _policy(v) -> str:
    name = getattr(v, "name", v)  # rclpy / rosbags enums carry .name; strings pass
    if isinstance(name, int):
        raise TypeError
    return str(name).lower()


def _qos_dict(p) -> dict:
    """One profile (rclpy QoSProfile, rosbags Qos, or a rosbag2 dict) -> the v9 dict."""
    from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

    if isinstance(p, dict):
        return dump_qos_v9(parse_qos([p]))[0]  # accepts v8 ints and v9 strings, normalizes both
    return {
        "history": _policy(p.history),
        "depth": int(p.depth),
        "reliability": _policy(p.reliability),
        "durability": _policy(p.durability),
        "deadline": _duration(p.deadline),
        "lifespan": _duration(p.lifespan),
        "liveliness": _policy(p.liveliness),
        "liveliness_lease_duration": _duration(p.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(p.avoid_ros_namespace_conventions),
    }


def qos_profiles(profiles) -> list[dict]:
    """Normalize offered QoS profiles to rosbag2's v9 list of dicts.

    Accepts None, a YAML string (v8 or v9 form), one profile or a list of profiles, each an rclpy
    ``QoSProfile`` (e.g. ``TopicEndpointInfo.qos_profile``), a rosbags ``Qos`` or a dict.
    """
    if profiles is None or profiles == "" or profiles == []:
        return []
    if isinstance(profiles, str):
        profiles = yaml.safe_load(profiles) or []
    if isinstance(profiles, dict) or hasattr(profiles, "reliability"):
        profiles = [profiles]
    return [_qos_dict(p) for p in profiles]


def qos_yaml(profiles: list[dict]) -> str:
    """The QoS list as the YAML string rosbag2 puts into MCAP channel metadata and the sqlite topics table."""
    if not profiles:
        return ""
    return dump_yaml(profiles).strip()


def qos_like(reliability="reliable", durability="volatile", depth=10, history="keep_last") -> dict:
    """A v9 QoS dict with default (infinite) deadline, lifespan and lease."""
    return {"history": history, "depth": depth, "reliability": reliability, "durability": durability,
            "deadline": dict(_INFINITE), "lifespan": dict(_INFINITE), "liveliness": "automatic",
            "liveliness_lease_duration": dict(_INFINITE), "avoid_ros_namespace_conventions": False}


# ---- metadata.yaml -----------------------------------------------------------------------------

@dataclass
class Topic:
    name: str
    type: str
    offered_qos_profiles: list = field(default_factory=list)
    serialization_format: str = "cdr"
    type_description_hash: str = ""
    msgdef: str = ""
    count: int = 0
    id: int = 0  # storage id (MCAP channel id / sqlite topic id)


def metadata_dict(storage: str, files: list[str], topics: list[Topic], start_ns: int, end_ns: int,
                  custom_data: dict | None = None) -> dict:
    """rosbag2_bagfile_information in rosbag2's key order (rosbag2_storage/yaml.hpp)."""
    count = sum(t.count for t in topics)
    start = start_ns if count else 0
    duration = max(0, end_ns - start_ns) if count else 0
    return {"rosbag2_bagfile_information": {
        "version": METADATA_VERSION,
        "storage_identifier": storage,
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.type,
                                "serialization_format": t.serialization_format,
                                "offered_qos_profiles": list(t.offered_qos_profiles),
                                "type_description_hash": t.type_description_hash},
             "message_count": t.count}
            for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": list(files),
        "files": [{"path": f, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count} for f in files],
        "custom_data": custom_data or None,
        "ros_distro": ROS_DISTRO,
    }}


# libyaml's emitter where PyYAML has it, in a fifth of the time: the same text as PyYAML's own for what the
# recorder writes (test_bag.py); a double-quoted string with escapes (the QoS strings of rosbag2's older bags)
# it folds at other places, which PyYAML reads back as the same value; a recorder refreshes metadata.yaml
# every second, in a thread that holds the GIL while it writes
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
# and its parser, with PyYAML's safe constructor: the same values as yaml.safe_load wherever both read a file
# (test_bag.py, every rosbag2 fixture); libyaml also takes tabs where PyYAML refuses them, and words its errors
# more briefly
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def dump_yaml(obj) -> str:
    """``obj`` as block YAML, keys in their order (yaml.safe_dump's text)."""
    return yaml.dump(obj, Dumper=_DUMPER, sort_keys=False, default_flow_style=False)


def dump_metadata(meta: dict) -> str:
    return dump_yaml(meta)


def serialized_metadata(meta: dict) -> str:
    """The bagfile_information YAML that rosbag2 embeds in the storage file (MCAP metadata record, sqlite table)."""
    return dump_yaml(meta["rosbag2_bagfile_information"]).strip()


def write_metadata(folder: Path, meta: dict) -> None:
    """Write ``metadata.yaml`` atomically (tmp + fsync + rename): a reader sees the old or the new file."""
    path = Path(folder) / METADATA_FILE
    tmp = path.with_name(METADATA_FILE + ".tmp")
    with open(tmp, "w", encoding="utf8") as f:
        f.write(dump_metadata(meta))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_metadata(folder: Path) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of ``folder/metadata.yaml``; BagError naming the fault."""
    path = Path(folder) / METADATA_FILE
    try:
        text = path.read_text(encoding="utf8")
    except FileNotFoundError:
        raise BagError(f"{folder}: no {METADATA_FILE}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise BagError(f"{path}: cannot read ({e})") from None
    try:
        doc = yaml.load(text, Loader=_LOADER)
    except yaml.YAMLError as e:
        raise BagError(f"{path}: not YAML ({str(e).splitlines()[0]})") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{path}: not rosbag2 metadata (no rosbag2_bagfile_information mapping)")
    for key in ("version", "storage_identifier", "relative_file_paths", "topics_with_message_count",
                "message_count"):
        if key not in info:
            raise BagError(f"{path}: rosbag2 metadata lacks {key!r}")
    return info


def topics_from_metadata(info: dict) -> list[Topic]:
    out = []
    for x in info.get("topics_with_message_count") or []:
        tm = x["topic_metadata"]
        out.append(Topic(name=tm["name"], type=tm["type"],
                         offered_qos_profiles=qos_profiles(tm.get("offered_qos_profiles")),
                         serialization_format=tm.get("serialization_format", "cdr"),
                         type_description_hash=tm.get("type_description_hash", ""),
                         count=int(x.get("message_count", 0))))
    return out
