"""Output folders owned by one run: a lock, a manifest, and never a silent overwrite.

A command that writes a folder (``robofish train --out``, ``evaluate --out``, ``tune-pid --out``)
claims it first with :func:`claim`:

* **Lock.** ``.robofish.lock`` is held with ``flock`` for as long as the command runs; a second
  command on the same folder is refused at once, naming the process that holds it. The kernel
  drops the lock when a process dies (even by ``kill -9``), so a crash never leaves a stale lock.
* **Manifest.** ``.robofish-run.json`` says which command owns the folder (kind, command line,
  start time, status: running / finished / interrupted / failed).
* **Refusal.** A folder that already holds a training run, an evaluation, a PID tuning or files
  robofish did not write is refused (exit 2, the message says what is there), unless ``--force``
  (or ``--resume`` for a training run of the same folder).
* **--force** removes only what robofish wrote (the names in :data:`WRITES`, for folders whose
  manifest, or for older runs whose own files, show robofish made them; a training run's replay
  buffer included), keeps every other file and says so.

Layer: files, the lowest, next to :mod:`.atomic` (no torch); usable from every layer above.
"""

from __future__ import annotations

import errno
import json
import fnmatch
import os
import shutil
import socket
import sys
import time
from pathlib import Path

from .atomic import atomic_write, json_safe

LOCK = ".robofish.lock"
MANIFEST = ".robofish-run.json"

#: what each kind of run writes into its folder (files, and ``name/`` for folders)
WRITES = {
    "train": ("train.csv", "eval.csv", "summary.json", "policy.safetensors", "policy.safetensors.json",
              "last.safetensors", "last.safetensors.json", "checkpoint.pt", "checkpoint.pt.json",
              "checkpoint.pt.replay.npz", "checkpoint.pt.replay-*.npz", "tb/",
              "seed-*/",  # a K-seed run (--seeds): one folder per seed
              # written by earlier versions (torch policies)
              "policy.pt", "policy.pt.json", "last.pt", "last.pt.json"),
    "evaluate": ("episodes.csv", "summary.json"),
    "tune-pid": ("tune_pid.csv", "tune_pid.png"),
    "sweep": ("sweep.csv", "sweep.json", "run-*/"),  # each run-*/ is a training run's own folder
}
WHAT = {"train": "a training run", "evaluate": "an evaluation", "tune-pid": "a PID tuning", "sweep": "a sweep"}


class RunDirError(ValueError):
    """The folder cannot be used: in use, holding another run or foreign files, or not a folder."""


def _ours(name: str, kinds) -> bool:
    """A name the given kinds of run write (or a temp file of an atomic write, ``NAME.xxxx.tmp``)."""
    names = {w.rstrip("/") for k in kinds for w in WRITES[k]}
    if name in names or any("*" in n and fnmatch.fnmatchcase(name, n) for n in names):
        return True
    if name.endswith(".tmp"):
        return any(name.startswith(n + ".") for n in names)
    return False


def read_manifest(path: Path) -> dict | None:
    try:
        m = json.loads((path / MANIFEST).read_text())
        return m if isinstance(m, dict) and m.get("kind") in WRITES else None
    except (OSError, ValueError):
        return None


def _legacy_kind(path: Path) -> str | None:
    """The kind of a folder written before manifests, recognised by its own files' contents."""
    try:
        side = json.loads((path / "checkpoint.pt.json").read_text())
        if isinstance(side, dict) and "train_state" in side:
            return "train"
    except (OSError, ValueError):
        pass
    try:
        s = json.loads((path / "summary.json").read_text())
        if isinstance(s, dict) and {"protocol", "wilson_ci", "success_rate"} <= s.keys():
            return "evaluate"
        if isinstance(s, dict) and {"task", "algo", "stop_reason"} <= s.keys():
            return "train"
    except (OSError, ValueError):
        pass
    if (path / "tune_pid.csv").is_file():
        return "tune-pid"
    return None


