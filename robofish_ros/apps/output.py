"""What every command prints: its lines, and with ``--json`` one strict-JSON object as the last line.

Strict JSON: ``NaN`` and ``Infinity`` never appear (they become ``null``), in printed objects and in
written files alike. An interrupted command (Ctrl-C = SIGINT, exit 130; SIGTERM, exit 143) says
what it finished and wrote, and its JSON object carries ``error`` and ``interrupted``.
"""

from __future__ import annotations

import json
import os
import platform
import signal
from pathlib import Path

from ..files.atomic import atomic_write, json_safe

__all__ = ["Terminated", "dumps", "emit", "interrupt_code", "json_safe", "machine", "save_figure", "save_json",
           "write_json"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C raises KeyboardInterrupt (the command line installs the handler)."""


def interrupt_code(exc: BaseException) -> tuple[int, str]:
    """(exit status, signal name) of an interruption: 143 for SIGTERM, 130 for SIGINT."""
    if isinstance(exc, Terminated):
        return 128 + signal.SIGTERM, "SIGTERM"
    return 128 + signal.SIGINT, "SIGINT"


def dumps(obj, indent=None) -> str:
    """Strict JSON: NaN/inf -> null, numpy values -> Python; anything else non-finite raises."""
    return json.dumps(json_safe(obj), indent=indent, allow_nan=False)


def emit(result: dict, as_json: bool, lines: list[str]) -> None:
    for ln in lines:
        print(ln)
    if as_json:
        print(dumps(result), flush=True)


def write_json(path, obj) -> Path:
    """Write ``obj`` as strict JSON, atomically (a crash leaves the old file or the new one, never half)."""
    data = dumps(obj, indent=2).encode()
    return atomic_write(path, lambda f: f.write(data))


def save_json(path, result, lines) -> None:
    """Also write ``result`` (plus the machine it ran on) to ``path``, when one is given."""
    if path:
        p = write_json(path, {**result, "machine": machine()})
        lines.append(f"  wrote {p}")


def save_figure(draw, path) -> Path:
    """``draw(tmp_path)`` writes a figure to a temp file beside ``path``, then it is renamed over ``path``.

    An interrupted or failed plot leaves no half-written file (and an older figure at ``path`` stays).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        draw(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
