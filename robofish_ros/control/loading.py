"""Where policies come from: ``builtin:NAME`` (shipped in ``robofish_ros/policies/``), ``pid``, or a file path."""

from __future__ import annotations

from pathlib import Path

from ..core import config as _config
from ..core.task_names import TASKS
from . import policy_file as pf
from .pid import PIDCPGPolicy
from .policy import NetPolicy

POLICY_DIR = Path(__file__).resolve().parents[1] / "policies"
BUILTINS = ("td3-target", "td3-obstacle", "td3-station", "ddpg-target", "ppo-target", "td3nocpg-target", "td3-target-current",
            "ddpg-target-current", "ppo-target-current", "td3nocpg-target-current", "pid")


def default_policy_spec(task: str, direct: bool = False) -> str:
    """The shipped policy for a task: ``builtin:td3-TASK``, or ``builtin:td3nocpg-target`` for direct joint drive."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; choose one of {', '.join(TASKS)}")
    if direct:
        if task != "target":
            raise ValueError(f"no shipped direct-drive (no CPG) policy for task {task!r}; only for 'target'")
        return "builtin:td3nocpg-target"
    return f"builtin:td3-{task}"


def resolve_path(spec: str) -> Path:
    """``builtin:NAME`` -> the shipped file; anything else is a path."""
    if spec.startswith("builtin:"):
        name = spec.split(":", 1)[1]
        if name not in BUILTINS:
            import difflib
            near = difflib.get_close_matches(name, BUILTINS, n=1, cutoff=0.6)
            raise ValueError(f"unknown builtin policy {name!r}" + (f" (did you mean builtin:{near[0]}?)" if near else "")
                             + f"; choose one of {', '.join(BUILTINS)}")
        path = POLICY_DIR / f"{name}{pf.SUFFIX}"
        if not path.is_file():
            raise FileNotFoundError(f"builtin policy {name!r} is not shipped in this install ({path} missing)")
        return path
    return Path(spec).expanduser()


def load_net(path: str | Path, name: str | None = None) -> NetPolicy:
    """The actor of a policy file, checked against its sidecar (algo, dims, tensor shapes)."""
    path = Path(path)
    tensors, side = pf.read(path, algo=pf.ALGOS)
    layers = pf.actor_layers(tensors, side, path)
    task = side.get("task")
    if task is not None and task not in TASKS:
        raise pf.PolicyFileError(f"{pf.sidecar_path(path)}: unknown task {task!r} (expected one of {', '.join(TASKS)})")
    return NetPolicy(layers, pf.SQUASHED[side["algo"]], name=name or path.stem, task=task,
                     direct=bool(side.get("direct", False)), frequency=bool(side.get("frequency", False)), meta=side)


def load_policy(spec: str | Path, task: str | None = None, cfg: _config.Config | None = None):
    """A ready policy from ``builtin:NAME``, ``pid`` / ``builtin:pid``, or a policy file path (no torch needed).

    ``task``: refuse a policy trained for another task. ``cfg``: the configuration the PID reads
    (lambda_max, control period); default: ``config/``.
    """
    spec = str(spec)
    if spec in ("builtin:pid", "pid"):
        pol = PIDCPGPolicy(cfg)
    else:
        path = resolve_path(spec)
        if not spec.startswith("builtin:") and not path.exists():
            import difflib
            near = [spec] if spec in BUILTINS else difflib.get_close_matches(spec, BUILTINS, n=1, cutoff=0.75)
            if near:
                raise FileNotFoundError(f"policy file {spec} not found; did you mean builtin:{near[0]}? (shipped "
                                        "policies are named builtin:NAME)")
            raise FileNotFoundError(f"policy file {spec} not found (a policy is builtin:NAME, with NAME one of "
                                    f"{', '.join(BUILTINS)}, or a NAME{pf.SUFFIX} file with its sidecar)")
        pol = load_net(path, name=spec.split(":", 1)[1] if spec.startswith("builtin:") else None)
    if task is not None and pol.task not in (None, task):
        raise ValueError(f"policy {spec} was trained for task {pol.task!r}, not {task!r}")
    return pol
