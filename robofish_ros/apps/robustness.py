"""``robofish robustness``: every shipped controller on a benchmark under changes it was not
trained on, paired against its own unperturbed run (:mod:`robofish_ros.evaluation.robustness`).

    robofish robustness --save reports/robustness.json --plot reports/figures/robustness.png

prints one line per run as it finishes, then the table. ``--save`` writes the JSON that
``robofish report`` renders (its "Robustness" section); ``--plot`` the figure. Every policy,
perturbed configuration and protocol is checked before the first episode runs; the files are
written only once every run has finished (an interrupted table writes nothing).
"""

from __future__ import annotations

import math
import shlex
import sys
from pathlib import Path

from ..core import config as _config
from ..evaluation import figures
from ..evaluation import robustness
from .output import emit, interrupt_code, json_safe, save_figure, write_json


def _controllers(specs) -> list[tuple[str, str]]:
    if not specs:
        return list(robustness.CONTROLLERS)
    names = {**{spec: label for label, spec in robustness.CONTROLLERS}, **robustness.OTHER_NAMES}
    names.update({spec.replace("builtin:", ""): label for spec, label in list(names.items())})
    return [(names.get(s, s), s) for s in specs]


def _cell(r) -> str:
    if r is None:
        return "-"
    if "not_applicable" in r:
        return "n/a" + " " * 10
    a = r["arrival_median_s"]
    s = f"{100 * r['success_rate']:5.1f} % {'-' if not math.isfinite(a) else format(a, '5.1f')} s"
    return s + (f" p={r['mcnemar_exact_p']:<7.2g}" if "mcnemar_exact_p" in r else " " * 10)


def table_lines(t: dict) -> list[str]:
    ctrls = [c["name"] for c in t["controllers"]]
    rows = {(r["controller"], r["perturbation"]): r for r in t["rows"]}
    order = [("nominal", "nominal")] + [(p["name"], p["label"]) for p in t["perturbations"]]
    w = 28
    out = [f"robustness on {t['protocol']} (seed {t['seed']}, {t['episodes']} episodes): success %, median arrival "
           "over successes, McNemar exact p against the nominal run",
           f"  {'':<34}" + "".join(f"{c:>{w}}" for c in ctrls)]
    for name, label in order:
        out.append(f"  {label:<34}" + "".join(f"{_cell(rows.get((c, name))):>{w}}" for c in ctrls))
    return out


def command_line(a) -> str:
    """The command that regenerates this table (recorded in the JSON)."""
    parts = ["robofish", "robustness", "--protocol", a.protocol, "--seed", str(a.seed)]
    if a.episodes:
        parts += ["--episodes", str(a.episodes)]
    for flag, vals in (("--policy", a.policy), ("--perturbations", a.perturbations)):
        if vals:
            parts += [flag, *vals]
    for flag, val in (("--save", a.save), ("--plot", a.plot)):
        if val:
            parts += [flag, str(val)]
    return " ".join(shlex.quote(x) for x in parts)


def command(a) -> int:
    cfg = _config.default()
    perts = robustness.by_name(a.perturbations) if a.perturbations else list(robustness.PERTURBATIONS)
    log = (lambda line: print(line, file=sys.stderr, flush=True)) if not a.no_progress else None
    try:
        t = robustness.run_table(_controllers(a.policy), a.protocol, a.seed, a.episodes, perts, cfg, log=log)
    except KeyboardInterrupt as e:
        code, name = interrupt_code(e)
        r = {"error": f"interrupted ({name}) before every run finished; nothing written", "interrupted": name}
        emit(r, a.json, [f"robustness: {r['error']}"])
        return code
    t["command"] = command_line(a)
    lines = table_lines(t)
    if a.plot:
        p = save_figure(lambda tmp: figures.robustness_figure(t, tmp), a.plot)
        if a.save:
            try:
                t["figure"] = str(Path(p).resolve().relative_to(Path(a.save).resolve().parent))
            except ValueError:
                t["figure"] = str(p)
        lines.append(f"  wrote {p}")
    if a.save:
        write_json(a.save, t)
        lines.append(f"  wrote {a.save}")
    emit(json_safe(t), a.json, lines)
    return 0