def inspect(path: str | Path) -> dict:
    """What a folder holds: ``kind`` (of the robofish run in it, or None), ``ours`` and ``foreign`` entry names."""
    path = Path(path)
    if not path.exists():
        return {"exists": False, "kind": None, "manifest": None, "ours": [], "foreign": []}
    if not path.is_dir():
        raise RunDirError(f"{path} is a file, not a folder; give --out a folder (new or empty)")
    man = read_manifest(path)
    kind = man["kind"] if man else _legacy_kind(path)
    entries = sorted(e.name for e in path.iterdir() if e.name not in (LOCK, MANIFEST))
    ours = [e for e in entries if kind is not None and _ours(e, [kind])]  # temp files of a killed write too
    foreign = [e for e in entries if e not in ours]
    return {"exists": True, "kind": kind, "manifest": man, "ours": ours, "foreign": foreign}


def _describe(info: dict) -> str:
    what = WHAT.get(info["kind"], "robofish output")
    m = info["manifest"] or {}
    bits = [f"{m['command']}" if m.get("command") else None,
            f"started {m['started']}" if m.get("started") else None,
            m.get("status")]
    extra = "; ".join(b for b in bits if b)
    return f"{what} ({extra})" if extra else what


def _list(names, n=4) -> str:
    return ", ".join(names[:n]) + (f" and {len(names) - n} more" if len(names) > n else "")


