"""``robofish sweep``: training runs over tasks x learners x config overrides x seeds, one table.

Every run is an ordinary ``robofish train`` run in its own folder inside ``--out`` (claimed as
usual: one run a folder), named ``run-TASK-ALGO[-TAG]-sSEED``; ``--batch-seeds`` trains all seeds
of an off-policy learner together as one K-seed run (``run-TASK-ALGO[-TAG]-seeds/seed-S/``). The
sweep folder itself is claimed as a sweep and gets ``sweep.csv`` (one row a seed) and
``sweep.json`` (the rows, and per group -- task, algo, overrides -- the median and interquartile
range of the best validation score and of the time to 90 % / 95 %).

Backends (no scheduler of our own): ``local`` runs the jobs in this process one after another, or
in a ``concurrent.futures`` process pool with ``--workers N``; ``ray`` hands each job to Ray
(``pip install -e '.[ray]'``): ``--ray-address`` joins a running cluster (``ray start --head`` on
one machine, ``ray start --address=HEAD:6379`` on the others), without it Ray starts on this
machine. On a cluster ``--out`` must be a folder every node sees (a shared filesystem); the table
is collected here either way.

Config overrides: ``--set KEY=V1[,V2...]`` (repeatable), each a grid axis over ``config/*.yaml``
keys, e.g. ``--set tasks.modulation.lambda_max_target=3,4.5``; an unknown key or a value outside the key's
range is refused before anything runs.
"""

from __future__ import annotations

import csv
import dataclasses
import io as _io
import itertools
import json
import math
import socket
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..files import rundir
from ..files.atomic import atomic_write
from ..core import config as _config
from .output import emit, json_safe

__all__ = ["Job", "command", "grid", "run_job", "sweep"]

THRESHOLDS = ("0.9", "0.95")
OFF_POLICY = ("td3", "ddpg", "td3-nocpg", "td3-kappa")
ROW_FIELDS = ["task", "algo", "tag", "seed", "best_score", "t90_s", "t95_s", "episodes", "updates", "wall_s",
              "stop_reason", "policy", "error", "host", "ray_node_id", "started_unix_s", "ended_unix_s"]


@dataclass
class Job:
    """One training run of the sweep (``seeds`` has K > 1 entries for a batched K-seed run)."""
    task: str
    algo: str
    seeds: tuple[int, ...]
    overrides: dict = field(default_factory=dict)
    out: str = ""
    train: dict = field(default_factory=dict)  # TrainArgs fields shared by every job

    @property
    def tag(self) -> str:
        return ",".join(f"{k.split('.')[-1]}={v}" for k, v in self.overrides.items())


def _value(text: str):
    try:
        v = float(text)
    except ValueError:
        return {"true": True, "false": False}.get(text.lower(), text)
    return int(v) if v.is_integer() and "." not in text and "e" not in text.lower() else v


def parse_sets(items: list[str] | None, cfg: _config.Config) -> list[tuple[str, list]]:
    """``KEY=V1,V2`` axes, each key checked against the config (and every value by loading it)."""
    axes = []
    for item in items or []:
        key, sep, vals = item.partition("=")
        key = key.strip()
        if not sep or not key or not vals:
            raise ValueError(f"--set {item!r}: write KEY=VALUE[,VALUE...], e.g. --set tasks.modulation.lambda_max_target=3,4.5")
        try:
            node = cfg[key]
        except _config.ConfigError:
            raise ValueError(f"--set {key}: no such config key (see config/*.yaml)") from None
        if isinstance(node, dict):
            raise ValueError(f"--set {key}: a group of keys ({', '.join(node)}), not one value")
        values = [_value(v.strip()) for v in vals.split(",")]
        for v in values:  # override() validates as config/*.yaml is (ranges, types, cross-checks)
            try:
                cfg.override(key, v)
            except _config.ConfigError as e:
                raise ValueError(f"--set {key}={v}: {e}") from None
        axes.append((key, values))
    return axes


def grid(tasks, algos, seeds, axes, batch_seeds: bool, out: Path, train: dict) -> list[Job]:
    jobs = []
    combos = list(itertools.product(*[[(k, v) for v in vals] for k, vals in axes])) or [()]
    for task, algo, combo in itertools.product(tasks, algos, combos):
        ov = dict(combo)
        base = Job(task, algo, (), ov, "", train)
        name = f"run-{task}-{algo}" + (f"-{base.tag}" if ov else "")
        if batch_seeds and algo in OFF_POLICY and len(seeds) > 1:
            jobs.append(Job(task, algo, tuple(seeds), ov, str(out / f"{name}-seeds"), train))
        else:
            jobs += [Job(task, algo, (s,), ov, str(out / f"{name}-s{s}"), train) for s in seeds]
    return jobs


def where_it_runs() -> dict:
    """The machine and, under Ray, the Ray node that runs this process's job (each row of the table says)."""
    node = None
    if "ray" in sys.modules:
        import ray

        if ray.is_initialized():
            node = ray.get_runtime_context().get_node_id()
    return {"host": socket.gethostname(), "ray_node_id": node}


