"""The policy file format: weights in safetensors, provenance in a JSON sidecar. No pickle.

A policy is two files side by side::

    NAME.safetensors        the tensors, float32, named "<net>.<parameter>"
    NAME.safetensors.json   the sidecar: the weights file's name plus ".json"

Tensors (the trainer's state dicts, flattened with ``.``):

=====================  ==========================================================================
``actor.K.weight``     actor layer K, shape (out, in); K = 0, 2, 4 (Linear layers of the torch
``actor.K.bias``       ``nn.Sequential``), ReLU between layers; output tanh (TD3, DDPG) or linear
                       (PPO), then clipped to [-1, 1]. The first layer's ``in`` is ``obs_dim``,
                       the last layer's ``out`` is ``act_dim``.
``q1.*``, ``q2.*``     TD3/DDPG critics (``q2`` only with twin critics) -- kept for fine-tuning
``critic.*``           PPO value network;  ``log_std``: PPO's state-independent log std
=====================  ==========================================================================

Sidecar keys (all written by training, all kept by :func:`write` and by ``robofish
convert-policy``): ``algo`` (td3, ddpg, ppo), ``obs_dim``, ``act_dim`` (positive integers),
``task`` (target, obstacle, station), ``direct`` (true: joint commands, no CPG), ``name``,
``seed``, ``config`` (the agent's hyperparameters), ``normalisation``, ``config_hash``,
``command`` (the training command line), ``code_version``, ``train_args``, ``validation``;
optional ``note``, ``command_run``, ``converted_from``.

The safetensors header carries ``{"format": "robofish_ros-policy-1"}`` as its metadata. Reading
never executes anything from the file. A torch ``.pt`` file (a pickle, even when loaded with
``weights_only=True``) is recognised and refused with the command that converts it.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from ..files.atomic import atomic_write, json_default, json_safe

FORMAT = "robofish_ros-policy-1"
SUFFIX = ".safetensors"
ALGOS = ("td3", "ddpg", "ppo")
SQUASHED = {"td3": True, "ddpg": True, "ppo": False}  # actor output layer: tanh, or linear + clip


class PolicyFileError(ValueError):
    """A policy file (or its sidecar) is missing a piece, malformed, or does not fit what is asked."""


def sidecar_path(path: str | Path) -> Path:
    return Path(str(path) + ".json")


def convert_hint(path: str | Path) -> str:
    p = Path(path)
    return f"robofish convert-policy {p} {p.with_suffix(SUFFIX)}"


def sniff(path: str | Path) -> str:
    """What a file holds, from its first bytes: ``"safetensors"``, ``"torch"`` (zip or pickle) or ``"unknown"``."""
    with open(path, "rb") as f:
        head = f.read(9)
    if head[:4] == b"PK\x03\x04" or head[:1] == b"\x80":  # torch.save: zip archive, or a bare pickle
        return "torch"
    if len(head) == 9 and head[8:9] == b"{":
        (n,) = struct.unpack("<Q", head[:8])
        if 1 < n < (1 << 27):
            return "safetensors"
    return "unknown"


def write(path: str | Path, tensors: dict[str, np.ndarray], sidecar: dict) -> Path:
    """Write ``path`` (safetensors) and its sidecar, each atomically; weights first."""
    from safetensors.numpy import save

    path = Path(path)
    arrays = {k: np.ascontiguousarray(v) for k, v in tensors.items()}
    data = save(arrays, metadata={"format": FORMAT})
    atomic_write(path, lambda f: f.write(data))
    side = json.dumps(json_safe(json.loads(json.dumps(sidecar, default=json_default))), indent=2, allow_nan=False)
    atomic_write(sidecar_path(path), lambda f: f.write(side.encode()))  # strict JSON: NaN/inf -> null
    return path


def check_file(path: str | Path) -> Path:
    """The weights file exists, is a file, and holds safetensors (a torch file gets the conversion command)."""
    path = Path(path)
    if path.is_dir():
        inside = path / ("policy" + SUFFIX)
        hint = f"; did you mean {inside}?" if inside.is_file() else ""
        raise PolicyFileError(f"{path} is a directory, not a policy file (expected NAME{SUFFIX} with its "
                              f"NAME{SUFFIX}.json sidecar){hint}")
    if not path.is_file():
        raise FileNotFoundError(f"policy file {path} not found")
    kind = sniff(path)
    if kind == "torch":
        raise PolicyFileError(f"{path} is a torch (pickle) policy file; robofish_ros reads policies as safetensors "
                              f"only. Convert it once with: {convert_hint(path)}")
    if kind != "safetensors":
        raise PolicyFileError(f"{path} is not a safetensors policy file (its first bytes are no safetensors header; "
                              f"expected NAME{SUFFIX} written by robofish train or robofish convert-policy)")
    return path


def read_sidecar(path: str | Path, obs_dim: int | None = None, act_dim: int | None = None,
                 task: str | None = None, algo: tuple[str, ...] | None = None) -> dict:
    """The sidecar of ``path``, checked: valid JSON object, positive integer dims, and what the caller requires."""
    path = Path(path)
    side_path = sidecar_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {path} not found")
    if not side_path.is_file():
        raise FileNotFoundError(f"policy file {path} has no sidecar {side_path.name} (it says which algorithm, "
                                "task and dimensions the weights are for)")
    try:
        side = json.loads(side_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise PolicyFileError(f"{side_path}: not valid JSON ({e})") from None
    if not isinstance(side, dict):
        raise PolicyFileError(f"{side_path}: expected a JSON object")
    for key in ("obs_dim", "act_dim"):
        v = side.get(key)
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise PolicyFileError(f"{side_path}: '{key}' must be a positive whole number, got {v!r}")
    if algo is not None and side.get("algo") not in algo:
        raise PolicyFileError(f"{path}: sidecar says algo {side.get('algo')!r}, expected one of {algo}")
    for key, want in (("obs_dim", obs_dim), ("act_dim", act_dim), ("task", task)):
        if want is not None and side.get(key) != want:
            raise PolicyFileError(f"{path}: policy has {key} = {side.get(key)!r} but {want!r} is required")
    return side


def read_tensors(path: str | Path) -> dict[str, np.ndarray]:
    """Every tensor of a safetensors file as a numpy array (no code runs; a torch file is refused)."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    path = check_file(path)
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError, TypeError) as e:
        raise PolicyFileError(f"{path}: not a readable safetensors file ({type(e).__name__}: {e})") from None


