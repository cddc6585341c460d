"""The evaluation metrics of every episode in a bag, from the bag alone: ``robofish bag-eval`` and
run_stack.py's summary run it (a library of the commands, never a command itself).

The bag holds the episode events (``episode/event``: scenario, noise seed, group, outcome), the
body state (``fish/state``) and the CPG side with its inputs (``cpg/state``) at every control
step, for each fish in its namespace (``/episode/event`` for a stack in the root namespace,
``/fish1/episode/event``, ... for several fish or a namespaced stack). Each fish's messages are
split into its episodes, and the episodes of all fish are measured together in the order of the
run's episode numbers, so a run of N fish gives the numbers of the same episodes run one by one. They are put back together into the model's state vector and measured with the same
functions as ``robofish evaluate`` (``evaluation.runner.result_from_states``), so the JSON keys
and the numbers are the same. An episode whose end is not in the bag (a killed run) is left out
and named; a bag without episodes is an error.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..bag import BagError, open_bag
from ..core import config as _config
from ..core.protocols import Protocol
from ..core.scenarios import Scenario
from ..core.sim import FishModel
from ..evaluation.runner import result_from_states, summarize
from ..nodes import wire


TOPIC_EVENT, TOPIC_FISH, TOPIC_CPG = "episode/event", "fish/state", "cpg/state"


def fish_namespaces(topics) -> list[str]:
    """The namespaces ('/' or '/fish1/', ...) of the fish whose episode events a bag holds."""
    suffix = "/" + TOPIC_EVENT
    return sorted(t[:-len(TOPIC_EVENT)] for t in topics if t == suffix or t.endswith(suffix))


def _runs(rows: list[list[float]]) -> list[list[list[float]]]:
    """Split a topic's messages (first entry t) into episodes at t == 0; keep the last of equal t."""
    runs: list[list[list[float]]] = []
    for r in rows:
        if r[0] == 0.0 or not runs:
            if runs and runs[-1] and runs[-1][-1][0] == 0.0 and len(runs[-1]) == 1:
                runs[-1] = [r]  # the same episode start published twice
                continue
            runs.append([r])
        elif r[0] == runs[-1][-1][0]:
            runs[-1][-1] = r
        else:
            runs[-1].append(r)
    return runs


def read_bag(path, strict: bool = False) -> dict:
    """Episodes of a bag: [{'start': ev, 'end': ev | None, 'fish': rows, 'cpg': rows}] of every fish, runs in
    the order they ran and each run's in its episode order, plus what was missing and the damaged chunks
    skipped (``strict``: a damaged chunk is one BagError instead)."""
    with open_bag(path, strict=strict) as b:
        spaces = fish_namespaces(b.info.topics)
        if not spaces:
            raise BagError(f"{path}: no episode start events on {TOPIC_EVENT} in any namespace "
                           "(is it a robofish_ros bag?)")
        parts = [_read_fish(b, path, ns) for ns in spaces]
        damage = list(b.damage)
    episodes = [e for p in parts for e in p["episodes"]]
    run_began: dict = {}  # each run's first start in any namespace: runs in the order they ran
    for e in episodes:
        run = str(e["start"].get("run"))
        run_began[run] = min(e["started_at"], run_began.get(run, e["started_at"]))
    episodes.sort(key=lambda e: (run_began[str(e["start"].get("run"))], str(e["start"].get("run")),
                                 e["start"]["episode"]))
    missing = [m for p in parts for m in p["missing"]] + _never_started(parts)
    return {"episodes": episodes, "missing": missing,
            "started": sum(p["started"] for p in parts), "fish": spaces, "damage": damage}


def _never_started(parts) -> list[dict]:
    """The episodes a run had (its start events say how many) whose start the bag never holds: a bag cut between
    one episode's end and the next's start, or a recorder that came late or left early, is partial too."""
    planned: dict[str, int] = {}
    seen: dict[str, set] = {}
    for p in parts:
        for run, episode, n in p["starts"]:
            seen.setdefault(run, set()).add(episode)
            if isinstance(n, int) and n > 0:
                planned[run] = max(n, planned.get(run, 0))
    return [{"episode": i, "fish": "-", "reason": f"its start is not in the bag; run {run} had {n} episodes"}
            for run, n in planned.items() for i in range(n) if i not in seen[run]]


