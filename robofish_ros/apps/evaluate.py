"""``robofish evaluate``: run a policy on a protocol, print it, write ``episodes.csv`` and ``summary.json``."""

from __future__ import annotations

import json
from pathlib import Path

from ..evaluation.evaluate import episode_lines, evaluate, summary_lines, write_episodes
from .output import emit, json_safe


def evaluate_cli(protocol, policy_spec, episodes, seed, out, progress=True, plot=None, per_episode=False):
    res, s = evaluate(protocol, policy_spec, episodes, seed, progress)
    s["policy"] = policy_spec
    lines = (episode_lines(res) if per_episode else []) + summary_lines(s)
    if plot:
        from ..evaluation import figures
        fig = {"target": figures.target_trajectories, "random-start": figures.target_trajectories}.get(protocol)
        if fig is not None:
            p = fig(res, plot, f"{policy_spec}, {protocol} seed {seed}")
        elif res.protocol.task == "obstacle":
            p = figures.circle_scenes(res, plot, f"{policy_spec}, {protocol} seed {seed}") if protocol == "circle" \
                else figures.obstacle_scenes(res, plot, f"{policy_spec}, {protocol} seed {seed}")
        else:
            p = figures.station_figure(res, res, plot)
        s["plot"] = str(p)
        lines.append(f"  figure {p}")
    if out:
        d = Path(out)
        write_episodes(d / "episodes.csv", res.episodes)
        (d / "summary.json").write_text(json.dumps(json_safe(s), indent=2))
        lines.append(f"  wrote {d / 'episodes.csv'} and {d / 'summary.json'}")
    return s, lines


def command(a) -> int:
    r, lines = evaluate_cli(a.protocol, a.policy, a.episodes, a.seed, a.out, progress=not a.no_progress,
                            plot=a.plot, per_episode=a.list)
    emit(json_safe(r), a.json, lines)
    return 0