def run_job(job: Job) -> list[dict]:
    """Run one job (in whatever process the backend chose); one table row per seed, saying where and when it ran."""
    from ..learning.train import TrainArgs
    from .training import train
    began = time.time()
    rows = _run_job(job, TrainArgs, train)
    ran = {**where_it_runs(), "started_unix_s": round(began, 3), "ended_unix_s": round(time.time(), 3)}
    return [{**r, **ran} for r in rows]


def _run_job(job: Job, TrainArgs, train) -> list[dict]:
    cfg = _config.default()
    if job.overrides:  # all at once: a combination is checked as a whole (override runs the schema)
        cfg = cfg.override(dict(job.overrides))
    kw = dict(job.train)
    if job.algo == "ppo":  # --lr and --n-step are TD3/DDPG's (PPO has its own learning rate and GAE)
        kw.update(lr=None, n_step=None)
    if len(job.seeds) == 1:
        kw.update(seed=job.seeds[0], seeds=None)
    else:
        kw.update(seed=job.seeds[0], seeds=job.seeds)
    a = TrainArgs(task=job.task, algo=job.algo, out=job.out, progress=False, **kw)
    base = {"task": job.task, "algo": job.algo, "tag": job.tag}
    try:
        buf = _io.StringIO()
        import contextlib
        with contextlib.redirect_stdout(buf):  # the run's own lines go to its folder's logs, not the sweep's
            r = train(a, cfg)
    except (ValueError, OSError) as e:
        return [{**base, "seed": s, "error": str(e)} for s in job.seeds]
    summaries = r.get("per_seed") or [r]
    rows = []
    for s in summaries:
        t = s.get("first_time_to_score_s") or {}
        rows.append({**base, "seed": s.get("seed", job.seeds[0]), "best_score": s["best_validation_score"],
                     "t90_s": t.get("0.9"), "t95_s": t.get("0.95"), "episodes": s["episodes"],
                     "updates": s["updates"], "wall_s": s["wall_s"], "stop_reason": s["stop_reason"],
                     "policy": s["policy"], "interrupted": s.get("interrupted"), "error": None})
    return rows


def _on_one_core(job: Job) -> Job:
    """A job that shares the machine with others validates in its own process (no second process each)."""
    return dataclasses.replace(job, train={**job.train, "background_validation": False})


def _run_local(jobs, workers: int, on_rows):
    if workers <= 1:
        for j in jobs:
            rows = run_job(j)
            on_rows(j, rows)
            stopped = next((r["interrupted"] for r in rows if r.get("interrupted")), None)
            if stopped:  # Ctrl-C / SIGTERM stopped that run (it wrote its checkpoint): stop the sweep too
                from .output import Terminated
                raise Terminated() if stopped == "SIGTERM" else KeyboardInterrupt()
        return
    import concurrent.futures as cf
    import multiprocessing as mp
    jobs = [_on_one_core(j) for j in jobs]
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futs = {pool.submit(run_job, j): j for j in jobs}
        try:
            for f in cf.as_completed(futs):
                on_rows(futs[f], f.result())
        except KeyboardInterrupt:
            for f in futs:
                f.cancel()
            raise


def _run_ray(jobs, address: str | None, on_rows):
    try:
        import ray
    except ImportError:
        raise ValueError("--backend ray needs Ray: pip install -e '.[ray]'") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 runtime_env=None, ignore_reinit_error=True)
    # SPREAD: one job per node while nodes are free (the default packs the driver's node first, and a two-node
    # cluster of one CPU each ran two jobs one after the other)
    remote = ray.remote(num_cpus=1, max_retries=0, scheduling_strategy="SPREAD")(run_job)
    refs = {remote.remote(j): j for j in (_on_one_core(j) for j in jobs)}
    try:
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                on_rows(refs[ref], ray.get(ref))
    except KeyboardInterrupt:
        for ref in refs:
            ray.cancel(ref, force=False)
        raise
    finally:
        if started:
            ray.shutdown()


def _quartiles(xs):
    xs = sorted(x for x in xs if x is not None and math.isfinite(x))
    if not xs:
        return None, None, None
    import numpy as np
    q1, med, q3 = np.percentile(xs, [25, 50, 75])
    return float(med), float(q1), float(q3)


def groups(rows: list[dict]) -> list[dict]:
    out = []
    keyf = (lambda r: (r["task"], r["algo"], r["tag"]))
    for key in sorted({keyf(r) for r in rows}):
        rs = [r for r in rows if keyf(r) == key]
        g = {"task": key[0], "algo": key[1], "tag": key[2], "runs": len(rs),
             "failed": sum(1 for r in rs if r.get("error"))}
        for name, col in (("best_score", "best_score"), ("t90_s", "t90_s"), ("t95_s", "t95_s")):
            med, q1, q3 = _quartiles([r.get(col) for r in rs])
            g[f"{name}_median"], g[f"{name}_q1"], g[f"{name}_q3"] = med, q1, q3
        g["reached_95"] = sum(1 for r in rs if r.get("t95_s") is not None)
        out.append(g)
    return out