def _read_fish(b, path, ns: str) -> dict:
    """One fish's episodes (topics under namespace ``ns``), in the order they started."""
    event_topic, fish_topic = ns + TOPIC_EVENT, ns + TOPIC_FISH
    starts: dict[tuple, dict] = {}
    ends: dict[tuple, dict] = {}
    started_at: dict[tuple, int] = {}  # log time of each episode's first start event
    ended_at: dict[tuple, int] = {}
    fish, cpg = [], []
    for topic, t, msg in b.messages([event_topic, fish_topic, ns + TOPIC_CPG]):
        if topic == event_topic:
            try:
                ev = json.loads(msg.data)
            except ValueError:
                continue
            key = (ev.get("run"), ev.get("episode"))
            if ev.get("event") == "start":
                starts.setdefault(key, ev)
                started_at.setdefault(key, t)
            elif ev.get("event") == "end":
                ends[key] = ev
                ended_at[key] = t
        else:
            (fish if topic == fish_topic else cpg).append(list(np.asarray(msg.data, float)))
    if not starts:
        raise BagError(f"{path}: no episode start events on {event_topic} (is it a robofish_ros bag?)")
    _refuse_mixed_runs(path, event_topic, started_at, ended_at)
    keys = sorted(starts, key=lambda k: (started_at[k], str(k[0]), k[1]))
    fr, cr = _runs(fish), _runs(cpg)
    out, missing = [], []
    # states are told apart by episode in order: past a skipped chunk that order cannot be trusted (a lost first
    # state shifts every later episode's), so every episode from the first damaged log time on is left out
    lost_from = min((d["start_ns"] for d in b.damage), default=None)
    for j, key in enumerate(keys):
        ev, end = starts[key], ends.get(key)
        if lost_from is not None and ended_at.get(key, lost_from) >= lost_from:
            missing.append({"episode": ev["episode"], "fish": ns.rstrip("/") or "/",
                            "reason": "at or after a damaged chunk that was skipped"})
            continue
        f = fr[j] if j < len(fr) else []
        c = cr[j] if j < len(cr) else []
        steps = end["steps"] if end else None
        if end is not None and end.get("outcome") == "diverged":
            c = c[:len(f)]  # the CPG had gone on one period when the body left its bounds
            steps = len(f) - 1
        if end is None or len(f) != steps + 1 or len(c) != steps + 1:
            missing.append({"episode": ev["episode"], "fish": ns.rstrip("/") or "/", "reason": "no end event" if end is None else
                            f"{len(f)} body / {len(c)} CPG states for {steps} steps"})
            continue
        out.append({"start": ev, "end": end, "fish": f, "cpg": c, "namespace": ns.rstrip("/") or "/",
                    "started_at": started_at[key]})
    return {"episodes": out, "missing": missing, "started": len(keys),
            "starts": [(str(k[0]), k[1], starts[k].get("run_episodes")) for k in keys]}


def _refuse_mixed_runs(path, event_topic: str, started_at: dict, ended_at: dict) -> None:
    """Runs one after another in one namespace are told apart by time; runs at the same time are two
    node graphs on one ROS domain, whose states interleave on one topic: no episode can be measured."""
    spans: dict = {}
    for (run, _), t in started_at.items():
        lo, hi = spans.get(run, (t, t))
        spans[run] = (min(lo, t), max(hi, t))
    for (run, _), t in ended_at.items():
        if run in spans:
            spans[run] = (spans[run][0], max(spans[run][1], t))
    ordered = sorted(spans.items(), key=lambda item: item[1][0])
    for (run_a, (_, end_a)), (run_b, (start_b, _)) in zip(ordered, ordered[1:]):
        if start_b < end_a:
            raise BagError(f"{path}: runs {run_a} and {run_b} ran at the same time on {event_topic}: two node graphs "
                           "on one ROS domain and namespace, whose messages mixed; their episodes cannot be told "
                           "apart (run each graph on its own ROS_DOMAIN_ID or --namespace)")


