"""What every command prints: its lines, and with ``--json`` one JSON object as the last line."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

from ..control.io import json_safe

__all__ = ["emit", "json_safe", "machine", "save_json"]


def emit(result: dict, as_json: bool, lines: list[str]) -> None:
    if not as_json:
        print("\n".join(lines))
    else:
        for ln in lines:
            print(ln)
        print(json.dumps(result))


def save_json(path, result, lines) -> None:
    """Also write ``result`` (plus the machine it ran on) to ``path``, when one is given."""
    if path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps({**result, "machine": machine()}, indent=2))
        lines.append(f"  wrote {p}")


def machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