def read(path: str | Path, **required) -> tuple[dict[str, np.ndarray], dict]:
    """Tensors and checked sidecar of a policy file. ``required``: obs_dim, act_dim, task, algo (see :func:`read_sidecar`)."""
    path = check_file(path)
    side = read_sidecar(path, **required)
    return read_tensors(path), side


def actor_layers(tensors: dict[str, np.ndarray], side: dict, path: str | Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The actor's (W, b) float32 pairs in order, checked against each other and the sidecar's dims."""
    idx = sorted({int(k.split(".")[1]) for k in tensors
                  if k.startswith("actor.") and k.count(".") == 2 and k.split(".")[1].isdigit()})
    if not idx:
        raise PolicyFileError(f"{path}: no actor tensors (expected actor.K.weight and actor.K.bias)")
    layers = []
    width = side["obs_dim"]
    for k in idx:
        W, b = tensors.get(f"actor.{k}.weight"), tensors.get(f"actor.{k}.bias")
        if W is None or b is None:
            raise PolicyFileError(f"{path}: actor layer {k} lacks its {'weight' if W is None else 'bias'}")
        for nm, t in (("weight", W), ("bias", b)):
            if t.dtype != np.float32:
                raise PolicyFileError(f"{path}: actor.{k}.{nm} is {t.dtype}, expected float32")
            if not np.all(np.isfinite(t)):
                raise PolicyFileError(f"{path}: actor.{k}.{nm} holds NaN or inf")
        if W.ndim != 2 or b.ndim != 1 or b.shape[0] != W.shape[0]:
            raise PolicyFileError(f"{path}: actor layer {k} has weight {tuple(W.shape)} and bias {tuple(b.shape)}; "
                                  "expected (out, in) and (out,)")
        if W.shape[1] != width:
            what = f"the sidecar's obs_dim = {width}" if not layers else f"the previous layer's {width} outputs"
            raise PolicyFileError(f"{path}: actor layer {k} takes {W.shape[1]} inputs but {what}")
        layers.append((np.ascontiguousarray(W, np.float32), np.ascontiguousarray(b, np.float32)))
        width = W.shape[0]
    if width != side["act_dim"]:
        raise PolicyFileError(f"{path}: the actor gives {width} actions but the sidecar says act_dim = {side['act_dim']}")
    return layers
