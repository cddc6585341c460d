"""Atomic writes and strict-JSON values, shared by every layer above.

A crash never leaves half a file: :func:`atomic_write` writes to a temp file in the same folder
and renames it over the target.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np


def atomic_write(path: str | Path, write) -> Path:
    """Call ``write(binary_file)`` on a temp file next to ``path``, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a written file gets the usual permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def json_safe(o):
    """NaN/inf -> None and numpy scalars/arrays -> Python values, so a JSON line is strict JSON."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if hasattr(o, "item"):
        return json_safe(o.item())
    return o


def json_default(o):
    """``json.dumps(default=...)`` for numpy values; keeps NaN/inf (Python's json reads them back)."""
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