class RunDir:
    """A claimed output folder (see the module doc). Use as a context manager, or call :meth:`release`."""

    def __init__(self, path: Path, kind: str, created: bool, fd: int, notes: list[str]):
        self.path, self.kind, self.created, self._fd, self.notes = path, kind, created, fd, notes
        self.status = "running"

    # -------------------------------------------------------------- manifest
    def write_manifest(self, status: str, **extra) -> None:
        self.status = status
        m = read_manifest(self.path) or {}
        m.update(kind=self.kind, status=status, **extra)
        m.setdefault("started", time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        if status != "running":
            m["ended"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        data = json.dumps(json_safe(m), indent=2, allow_nan=False).encode()
        atomic_write(self.path / MANIFEST, lambda f: f.write(data))

    def produced(self) -> list[str]:
        """The files of this kind that now exist in the folder."""
        return [e for e in sorted(p.name for p in self.path.iterdir()) if _ours(e, [self.kind])]

    def release(self, status: str | None = None) -> None:
        """Record the final status and drop the lock; a folder this run created and left empty is removed."""
        if self._fd is None:
            return
        try:
            if not self.produced():  # nothing written: leave the folder as it was found
                try:
                    (self.path / MANIFEST).unlink()
                except FileNotFoundError:
                    pass
                if self.created:
                    try:
                        (self.path / LOCK).unlink()
                        self.path.rmdir()
                    except OSError:
                        pass
            elif status is not None:
                self.write_manifest(status)
        finally:
            try:
                if self.path.exists():
                    try:
                        (self.path / LOCK).unlink()
                    except FileNotFoundError:
                        pass
            finally:
                os.close(self._fd)
                self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, et, ev, tb):
        if et is None:
            self.release("finished" if self.status == "running" else self.status)
        elif issubclass(et, KeyboardInterrupt):
            self.release("interrupted")
        else:
            self.release("failed")
        return False


def _lock(path: Path) -> int:
    """Hold ``path/LOCK`` with flock (exclusive, non-blocking); the path must still name the locked file."""
    import fcntl

    for _ in range(10):
        fd = os.open(path / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            holder = ""
            try:
                holder = os.pread(fd, 4096, 0).decode(errors="replace").strip()
            except OSError:
                pass
            os.close(fd)
            if e.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise RunDirError(f"{path} is in use by another robofish command"
                                  + (f" ({holder})" if holder else "") + "; wait for it to finish, or choose another "
                                  "--out") from None
            raise
        try:
            same = os.fstat(fd).st_ino == os.stat(path / LOCK).st_ino
        except FileNotFoundError:
            same = False
        if same:  # not unlinked by a releasing holder between our open and our flock
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}: {command_line()}\n".encode(), 0)
            return fd
        os.close(fd)
    raise RunDirError(f"{path}: could not take its lock file {LOCK} (it keeps changing)")


def command_line() -> str:
    return " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])


def claim(path: str | Path, kind: str, force: bool = False, resume: bool = False, option: str = "--out") -> RunDir:
    """Lock ``path`` for a run of ``kind``, refusing (or with ``force`` clearing) what another run left there.

    ``resume`` (training only): the folder must hold a training run, which is kept as it is.
    """
    if kind not in WRITES:
        raise ValueError(f"unknown run kind {kind!r}")
    path = Path(path)
    if force and resume:
        raise RunDirError("--resume and --force contradict each other: --resume continues the run in "
                          f"{path}, --force replaces it; give one")
    info = inspect(path)  # refuses a file before anything is made
    if resume and not (info["exists"] and info["kind"] == "train"):
        what = "does not exist" if not info["exists"] else f"holds {_describe(info)}" if info["kind"] else \
            "holds no training run"
        raise RunDirError(f"--resume: {path} {what}; nothing to resume (start a run with --out {path})")
    created = False
    if not info["exists"]:
        try:
            path.mkdir(parents=True)
            created = True
        except FileExistsError:
            pass
        except NotADirectoryError:
            raise RunDirError(f"{option} {path}: a parent of it is a file, not a folder") from None
    fd = _lock(path)
    try:
        notes = _settle(path, inspect(path), kind, force, resume, option)  # again, under the lock
        rd = RunDir(path, kind, created, fd, notes)
        extra = {"command": command_line(), "pid": os.getpid(), "host": socket.gethostname()}
        if resume:
            rd.write_manifest("running", resumed=time.strftime("%Y-%m-%dT%H:%M:%S%z"), **extra)
        else:
            try:
                (path / MANIFEST).unlink()
            except FileNotFoundError:
                pass
            rd.write_manifest("running", **extra)
        return rd
    except BaseException:
        _give_back(path, fd, created)
        raise


def _settle(path: Path, info: dict, kind: str, force: bool, resume: bool, option: str) -> list[str]:
    """Under the lock, on what is there now: refuse what another run left (unless ``force``), remove what
    robofish wrote with ``force``; the notes to tell."""
    notes: list[str] = []
    if resume:
        if info["kind"] != "train":
            raise RunDirError(f"--resume: {path} holds no training run")
    elif info["ours"] and not force:
        hint = ("continue it with --resume, or " if info["kind"] == "train" and kind == "train" else "")
        raise RunDirError(f"{path} already holds {_describe(info)}: {_list(info['ours'])}; {hint}choose "
                          f"another {option}, or replace it with --force (removes only the files robofish "
                          "wrote there)")
    if info["foreign"] and not resume:
        if not force:
            raise RunDirError(f"{path} holds {len(info['foreign'])} file(s) robofish did not write "
                              f"({_list(info['foreign'])}); choose a new or empty {option}, or pass --force to "
                              "write beside them (they are kept)")
        notes.append(f"kept {len(info['foreign'])} file(s) robofish did not write: {_list(info['foreign'])}")
    if force and info["ours"]:
        for name in info["ours"]:
            p = path / name
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
        notes.insert(0, f"--force: removed {len(info['ours'])} file(s) of {_describe(info)}: "
                        f"{_list(info['ours'])}")
    return notes


def _give_back(path: Path, fd: int, created: bool) -> None:
    """A claim that failed: the lock released, and a folder it made removed again (when nothing else is in it)."""
    try:
        (path / LOCK).unlink()
    except FileNotFoundError:
        pass
    os.close(fd)
    if created:
        try:
            (path / MANIFEST).unlink()
        except FileNotFoundError:
            pass
        try:
            path.rmdir()
        except OSError:
            pass
