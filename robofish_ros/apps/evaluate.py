"""``robofish evaluate``: run a policy on a protocol, print it, write ``episodes.csv`` and ``summary.json``.

The default policy is the shipped one of the protocol's task (target, random-start ->
``builtin:td3-target``; circle, rect -> ``builtin:td3-obstacle``; constant, gust ->
``builtin:td3-station``). ``--out`` is claimed as a run folder (:mod:`robofish_ros.files.rundir`):
a folder holding another run or foreign files is refused unless ``--force``. Every argument and
the policy are checked before any episode runs. The files are written before the figure, so
Ctrl-C during the plot keeps them (exit 130); Ctrl-C while the episodes run writes nothing (they
run as one batch and none is measured before all end).
"""

from __future__ import annotations

from pathlib import Path

from ..control import default_policy_spec
from ..files.rundir import claim
from ..core import config as _config
from ..evaluation import runner
from ..evaluation.evaluate import episode_lines, prepare, summary_lines, write_episodes
from ..core.protocols import TASK_OF
from .output import emit, interrupt_code, json_safe, save_figure, write_json


def plot_evaluation(res, path, title: str) -> Path:
    """The protocol's figure, written atomically to ``path``."""
    from ..evaluation import figures
    protocol = res.protocol.name
    if protocol in ("target", "random-start"):
        draw = lambda p: figures.target_trajectories(res, p, title)  # noqa: E731
    elif res.protocol.task == "obstacle":
        fig = figures.circle_scenes if protocol == "circle" else figures.obstacle_scenes
        draw = lambda p: fig(res, p, title)  # noqa: E731
    else:
        draw = lambda p: figures.station_figure(res, res, p)  # noqa: E731
    return save_figure(draw, path)


def evaluate_cli(protocol, policy_spec, episodes, seed, out, progress=True, plot=None, per_episode=False,
                 force=False, cfg=None):
    """Run and write; returns (summary, lines, exit status). Interrupted: status 130/143, ``summary['interrupted']``."""
    cfg = cfg if cfg is not None else _config.default()
    policy_spec = policy_spec or default_policy_spec(TASK_OF[protocol])
    pr, pol = prepare(protocol, policy_spec, episodes, seed, cfg)  # every check before any work
    rd = claim(out, "evaluate", force=force) if out else None
    lines = list(rd.notes) if rd else []
    s: dict = {"protocol": protocol, "seed": seed, "policy": policy_spec, "episodes": len(pr)}
    status = "failed"
    try:
        try:
            res = runner.run(pol, pr, cfg, progress=progress)
        except KeyboardInterrupt as e:
            code, name = interrupt_code(e)
            s.update(interrupted=name, error=f"interrupted ({name}) while the {len(pr)} episodes ran (one batch: none "
                     "is measured before all end); nothing written")
            lines.append(f"evaluate: {s['error']}")
            return s, lines, code
        s = runner.summarize(res, cfg)
        s["policy"] = policy_spec
        lines += (episode_lines(res) if per_episode else []) + summary_lines(s)
        if out:
            d = Path(out)
            write_episodes(d / "episodes.csv", res.episodes)
            write_json(d / "summary.json", s)
            s["files"] = [str(d / "episodes.csv"), str(d / "summary.json")]
            lines.append(f"  wrote {d / 'episodes.csv'} and {d / 'summary.json'}")
        if plot:
            try:
                p = plot_evaluation(res, plot, f"{policy_spec}, {protocol} seed {seed}")
            except KeyboardInterrupt as e:
                code, name = interrupt_code(e)
                kept = f"; {' and '.join(s['files'])} are written" if out else ""
                s.update(interrupted=name, error=f"interrupted ({name}) while drawing {plot}: no figure{kept}")
                lines.append(f"evaluate: {s['error']}")
                return s, lines, code
            s["plot"] = str(p)
            lines.append(f"  figure {p}")
        status = "finished"
        return s, lines, 0
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        if rd is not None:
            rd.release("interrupted" if s.get("interrupted") else status)


def command(a) -> int:
    r, lines, code = evaluate_cli(a.protocol, a.policy, a.episodes, a.seed, a.out, progress=not a.no_progress,
                                  plot=a.plot, per_episode=a.list, force=getattr(a, "force", False))
    emit(json_safe(r), a.json, lines)
    return code
