#!/usr/bin/env python3
"""Remove the shared-memory files of Fast DDS participants that no longer run.

    python scripts/clean_shm.py [--dir /dev/shm] [--quiet]

A Fast DDS process holds an exclusive ``flock`` on the ``_el`` (or ``_sl``) lock file beside each
shared-memory segment and port it has open; a process killed outright (SIGKILL, a test's timeout)
leaves the files behind, and thousands of them (a day of test runs on one machine) slow every new
participant's start and were seen beside "open_and_lock_file failed" and discovery that never
completed. A file is removed only when its lock can be taken, that is when no live process holds it
(the rule of ``fastdds shm clean``), so a graph running beside this is never touched. Prints what
it removed (``--quiet``: nothing); exits 0.
"""
from __future__ import annotations

import argparse
import fcntl
import os
import re
from pathlib import Path

SEGMENT_LOCK = re.compile(r"^fastrtps_[0-9a-z]{16}(_el|_sl)$")
PORT_LOCK = re.compile(r"^fastrtps_port\d{1,5}(_el|_sl)$")


def _held(path: Path) -> bool:
    """Whether a live process holds the lock file (an exclusive flock cannot be taken now)."""
    try:
        with open(path, "ab") as f:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return False
    except OSError:
        return True


def _remove(path: Path) -> bool:
    try:
        path.unlink()
        return True
    except FileNotFoundError:
        return False


def clean(folder: Path) -> dict[str, int]:
    """Remove the unheld segments and ports in ``folder``: {'segments': n, 'ports': n, 'in_use': n}."""
    out = {"segments": 0, "ports": 0, "in_use": 0}
    try:
        names = sorted(os.listdir(folder))
    except FileNotFoundError:
        return out
    for name in names:
        kind = "segments" if SEGMENT_LOCK.match(name) else "ports" if PORT_LOCK.match(name) else None
        if kind is None:
            continue
        lock = folder / name
        if not lock.exists():
            continue  # its other lock file came first and took it
        if _held(lock):
            out["in_use"] += 1
            continue
        base = name[:-3]
        files = [lock, folder / base] + ([folder / f"sem.{base}_mutex"] if kind == "ports" else [])
        other = folder / (base + ("_sl" if name.endswith("_el") else "_el"))
        if other.exists() and _held(other):
            out["in_use"] += 1
            continue
        files.append(other)
        if sum(_remove(f) for f in files):
            out[kind] += 1
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dir", default="/dev/shm", help="the shared-memory folder (default /dev/shm)")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args()
    r = clean(Path(a.dir))
    if not a.quiet:
        print(f"clean_shm: {r['segments']} stale Fast DDS segment(s) and {r['ports']} port(s) removed from {a.dir}; "
              f"{r['in_use']} in use kept")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
