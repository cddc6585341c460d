"""``robofish convert-policy OLD.pt [NEW.safetensors]``: a torch policy file -> the safetensors policy format.

Reads ``OLD.pt`` with ``torch.load(weights_only=True)`` (no pickled code runs) and its sidecar
``OLD.pt.json``, writes every tensor (actor and critics, so fine-tuning still works) to
``NEW.safetensors`` and the sidecar, with all its keys plus ``converted_from``, to
``NEW.safetensors.json``; then loads the new file through :mod:`robofish_ros.control` and checks
that its actor gives bit-identical actions to the torch agent's numpy actor.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..control import load_net
from ..control import policy_file as pf
from .output import emit


def convert(src: str | Path, dst: str | Path | None = None, force: bool = False) -> dict:
    from ..learning import io
    from ..learning.policies import from_agent, load_agent

    src = Path(src)
    dst = Path(dst) if dst else src.with_suffix(pf.SUFFIX)
    if src.is_dir():
        inside = [p.name for p in sorted(src.glob("*.pt"))]
        hint = f"; it holds {', '.join(inside[:3])}" if inside else ""
        raise ValueError(f"{src} is a folder, not a policy file (give OLD.pt, with its OLD.pt.json beside it){hint}")
    if not src.is_file():
        raise FileNotFoundError(f"policy file {src} not found")
    kind = pf.sniff(src)
    if kind == "safetensors":
        raise ValueError(f"{src} is already a safetensors policy file; nothing to convert")
    if kind != "torch":
        raise ValueError(f"{src} is not a torch policy file (its first bytes are neither a zip archive nor a pickle; "
                         "convert-policy reads the .pt files robofish train wrote before the safetensors format)")
    if dst.exists() and dst.resolve() == src.resolve():
        raise ValueError(f"convert-policy: the output {dst} would overwrite its input")
    if dst.is_dir():
        raise ValueError(f"convert-policy: the output {dst} is a folder; give a file name ending in {pf.SUFFIX}")
    if dst.suffix != pf.SUFFIX:
        raise ValueError(f"convert-policy: the output {dst} must end in {pf.SUFFIX}")
    for p in (dst, pf.sidecar_path(dst)):
        if p.exists() and not force:
            raise ValueError(f"convert-policy: {p} exists; remove it, give another name, or pass --force to replace it")
    side = pf.read_sidecar(src)
    if "train_state" in side or "n_updates" in side:
        raise ValueError(f"{src} is a training checkpoint (optimisers, generators), not a policy; convert the run's "
                         "policy.pt or last.pt, or continue training with --resume")
    agent = load_agent(src)  # weights_only=True, checked against the sidecar's network
    tensors = io.flatten(io.load_state(src))
    pf.write(dst, tensors, {**side, "converted_from": src.name})
    new = load_net(dst)
    old = from_agent(agent)
    obs = np.random.default_rng(0).standard_normal((64, new.obs_dim)).astype(np.float32)
    if not np.array_equal(new.act(obs, {}), old.act(obs, {})):
        raise ValueError(f"convert-policy: {dst} does not reproduce {src}'s actions (not written correctly)")
    return {"source": str(src), "policy": str(dst), "sidecar": str(pf.sidecar_path(dst)), "tensors": len(tensors),
            "algo": side.get("algo"), "task": side.get("task"), "obs_dim": new.obs_dim, "act_dim": new.act_dim}


def command(a) -> int:
    r = convert(a.source, a.dest, force=getattr(a, "force", False))
    lines = [f"convert-policy: {r['source']} -> {r['policy']} ({r['tensors']} tensors; {r['algo']}, task {r['task']}, "
             f"{r['obs_dim']} observations -> {r['act_dim']} actions; actions identical)",
             f"  sidecar {r['sidecar']}"]
    emit(r, a.json, lines)
    return 0
