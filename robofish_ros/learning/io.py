"""Policy and checkpoint files: torch state dicts written atomically, with a JSON sidecar.

A crash never leaves half a file: each file is written to a temp file in the same folder and
renamed over the old one. Loading uses ``torch.load(weights_only=True)`` (no pickled code runs)
and checks the sidecar's dims and task against what the caller needs, naming any mismatch.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch


def _atomic_write(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save(path: str | Path, state: dict, sidecar: dict) -> Path:
    path = Path(path)
    _atomic_write(path, lambda f: torch.save(state, f))
    _atomic_write(Path(str(path) + ".json"), lambda f: f.write(json.dumps(sidecar, indent=2, default=_plain).encode()))
    return path


def save_arrays(path: str | Path, **arrays) -> Path:
    path = Path(path)
    _atomic_write(path, lambda f: np.savez(f, **arrays))
    return path


def load_arrays(path: str | Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _plain(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_sidecar(path: str | Path, obs_dim: int | None = None, act_dim: int | None = None,
                 task: str | None = None, algo: tuple[str, ...] | None = None) -> dict:
    path = Path(path)
    side_path = Path(str(path) + ".json")
    if not path.is_file() or not side_path.is_file():
        raise FileNotFoundError(f"policy file {path} or its sidecar {side_path.name} is missing")
    try:
        side = json.loads(side_path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{side_path}: not valid JSON ({e})") from None
    if not isinstance(side, dict):
        raise ValueError(f"{side_path}: expected a JSON object")
    for key in ("obs_dim", "act_dim"):
        if not isinstance(side.get(key), int) or side[key] < 1:
            raise ValueError(f"{side_path}: '{key}' must be a positive whole number, got {side.get(key)!r}")
    if algo is not None and side.get("algo") not in algo:
        raise ValueError(f"{path}: sidecar says algo {side.get('algo')!r}, expected one of {algo}")
    for key, want in (("obs_dim", obs_dim), ("act_dim", act_dim), ("task", task)):
        if want is not None and side.get(key) != want:
            raise ValueError(f"{path}: policy has {key} = {side.get(key)!r} but {want!r} is required")
    return side


def load_state(path: str | Path) -> dict:
    try:
        return torch.load(Path(path), map_location="cpu", weights_only=True)
    except Exception as e:  # corrupt or foreign file: say which
        raise ValueError(f"{path}: not a loadable torch state dict ({type(e).__name__}: {e})") from None


def code_version() -> str:
    """git describe of the source tree, or the package version when not in a checkout."""
    from .. import __version__
    try:
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(["git", "-C", str(root), "describe", "--always", "--dirty"], capture_output=True,
                             text=True, timeout=5)
        if out.returncode == 0 and out.stdout.strip():
            return f"{__version__}+{out.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        pass
    return __version__


def command_line() -> str:
    return " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])
