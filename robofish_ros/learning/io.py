"""Policy and checkpoint files of the torch agents.

Policies (``save``/``load_state``) are safetensors + JSON sidecar, the format of
:mod:`robofish_ros.control.policy_file`: the state dicts are flattened to ``<net>.<parameter>``
tensors. Checkpoints (``save_torch``: optimisers, generator states -- what ``--resume`` needs)
stay torch files inside the learning layer. Every write is atomic. Loading a torch file uses
``torch.load(weights_only=True)`` (no pickled code runs), so policies saved as ``.pt`` before the
safetensors format stay readable here (``robofish convert-policy`` converts them); sidecars are
checked against the dims and task the caller needs, naming any mismatch.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from ..control import policy_file as pf
from ..files.atomic import atomic_write, json_default, json_safe
from ..control.policy_file import read_sidecar  # noqa: F401  (re-exported: the agents' loaders call io.read_sidecar)


def flatten(state: dict) -> dict[str, np.ndarray]:
    """``{"actor": {"0.weight": t}, "log_std": t}`` -> ``{"actor.0.weight": a, "log_std": a}`` (numpy, same dtype)."""
    out = {}
    for k, v in state.items():
        if isinstance(v, dict):
            for kk, t in v.items():
                if not isinstance(t, torch.Tensor):
                    raise ValueError(f"state entry {k}.{kk} is a {type(t).__name__}, not a tensor")
                out[f"{k}.{kk}"] = t.detach().cpu().numpy()
        elif isinstance(v, torch.Tensor):
            out[k] = v.detach().cpu().numpy()
        else:
            raise ValueError(f"state entry {k} is a {type(v).__name__}, not a tensor or a state dict")
    return out


def unflatten(tensors: dict[str, np.ndarray]) -> dict:
    state: dict = {}
    for k, a in tensors.items():
        t = torch.from_numpy(np.array(a))
        if "." in k:
            net, rest = k.split(".", 1)
            state.setdefault(net, {})[rest] = t
        else:
            state[k] = t
    return state


def save(path: str | Path, state: dict, sidecar: dict) -> Path:
    """A policy file: safetensors weights + JSON sidecar (see :mod:`robofish_ros.control.policy_file`)."""
    return pf.write(path, flatten(state), sidecar)


def save_torch(path: str | Path, state: dict, sidecar: dict) -> Path:
    """A training checkpoint: a torch file (optimiser and generator states included) + JSON sidecar."""
    path = Path(path)
    side = json.dumps(json_safe(json.loads(json.dumps(sidecar, default=json_default))), indent=2, allow_nan=False)
    atomic_write(path, lambda f: torch.save(state, f))
    atomic_write(pf.sidecar_path(path), lambda f: f.write(side.encode()))  # strict JSON: NaN/inf -> null
    return path


def save_arrays(path: str | Path, **arrays) -> Path:
    return atomic_write(path, lambda f: np.savez(f, **arrays))


def load_arrays(path: str | Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def load_state(path: str | Path) -> dict:
    """The state dicts of a policy (safetensors) or checkpoint / old policy (torch, ``weights_only=True``)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a folder, not a policy or checkpoint file")
    if path.is_file() and pf.sniff(path) == "safetensors":
        return unflatten(pf.read_tensors(path))
    if path.is_file() and pf.sniff(path) != "torch":
        raise ValueError(f"{path}: not a loadable torch state dict (its first bytes are neither a zip archive nor a "
                         "pickle: not a file torch wrote)")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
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