def _write_table(out: Path, rows: list[dict], meta: dict) -> None:
    rows = sorted(rows, key=lambda r: (r["task"], r["algo"], r["tag"], r["seed"]))
    s = _io.StringIO()
    w = csv.DictWriter(s, fieldnames=ROW_FIELDS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    atomic_write(out / "sweep.csv", lambda f: f.write(s.getvalue().encode()))
    data = json.dumps(json_safe({**meta, "runs": rows, "groups": groups(rows)}), indent=2, allow_nan=False).encode()
    atomic_write(out / "sweep.json", lambda f: f.write(data))


def sweep(out: Path, jobs: list[Job], backend: str, workers: int = 1, address: str | None = None,
          force: bool = False, say=print) -> dict:
    rows: list[dict] = []
    t0 = time.time()
    meta = {"backend": backend, "jobs": [asdict(j) for j in jobs]}
    with rundir.claim(out, "sweep", force=force) as rd:
        for n in rd.notes:
            say(n)
        done = [0]

        def on_rows(job: Job, rs: list[dict]) -> None:
            rows.extend(rs)
            done[0] += 1
            for r in rs:
                t95 = f"{r['t95_s']:.0f} s" if r.get("t95_s") is not None else "-"
                got = r["error"] if r.get("error") else (f"best {r['best_score']:.3f}, 95 % at {t95}, "
                                                        f"{r['episodes']} episodes, {r['wall_s']:.0f} s")
                say(f"[{done[0]}/{len(jobs)}] {r['task']} {r['algo']}{' ' + r['tag'] if r['tag'] else ''} "
                    f"seed {r['seed']}: {got}")
            _write_table(out, rows, {**meta, "wall_s": round(time.time() - t0, 1), "complete": False})

        interrupted = None
        try:
            if backend == "ray":
                _run_ray(jobs, address, on_rows)
            else:
                _run_local(jobs, workers, on_rows)
        except KeyboardInterrupt as e:
            from .output import interrupt_code
            interrupted = interrupt_code(e)[1]
        res = {**meta, "out": str(out), "wall_s": round(time.time() - t0, 1), "complete": interrupted is None,
               "interrupted": interrupted, "runs": rows, "groups": groups(rows)}
        _write_table(out, rows, {k: v for k, v in res.items() if k not in ("runs", "groups")})
        rd.status = "interrupted" if interrupted else "finished"
    return res


def command(a) -> int:
    from ..core.task_names import TASKS
    from ..learning.config import ALGOS
    tasks, algos = a.tasks.split(","), a.algos.split(",")
    for t in tasks:
        if t not in TASKS:
            raise ValueError(f"--tasks {t!r}: choose from {', '.join(TASKS)}")
    for al in algos:
        if al not in ALGOS:
            raise ValueError(f"--algos {al!r}: choose from {', '.join(ALGOS)}")
    seeds = list(a.seeds)
    axes = parse_sets(a.set, _config.default())
    train = {"episodes": a.episodes, "minutes": a.minutes, "stop_score": a.stop_score,
             "stop_aims": getattr(a, "stop_aims", None), "num_fish": a.num_fish,
             "utd": a.utd, "lr": a.lr, "n_step": a.n_step, "eval_every": a.eval_every, "eval_seed": a.eval_seed,
             "train_currents": a.train_currents, "threads": 1,
             "background_validation": not getattr(a, "foreground_validation", False)}
    out = Path(a.out)
    jobs = grid(tasks, algos, seeds, axes, a.batch_seeds, out, train)
    lines = [f"sweep: {len(jobs)} job(s) ({len(tasks)} task(s) x {len(algos)} learner(s) x "
             f"{max(1, math.prod(len(v) for _, v in axes))} override set(s) x {len(seeds)} seed(s)"
             f"{', seeds batched' if a.batch_seeds else ''}) on {a.backend}"
             + (f" with {a.workers} workers" if a.backend == "local" and a.workers > 1 else "")]
    print(lines[0], flush=True)
    res = sweep(out, jobs, a.backend, a.workers, a.ray_address, a.force)
    summary = [f"  {g['task']} {g['algo']}{' ' + g['tag'] if g['tag'] else ''}: {g['runs']} run(s), reached 95 % "
               f"{g['reached_95']}, best score median {_fmt(g['best_score_median'])}, time to 95 % median "
               f"{_fmt(g['t95_s_median'], ' s')}" for g in res["groups"]]
    summary.append(f"  table: {out / 'sweep.csv'}, {out / 'sweep.json'}")
    emit(json_safe(res), a.json, summary)
    if res["interrupted"]:
        return 143 if res["interrupted"] == "SIGTERM" else 130
    return 0


def _fmt(v, unit=""):
    return "-" if v is None else f"{v:.3f}{unit}" if not unit else f"{v:.0f}{unit}"
