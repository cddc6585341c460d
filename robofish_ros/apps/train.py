"""``robofish train``: the trainer of :mod:`robofish_ros.learning.train`, validated by the evaluation layer.

Exit status: 0 when the run ends by itself (episodes, time budget, stop score, early stop), 130
(SIGINT) / 143 (SIGTERM) when it was interrupted -- the checkpoint is written then and
``--resume`` continues it -- and 2 for a refused argument, folder or config. Only files that exist
are named.
"""

from __future__ import annotations

from dataclasses import fields

from ..learning.train import TrainArgs
from .output import emit, json_safe
from .training import train

__all__ = ["TrainArgs", "command", "train"]


def args_from_cli(a) -> TrainArgs:
    """The run's TrainArgs from ``robofish train``'s parsed flags (each field's flag: learning.config.setting),
    with the fields the user gave named in ``given``."""
    given_flags = set(getattr(a, "_given", ()))
    values, given = {}, set()
    for f in fields(TrainArgs):
        m = f.metadata
        if not m.get("flag"):
            continue
        dest = m["flag"].lstrip("-").replace("-", "_")
        switch = m["kind"] in ("switch", "flag")
        v = getattr(a, dest, False if switch else f.default)
        values[f.name] = (not v) if m["kind"] == "switch" else v
        if dest in given_flags:
            given.add(f.name)
    if a.seeds is not None and "seed" in given:
        raise ValueError("give --seed S (one run) or --seeds S1,S2,... (a batched K-seed run), not both")
    values["seeds"] = tuple(a.seeds) if a.seeds is not None and len(a.seeds) > 1 else None
    values["seed"] = a.seeds[0] if a.seeds is not None else a.seed
    return TrainArgs(**values, progress=not a.no_progress, given=tuple(sorted(given)))


def summary_lines(r: dict) -> list[str]:
    if r.get("per_seed"):
        lines = [f"train {r['algo']} on {r['task']}: {len(r['seeds'])} seeds as one batched run, {r['updates']:,} "
                 f"updates in {r['wall_s']:.0f} s ({r['stop_reason']})"]
        for s in r["per_seed"]:
            t95 = s["first_time_to_score_s"].get("0.95")
            lines.append(f"  seed {s['seed']}: {s['episodes']} episodes, best {_score(s['best_validation_score'])}"
                         + (f", 95 % at {t95:.0f} s" if t95 is not None else "") + f" ({s['stop_reason']}); "
                         + (s["policy"] or s["last"] or "nothing written"))
        return lines + [f"  note: {n}" for n in r.get("notes", [])]
    best = r["best_validation_score"]
    best_s = "none yet" if best is None or best != best or best in (float("inf"), float("-inf")) else f"{best:.3f}"
    lines = [f"train {r['algo']} on {r['task']}: {r['episodes']} episodes, {r['env_steps']:,} transitions, "
             f"{r['updates']:,} updates in {r['wall_s']:.0f} s ({r['stop_reason']})",
             f"  best validation score {best_s}"]
    files = [(k, r.get(k)) for k in ("policy", "last", "checkpoint")]
    have = [f"{k} {v}" for k, v in files if v]
    if have:
        lines.append("  " + "; ".join(have))
    lines += [f"  note: {n}" for n in r.get("notes", [])]
    return lines


def _score(v) -> str:
    return "none yet" if v is None or v != v or v in (float("inf"), float("-inf")) else f"{v:.3f}"


def command(a) -> int:
    r = train(args_from_cli(a))
    if r["interrupted"]:
        r["error"] = f"interrupted ({r['interrupted']})" + ("; checkpoint written, continue with --resume"
                                                           if r.get("checkpoint") else "; nothing written")
    emit(json_safe(r), a.json, summary_lines(r))
    if r["interrupted"]:
        return 143 if r["interrupted"] == "SIGTERM" else 130
    return 0
