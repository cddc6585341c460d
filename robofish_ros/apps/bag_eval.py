"""``robofish bag-eval BAG``: the evaluation metrics of every episode in a bag, from the bag alone.

What it measures and how (each fish's episodes, put back into the model's state and measured with
``robofish evaluate``'s functions) is :mod:`.bag_metrics`; this is its command line.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..bag import BagError
from ..evaluation.evaluate import episode_lines, summary_lines, write_episodes
from .bag_metrics import evaluate_bag, evaluate_bag_all, fish_namespaces, plot_result, read_bag, states_of
from .output import emit, json_safe

__all__ = ["command", "evaluate_bag", "evaluate_bag_all", "fish_namespaces", "plot_result", "read_bag", "states_of"]


def command(a) -> int:
    try:
        runs = evaluate_bag_all(a.bag, strict=getattr(a, "strict", False))
    except BagError as e:
        emit({"error": str(e)}, a.json, [f"bag-eval: {e}"])
        return 2
    lines, out = [], {}
    for name, (res, s) in runs.items():
        lines += (episode_lines(res) if a.list else []) + summary_lines(s)
        if a.plot:
            png = Path(a.plot) if len(runs) == 1 else Path(a.plot).with_name(f"{Path(a.plot).stem}-{name}.png")
            lines.append(f"  figure {plot_result(res, png, f'{res.policy} (from {Path(a.bag).name})')}")
        if a.out:
            d = Path(a.out) if len(runs) == 1 else Path(a.out) / name
            d.mkdir(parents=True, exist_ok=True)
            write_episodes(d / "episodes.csv", res.episodes)
            tmp = d / "summary.json.tmp"
            tmp.write_text(json.dumps(json_safe(s), indent=2))
            tmp.replace(d / "summary.json")
            lines.append(f"  wrote {d / 'episodes.csv'} and {d / 'summary.json'}")
        out[name] = s
    for d in next(iter(runs.values()))[1]["damaged_chunks"]:
        lines.append(f"  skipped: {d['file']}: {d['where']} (log times {d['start_ns']} to "
                     f"{d['end_ns']} ns, its messages lost): {d['reason']}")
    missing = next(iter(runs.values()))[1]["episodes_missing"]
    if missing:
        lines.append(f"  partial: {len(missing)} episode(s) not complete in the bag: "
                     + "; ".join(f"{m['episode']} ({m['reason']})" for m in missing))
    emit(json_safe(out[next(iter(out))] if len(out) == 1 else {"protocols": out}), a.json, lines)
    return 0