def states_of(ep: dict) -> dict:
    """An episode's rows -> t (K+1,), S (K+1, STATE_DIM), INP (K+1, INPUT_DIM)."""
    f = np.asarray(ep["fish"], float)
    c = np.asarray(ep["cpg"], float)
    if not np.array_equal(f[:, 0], c[:, 0]):
        raise BagError(f"episode {ep['start']['episode']}: body and CPG states are at different times")
    S, INP = wire.states_from_rows(f, c, bool(ep["start"].get("direct")))
    return {"t": f[:, 0], "S": S, "INP": INP, "ended": ep["end"].get("outcome") == "diverged"}


def evaluate_bag(path, cfg=None, protocol: str | None = None):
    """(EvalResult, summary dict) of a bag's complete episodes (of one protocol, when it holds several)."""
    runs = evaluate_bag_all(path, cfg)
    if protocol is None and len(runs) > 1:
        raise BagError(f"{path}: holds episodes of several protocols ({', '.join(runs)}); name one")
    key = protocol if protocol is not None else next(iter(runs))
    if key not in runs:
        raise BagError(f"{path}: no complete episode of protocol {key!r} (it holds {', '.join(runs)})")
    return runs[key]


def evaluate_bag_all(path, cfg=None, strict: bool = False) -> dict:
    """{protocol: (EvalResult, summary)} for every protocol with complete episodes in the bag."""
    data = read_bag(path, strict)
    eps = data["episodes"]
    if not eps:
        raise BagError(f"{path}: {data['started']} episode(s) started but none is complete in the bag: "
                       + "; ".join(f"episode {m['episode']}: {m['reason']}" for m in data["missing"]))
    groups: dict[str, list] = {}
    for e in eps:
        groups.setdefault(e["start"].get("protocol", "bag"), []).append(e)
    cfg = cfg if cfg is not None else _config.default()
    model = FishModel.from_config(cfg)  # one model of the config for every protocol in the bag
    return {name: _evaluate(path, g, data, cfg, model) for name, g in groups.items()}


def _evaluate(path, eps, data, cfg, model):
    first = eps[0]["start"]
    scen = [Scenario(start=tuple(e["start"]["scenario"]["start"]), target=tuple(e["start"]["scenario"]["target"]),
                     circles=np.asarray(e["start"]["scenario"]["circles"], float),
                     rects=np.asarray(e["start"]["scenario"]["rects"], float),
                     current=np.asarray(e["start"]["scenario"]["current"], float)).validate() for e in eps]
    # the episode limit as the run had it (the start event carries it: a protocol may have its own, e.g. target-hard)
    steps, period = first.get("max_steps"), first.get("control_period")
    limit = float(steps) * float(period) if steps and period else None
    proto = Protocol(first.get("protocol", "bag"), first["task"], int(first.get("seed", 0)), scen,
                     [e["start"].get("group", "") for e in eps], [int(e["start"].get("noise_seed", 0)) for e in eps],
                     limit)
    res = result_from_states(proto, first.get("policy") or "(from bag)", [states_of(e) for e in eps], cfg,
                             direct=bool(first.get("direct")), model=model)
    for m, e in zip(res.episodes, eps):
        m["episode_in_run"] = e["start"]["episode"]
        m["fish"] = e["namespace"]
        m["outcome_in_bag"] = e["end"]["outcome"]
        m["diverged"] = e["end"]["outcome"] == "diverged"
        if m["diverged"]:
            m["timeout"] = False
    s = summarize(res, cfg)
    s["diverged"] = sum(m["diverged"] for m in res.episodes)
    s["timeouts"] = sum(m["timeout"] for m in res.episodes)
    s.update(bag=str(path), episodes_in_bag=data["started"], episodes_missing=data["missing"],
             damaged_chunks=data["damage"], episode_metrics=res.episodes)
    return res, s


def plot_result(res, path, title: str) -> Path:
    """The protocol's figure (as ``robofish evaluate --plot``)."""
    from ..evaluation import figures
    name = res.protocol.name
    if name in ("target", "random-start", "idle"):
        return figures.target_trajectories(res, path, title)
    if res.protocol.task == "obstacle":
        return (figures.circle_scenes if name == "circle" else figures.obstacle_scenes)(res, path, title)
    return figures.station_figure(res, res, path)


