"""``robofish``: the command-line entry point -- argument parsing only; each command runs in
:mod:`robofish_ros.apps`.

    robofish evaluate --protocol target --policy builtin:td3-target [--episodes N] [--seed S] [--out DIR] [--list] [--plot PNG]
    robofish compare --protocol target --policies builtin:td3-target pid ...
    robofish robustness [--policy SPEC ...] [--perturbations NAME ...] [--seed S] [--episodes N] [--save JSON] [--plot PNG]
    robofish report [--out reports/] [--no-tune-pid] [--render-only]
    robofish train --task {target,obstacle,station} --algo {td3,ddpg,ppo,td3-nocpg,td3-kappa} --out DIR [--seeds 0-4] [...]
    robofish sweep --out DIR [--tasks target] [--algos td3,ddpg] [--seeds 0-4] [--set KEY=V1,V2] [--backend ray]
    robofish tune-pid [--kp 0.5,1,...] [--ki ...] [--kd ...] [--seed 200] [--out DIR]
    robofish convert-policy OLD.pt [NEW.safetensors]
    robofish bench sim [--envs 1024] [--seconds 5]
    robofish bench pendulum --algo {td3,ppo} [--steps N] [--save JSON]
    robofish bench train [--seeds 0-4] [--batched] [--minutes 6] [--sb3 | --sb3-only] [--save JSON]
    robofish bench graph [--episodes 10] [--rt-episodes 1] [--fish N] [--composed [ROUNDS]] [--save JSON]
    robofish bench soak [--episodes 200] [--save JSON]
    robofish bench plant [--latency-ms 30] [--jitter-ms 10] [--loss 0.05] [--blackout-s B] [--episodes 5]
    robofish bag-eval BAG [--out DIR] [--list] [--plot PNG]
    robofish swim --duration 20 --bias 0 --freq-gain 1 [--plot out.png]

With ``--json`` the last line printed is one strict JSON object (``null``, never NaN/Infinity):
the result, or ``{"error": ..., "exit_code": ...}``. Exit status: 0 done; 2 a refused argument,
file, folder or config (checked before any work; the message names the flag or key, the value
and the allowed range); 130 Ctrl-C, 143 SIGTERM (the command says what it finished and wrote);
1 an internal error. Flags are recorded as given (``args._given``) so ``train --resume`` can
refuse only the ones that differ from the saved run.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import signal
import sys
import threading
from pathlib import Path

from .core.task_names import TASKS
from .learning.config import MAX_EPISODES, MAX_SEED, RANGES, Range

_WANT_JSON = False  # set by main(): the command line asks for --json, so errors are JSON objects too


class _Parser(argparse.ArgumentParser):
    """argparse, plus: the flags given explicitly are recorded in ``args._given`` (``--resume`` compares
    only those with the saved run), and under ``--json`` a usage error is also one JSON object."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.register("action", None, _Store)
        self.register("action", "store", _Store)
        self.register("action", "store_true", _StoreTrue)

    def error(self, message):
        if _WANT_JSON:
            print(json.dumps({"error": f"{self.prog}: {message}", "exit_code": 2}), flush=True)
        super().error(message)


def _mark(namespace, dest):
    given = set(getattr(namespace, "_given", ()))
    given.add(dest)
    namespace._given = given


class _Store(argparse._StoreAction):
    def __call__(self, parser, namespace, values, option_string=None):
        super().__call__(parser, namespace, values, option_string)
        _mark(namespace, self.dest)


class _StoreTrue(argparse._StoreTrueAction):
    def __call__(self, parser, namespace, values, option_string=None):
        super().__call__(parser, namespace, values, option_string)
        _mark(namespace, self.dest)


def _flag(allowed: Range):
    """argparse type of a declared range (learning.config.RANGES): the text parsed, or refused with the range."""
    def conv(text):
        try:
            return allowed.parse(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    return conv


def _number(name, cast, lo=None, hi=None, open_lo=False, unit=""):
    """argparse type: parse with ``cast``; a value outside [lo, hi] (``open_lo``: (lo, hi]) is refused with the range."""
    return _flag(Range(name, cast, lo, hi, open_lo, unit))


def _seed(name):
    return _number(name, int, 0, MAX_SEED)


def _seed_list(name):
    """Seeds as ``0,1,2`` or ``0-4`` (distinct, non-negative)."""
    def conv(text):
        out = []
        for part in text.split(","):
            lo, sep, hi = part.strip().partition("-")
            try:
                out += list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
            except ValueError:
                raise argparse.ArgumentTypeError(f"{name} {text!r}: write seeds as 0,1,2 or 0-4") from None
        if not out or min(out) < 0 or max(out) > MAX_SEED or len(set(out)) != len(out):
            raise argparse.ArgumentTypeError(f"{name} {text!r}: distinct integers from 0 to 2147483647, e.g. 0-4")
        return tuple(out)
    return conv


def _int_list(name, lo, hi):
    """argparse type: distinct integers in [lo, hi] as ``1,2``."""
    def conv(text):
        try:
            vals = tuple(int(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be comma-separated integers, got {text!r}") from None
        if not vals or not all(lo <= v <= hi for v in vals) or len(set(vals)) != len(vals):
            raise argparse.ArgumentTypeError(f"{name} {text!r}: distinct integers from {lo} to {hi}")
        return vals
    return conv


def _count(name, hi=MAX_EPISODES, lo=1):
    return _number(name, int, lo, hi)


def _floats(name, hi=100.0, most=20):
    def conv(text):
        try:
            vals = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be comma-separated numbers, got {text!r}") from None
        if not all(math.isfinite(v) and 0 <= v <= hi for v in vals):
            raise argparse.ArgumentTypeError(f"{name} values must be in [0, {hi:g}], got {text!r}")
        if len(vals) > most:
            raise argparse.ArgumentTypeError(f"{name} takes at most {most} values, got {len(vals)}")
        return vals
    return conv


def _out_dir(name):
    """argparse type: a folder to write into; an existing file (or a file on its path) is refused now."""
    def conv(text):
        p = Path(text).expanduser()
        for q in (p, *p.parents):
            if q.exists():
                if not q.is_dir():
                    what = "is a file" if q == p else f"lies under {q}, which is a file"
                    raise argparse.ArgumentTypeError(f"{name} {text}: {what}, not a folder")
                break
        return text
    return conv


def _out_file(name, suffixes):
    """argparse type: a file to write; refused now if it is a folder, lies under a file, or has another suffix."""
    def conv(text):
        p = Path(text).expanduser()
        if p.is_dir():
            raise argparse.ArgumentTypeError(f"{name} {text} is a folder; give a file name such as "
                                             f"{p / ('out' + suffixes[0])}")
        if p.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(f"{name} {text}: the file name must end in {' or '.join(suffixes)}")
        for q in p.parents:
            if q.exists():
                if not q.is_dir():
                    raise argparse.ArgumentTypeError(f"{name} {text}: {q} is a file, not a folder")
                break
        return text
    return conv


FIGURE = (".png", ".pdf", ".svg")


def _app(module: str, func: str = "command"):
    """The handler of a command: ``robofish_ros.apps.MODULE.FUNC(args)``, imported only when it runs."""
    def run(a) -> int:
        return getattr(importlib.import_module(f"{__package__}.apps.{module}"), func)(a)
    run.__qualname__ = f"apps.{module}.{func}"
    return run


def _finish(p, func, progress: bool = True) -> None:
    """The flags every command shares, and its handler."""
    if progress:
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON object as the last line")
    p.set_defaults(func=func)


#: the flags of ``robofish train``'s settings, each parsed by its one declared range (learning.config.RANGES)
_TRAIN = {name: _flag(allowed) for name, allowed in RANGES.items()}


def _swim(sub) -> None:
    s = sub.add_parser("swim", help="open-loop swim from rest at fixed lambda, kappa")
    s.add_argument("--duration", type=_number("--duration", float, 0.1, 600.0, unit="s"), default=20.0,
                   help="seconds, 0.1 to 600 (default 20)")
    s.add_argument("--bias", type=_number("--bias", float), default=0.0,
                   help="turning bias lambda (> 0 turns left); |lambda| up to the largest lambda_max of config/tasks.yaml")
    s.add_argument("--freq-gain", type=_number("--freq-gain", float, 0.0, open_lo=True), default=1.0,
                   help="frequency gain kappa (eq. 29), within 1 -+ k_f tanh(1) of config/tasks.yaml")
    s.add_argument("--json", action="store_true", help="print a JSON object as the last line")
    s.add_argument("--plot", metavar="PNG", type=_out_file("--plot", FIGURE), help="write a trajectory / joint / speed figure")
    s.set_defaults(func=_app("swim"))


def _train(sub) -> None:
    """``robofish train``'s flags, each read from its field of TrainArgs (learning.config.setting)."""
    from dataclasses import MISSING, fields

    from .learning.config import TrainArgs

    t = sub.add_parser("train", help="train a policy (TD3, DDPG, PPO, TD3 without CPG) on a task")
    for f in fields(TrainArgs):
        m = f.metadata
        if not m.get("flag"):
            continue
        kw = dict(m["argparse"])
        if m["help"] is not None:
            kw["help"] = m["help"]
        kind = m["kind"]
        if kind in ("switch", "flag"):
            kw["action"] = "store_true"
        else:
            if not kw.get("required") and f.default is not MISSING and f.default is not None:
                kw["default"] = f.default
            if kind == "out_dir":
                kw["type"] = _out_dir(m["flag"])
            elif kind == "seed_list":
                kw["type"] = _seed_list(m["flag"])
            elif kind == "threads":
                kw["type"] = _count(m["flag"], max(1, os.cpu_count() or 1))
            elif m["range"] is not None:
                kw["type"] = _TRAIN[f.name]
            elif m["choices"] is not None:
                kw["choices"] = m["choices"]
        t.add_argument(m["flag"], **kw)
    _finish(t, _app("train"))


def _sweep(sub) -> None:
    from .learning.config import ALGOS, TRAIN_LR, TRAIN_N_STEP, TRAIN_NUM_FISH, TRAIN_UTD
    sw = sub.add_parser("sweep", help="training runs over tasks x learners x config overrides x seeds, one table "
                        "(local, or on a Ray cluster)")
    sw.add_argument("--out", required=True, type=_out_dir("--out"), help="sweep folder: sweep.csv, sweep.json, run-*/")
    sw.add_argument("--tasks", default="target", help="comma list of target, obstacle, station (default target)")
    sw.add_argument("--algos", default="td3", help=f"comma list of {', '.join(ALGOS)} (default td3)")
    sw.add_argument("--seeds", type=_seed_list("--seeds"), default=(0, 1, 2, 3, 4), help="seeds: 0,1,2 or 0-4 (default 0-4)")
    sw.add_argument("--set", action="append", metavar="KEY=V1[,V2]",
                    help="config override axis over config/*.yaml keys (repeatable)")
    sw.add_argument("--batch-seeds", action="store_true",
                    help="train the seeds of td3/ddpg/td3-nocpg/td3-kappa together as one batched K-seed run")
    sw.add_argument("--episodes", type=_TRAIN["episodes"], default=1000, help="episodes per run (per seed)")
    sw.add_argument("--minutes", type=_TRAIN["minutes"], help="wall-time budget of each run")
    sw.add_argument("--stop-score", type=_TRAIN["stop_score"], help="a run stops once its validation score reaches this")
    sw.add_argument("--foreground-validation", action="store_true",
                    help="each run validates in its own process (default: in a second process, as robofish train; "
                         "runs beside others (--workers, Ray) always validate in their own)")
    sw.add_argument("--stop-aims", metavar="PROTOCOL=AIM,...",
                    help="a run stops once each protocol's lower 95 %% bound reaches its aim (robofish train --stop-aims; "
                         "station runs)")
    sw.add_argument("--num-fish", type=_TRAIN["num_fish"], default=TRAIN_NUM_FISH, help="fish per seed")
    sw.add_argument("--utd", type=_TRAIN["utd"], default=TRAIN_UTD)
    sw.add_argument("--lr", type=_TRAIN["lr"], help=f"TD3/DDPG learning rate (default {TRAIN_LR}; PPO runs keep their own)")
    sw.add_argument("--n-step", type=_TRAIN["n_step"],
                    help=f"TD3/DDPG n-step returns (default {TRAIN_N_STEP}; PPO runs use GAE)")
    sw.add_argument("--eval-every", type=_TRAIN["eval_every"], default=200)
    sw.add_argument("--eval-seed", type=_TRAIN["eval_seed"], default=100)
    from .core.scenarios import TRAIN_CURRENTS
    sw.add_argument("--train-currents", choices=TRAIN_CURRENTS, metavar="NAME",
                    help=f"every run trains in config/currents.yaml's train_NAME ({', '.join(TRAIN_CURRENTS)}), as "
                    "`robofish train --train-currents` (default: still water)")
    sw.add_argument("--backend", choices=("local", "ray"), default="local")
    sw.add_argument("--workers", type=_count("--workers", 256), default=1,
                    help="local backend: runs at once (a process pool; 1 = one after another here)")
    sw.add_argument("--ray-address", help="ray backend: a running cluster (HOST:6379 or 'auto'); default: start "
                    "Ray on this machine")
    sw.add_argument("--force", action="store_true", help="replace what robofish wrote in OUT")
    _finish(sw, _app("sweep"), progress=False)


def _evaluate(sub) -> None:
    from .core.protocols import PROTOCOLS
    e = sub.add_parser("evaluate", help="run a policy on an evaluation protocol")
    e.add_argument("--protocol", choices=PROTOCOLS, default="target")
    e.add_argument("--policy", help="builtin:NAME, pid, or a policy .safetensors path (default: the shipped policy "
                   "of the protocol's task, builtin:td3-target / td3-obstacle / td3-station)")
    e.add_argument("--episodes", type=_count("--episodes"), help="first N episodes of the protocol (default all)")
    e.add_argument("--seed", type=_seed("--seed"), default=0, help="protocol seed (another seed = fresh draw)")
    e.add_argument("--out", type=_out_dir("--out"), help="folder (new or empty) for episodes.csv and summary.json")
    e.add_argument("--force", action="store_true", help="replace what robofish wrote in OUT (other files are kept)")
    e.add_argument("--plot", metavar="PNG", type=_out_file("--plot", FIGURE), help="write the trajectories figure")
    e.add_argument("--list", action="store_true", help="print one line per episode")
    _finish(e, _app("evaluate"))


def _compare(sub) -> None:
    from .core.protocols import PROTOCOLS
    c = sub.add_parser("compare", help="paired McNemar and bootstrap comparison against the first policy")
    c.add_argument("--protocol", choices=PROTOCOLS, default="target")
    c.add_argument("--policies", nargs="+", required=True, help="reference first, e.g. builtin:td3-target pid")
    c.add_argument("--seed", type=_seed("--seed"), default=0)
    _finish(c, _app("compare"))


def _robustness(sub) -> None:
    from .core.protocols import PROTOCOLS
    from .evaluation.robustness import BY_NAME, CONTROLLERS
    r = sub.add_parser("robustness", help="every shipped controller under changes it was not trained on (mass, drag, "
                       "CPG tau, noise, delay, servo torque, current): Wilson CIs, McNemar against the nominal run")
    r.add_argument("--protocol", choices=PROTOCOLS, default="target")
    r.add_argument("--policy", nargs="+", help="builtin:NAME, pid or policy files (default: "
                   + ", ".join(spec for _, spec in CONTROLLERS) + ")")
    r.add_argument("--perturbations", nargs="+", choices=list(BY_NAME), metavar="NAME",
                   help="a subset, in this order (default all: " + ", ".join(BY_NAME) + ")")
    _study_args(r, "protocol seed (another seed = fresh draw)", "table", "robustness", "the figure")
    _finish(r, _app("robustness"))


def _study_args(p, seed_help: str, what: str, report_file: str, figure: str) -> None:
    """--seed, --episodes, --save and --plot of a study that robofish report renders (robustness, seeds)."""
    p.add_argument("--seed", type=_seed("--seed"), default=0, help=seed_help)
    p.add_argument("--episodes", type=_count("--episodes"), help="first N episodes of the protocol (default all)")
    p.add_argument("--save", metavar="JSON", type=_out_file("--save", (".json",)),
                   help=f"write the {what} (robofish report renders reports/{report_file}.json)")
    p.add_argument("--plot", metavar="PNG", type=_out_file("--plot", FIGURE), help=f"write {figure}")


def _seeds(sub) -> None:
    from .core.protocols import PROTOCOLS
    sd = sub.add_parser("seeds", help="every seed's policy of every learner in sweeps, on one protocol: IQM and "
                        "stratified-bootstrap CIs across seeds, arrival-time profile")
    sd.add_argument("--sweeps", nargs="+", required=True, help="sweep folders (robofish sweep --out DIR)")
    sd.add_argument("--protocol", choices=PROTOCOLS, default="target")
    _study_args(sd, "protocol seed (0: the report's draw)", "study", "seeds", "the profile figure")
    _finish(sd, _app("seeds"))


def _report(sub) -> None:
    rp = sub.add_parser("report", help="regenerate REPORT.md: every paper table as paper | ours, with figures")
    rp.add_argument("--out", default="reports", type=_out_dir("--out"), help="folder (default reports/)")
    rp.add_argument("--no-tune-pid", action="store_true", help="skip the retuned-PID row (saves ~30 s)")
    rp.add_argument("--render-only", action="store_true",
                    help="re-render REPORT.md from OUT/results.json without running anything")
    rp.add_argument("--refresh-bench", action="store_true",
                    help="with --render-only: first take the training data from OUT/bench_train*.json and the "
                         "shipped policies' sidecars")
    rp.add_argument("--refresh-currents", action="store_true",
                    help="run only the currents sections again (target-hard, target-current: every target learner, PID "
                    "and td3-target-current) into OUT/results.json, keep the rest, and re-render REPORT.md")
    _finish(rp, _app("report"))


def _tune_pid(sub) -> None:
    from .control.pid import DEFAULT_GRID
    tp = sub.add_parser("tune-pid", help="grid-search PID-CPG gains on the target distribution")
    for k in ("kp", "ki", "kd"):
        tp.add_argument(f"--{k}", type=_floats(f"--{k}"), default=DEFAULT_GRID[k],
                        help=f"comma-separated values (default {','.join(f'{v:g}' for v in DEFAULT_GRID[k])})")
    tp.add_argument("--seed", type=_seed("--seed"), default=200, help="tuning seed (not a report seed)")
    tp.add_argument("--episodes", type=_count("--episodes"), help="first N targets only")
    tp.add_argument("--out", type=_out_dir("--out"), help="folder (new or empty) for tune_pid.csv and tune_pid.png")
    tp.add_argument("--force", action="store_true", help="replace what robofish wrote in OUT (other files are kept)")
    _finish(tp, _app("tune_pid"))


def _bench_sim(bsub) -> None:
    bs = bsub.add_parser("sim", help="physics throughput")
    bs.add_argument("--envs", type=_count("--envs", 65536), default=1024, help="fish in one batch, 1 to 65536")
    bs.add_argument("--seconds", type=_number("--seconds", float, 0.0, 600.0, open_lo=True, unit="s"), default=5.0)
    bs.add_argument("--kappa", type=_number("--kappa", float, 0.1, 3.0, unit=""),
                    help="every fish's CPG frequency factor (default: drawn in 0.6-1.4, where the servos saturate "
                    "in the hard turns; 1: CPG swimming at the paper's frequency)")
    bs.add_argument("--envelopes", type=_int_list("--envelopes", 0, 2),
                    help="compare fish.joint_actuator.envelope values, e.g. 1,2: each in turn, --rounds times over")
    bs.add_argument("--rounds", type=_count("--rounds", 20), default=3, help="alternations with --envelopes (1-20)")
    bs.add_argument("--save", metavar="JSON", type=_out_file("--save", (".json",)), help="also write the result here")
    _finish(bs, _app("bench", "command_sim"), progress=False)


def _bench_pendulum(bsub) -> None:
    bp = bsub.add_parser("pendulum", help="our TD3/PPO on Gymnasium's Pendulum-v1 (solved: mean return >= -250)")
    bp.add_argument("--algo", choices=("td3", "ppo"), default="td3")
    bp.add_argument("--steps", type=_count("--steps"), help="training steps (default: the documented budget)")
    bp.add_argument("--seed", type=_seed("--seed"), default=0)
    bp.add_argument("--save", metavar="JSON", type=_out_file("--save", (".json",)),
                    help="also write the result here (the report reads reports/pendulum_ALGO.json)")
    _finish(bp, _app("bench", "command_pendulum"), progress=False)


def _bench_train(bsub) -> None:
    from .learning.config import DEPLOY
    bt = bsub.add_parser("train", help="wall time for TD3-CPG to reach a success rate on the target benchmark "
                         "(or, --task obstacle|station, its training command to its validation bar)")
    bt.add_argument("--task", choices=TASKS, default="target",
                    help="target: the benchmark's success rate (--target); obstacle, station: scripts/train_all.sh's "
                    "recipe to the task's validation bar, confirmed by the selection rule")
    bt.add_argument("--minutes", type=_TRAIN["minutes"], default=20.0, help="budget of each run")
    for flag, kw in (("--num-fish", dict(type=_TRAIN["num_fish"])),
                     ("--utd", dict(type=_TRAIN["utd"])),
                     ("--lr", dict(type=_TRAIN["lr"])),
                     ("--n-step", dict(type=_TRAIN["n_step"])),
                     ("--deploy", dict(choices=DEPLOY))):
        bt.add_argument(flag, **kw, help=f"our side only: train with this {flag} instead of robofish train's default "
                        "(an ablation of the recipe; the reference keeps its setup)")
    bt.add_argument("--sb3-minutes", type=_number("--sb3-minutes", float, 0.0, 7 * 24 * 60.0, open_lo=True),
                    help="budget of each Stable-Baselines3 run (default: --minutes)")
    bt.add_argument("--target", type=_number("--target", float, 0.0, 1.0, open_lo=True),
                    help="score to reach (default: 0.95 on target; the task's validation bar on obstacle, station)")
    bt.add_argument("--seed", type=_seed("--seed"), default=0)
    bt.add_argument("--seeds", type=_seed_list("--seeds"), help="run each of these seeds (0-4 for the issue's figures)")
    bt.add_argument("--batched", action="store_true", help="also train all --seeds together as one K-seed run")
    bt.add_argument("--jobs", type=_count("--jobs", os.cpu_count() or 1), default=1,
                    help="--task obstacle|station: run this many seeds at once, one process (one core) each "
                    f"(1 to {os.cpu_count() or 1}; default 1: one after another)")
    bt.add_argument("--profile", action="store_true", help="only time the parts: an update, a step, a validation")
    bt.add_argument("--no-ring-probe", action="store_true",
                    help="--task obstacle|station: skip the rclpy ring probe before each seed (the host's speed, ~5 s)")
    bt.add_argument("--sb3", action="store_true", help="also run Stable-Baselines3's TD3 (budget --sb3-minutes)")
    bt.add_argument("--sb3-only", action="store_true", help="run only Stable-Baselines3's TD3 (more seeds of the reference)")
    bt.add_argument("--save", metavar="JSON", type=_out_file("--save", (".json",)),
                    help="also write the result here (the report reads reports/bench_train.json)")
    _finish(bt, _app("bench_train"))


def _bench_graph(bsub) -> None:
    bg = bsub.add_parser("graph", help="the ROS 2 node graph: real-time factor, period latency, messages/s, "
                         "real-time deadline misses, CPU per node")
    bg.add_argument("--episodes", type=_count("--episodes", 100_000), default=10,
                    help="lockstep target episodes (default 10)")
    bg.add_argument("--rt-episodes", type=_count("--rt-episodes", 100_000, lo=0), default=1,
                    help="episodes paced at real-time factor 1 for the deadline-miss rate (default 1; 0 skips)")
    bg.add_argument("--fish", type=_count("--fish", 16), default=1, metavar="N",
                    help="also run 2, 4, ... up to N fish in one world, --episodes episodes each: the aggregate "
                    "real-time factor, fish-seconds per wall second (default 1: one fish only)")
    bg.add_argument("--foxglove", type=_count("--foxglove", 100, lo=0), nargs="?", const=2, default=0, metavar="PAIRS",
                    help="also measure the lockstep real-time factor with the live view on (foxglove_bridge + one "
                    "WebSocket client, see --foxglove-client) against off, PAIRS runs of each alternating (default 2)")
    bg.add_argument("--composed", type=_count("--composed", 100, lo=0), nargs="?", const=2, default=0, metavar="ROUNDS",
                    help="also measure every node in one process (run_stack.py --composed), and that process with "
                    "the recorder in one of its own (--composed --apart recorder), against a process each: ROUNDS "
                    "rounds of the three alternating, the rclpy ring probe before each round (default 2); with "
                    "--fish N, the composed process with N fish too")
    bg.add_argument("--foxglove-client", choices=("layout", "all", "both"), default=None,
                    help="what the --foxglove client subscribes to: the topics of config/foxglove_layout.json's "
                    "panels (layout, default: a person watching), every topic (all: the worst case), or a run "
                    "of each (both)")
    bg.add_argument("--save", metavar="JSON", type=_out_file("--save", (".json",)), help="also write the result here")
    _finish(bg, _app("bench_graph"), progress=False)


def _bench_soak(bsub) -> None:
    bk = bsub.add_parser("soak", help="many lockstep episodes back to back: memory growth, lost/duplicated messages, "
                         "slow-down")
    bk.add_argument("--episodes", type=_count("--episodes"), default=200, help="episodes (default 200)")
    bk.add_argument("--keep", action="store_true", help="keep the run folder (bag, logs) in /tmp")
    bk.add_argument("--save", metavar="JSON", type=_out_file("--save", (".json",)), help="also write the result here")
    _finish(bk, _app("bench_soak"), progress=False)


def _ms_list(text):
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        vals = []
    if not vals or not all(0.0 <= v <= 2000.0 for v in vals):
        raise argparse.ArgumentTypeError(f"--sweep-latency-ms: expected comma-separated latencies in [0, 2000] ms, "
                                         f"got {text!r}")
    return vals


def _bench_plant(bsub) -> None:
    bp = bsub.add_parser("plant", help="the graph driving a fish it does not simulate (--plant external) through a "
                         "late, lossy link, in real time: success, arrival, watchdog trips, beside lockstep's")
    bp.add_argument("--latency-ms", type=_number("--latency-ms", float, 0.0, 2000.0, unit="ms"), default=30.0,
                    help="one-way latency, each direction (default 30)")
    bp.add_argument("--jitter-ms", type=_number("--jitter-ms", float, 0.0, 2000.0, unit="ms"), default=10.0,
                    help="each message's delay is latency + U(-jitter, jitter) (default 10)")
    bp.add_argument("--loss", type=_number("--loss", float, 0.0, 0.9), default=0.05,
                    help="probability a message is lost, each direction (default 0.05)")
    bp.add_argument("--blackout-s", type=_number("--blackout-s", float, 0.0, 60.0, unit="s"), default=0.0,
                    help="seconds without any pose, from --blackout-at-s into the first episode (default 0)")
    bp.add_argument("--blackout-at-s", type=_number("--blackout-at-s", float, 0.0, 600.0, unit="s"), default=5.0,
                    help="when the blackout starts, s into the first episode (default 5)")
    bp.add_argument("--episodes", type=_count("--episodes", 1000), default=5,
                    help="the protocol's first N episodes, in real time (default 5)")
    from .core.protocols import PROTOCOLS

    bp.add_argument("--protocol", choices=PROTOCOLS, default="target", help="default target")
    bp.add_argument("--policy", default="", help="policy spec (default: the task's shipped TD3-CPG)")
    bp.add_argument("--seed", type=_count("--seed", 2**31 - 1, lo=0), default=0, help="protocol and link seed")
    bp.add_argument("--sweep-latency-ms", type=_ms_list, default=[], metavar="L1,L2,...",
                    help="also run at these latencies (the other settings kept) and plot success and arrival")
    bp.add_argument("--plot", metavar="PNG", type=_out_file("--plot", FIGURE), help="the sweep's figure")
    bp.add_argument("--keep", type=_out_dir("--keep"), default=None, metavar="DIR",
                    help="keep each run's folder (bag, logs) under DIR")
    bp.add_argument("--save", metavar="JSON", type=_out_file("--save", (".json",)), help="also write the result here")
    _finish(bp, _app("bench_plant"), progress=False)


def _bench(sub) -> None:
    b = sub.add_parser("bench", help="benchmarks")
    bsub = b.add_subparsers(dest="what", required=True)
    for add in (_bench_sim, _bench_pendulum, _bench_train, _bench_graph, _bench_soak, _bench_plant):
        add(bsub)


def _bag_eval(sub) -> None:
    be = sub.add_parser("bag-eval", help="evaluation metrics of every episode in a bag recorded by the node graph")
    be.add_argument("bag", help="rosbag2 folder (scripts/run_stack.py writes RUN/bag)")
    be.add_argument("--out", type=_out_dir("--out"), help="folder for episodes.csv and summary.json")
    be.add_argument("--list", action="store_true", help="print one line per episode")
    be.add_argument("--plot", metavar="PNG", type=_out_file("--plot", FIGURE), help="write the protocol's figure")
    be.add_argument("--strict", action="store_true",
                    help="a damaged chunk is one error (default: skipped and named, its episodes left out)")
    _finish(be, _app("bag_eval"), progress=False)


def _convert_policy(sub) -> None:
    cp = sub.add_parser("convert-policy", help="convert a torch .pt policy (and its .pt.json sidecar) to safetensors")
    cp.add_argument("source", metavar="OLD.pt", help="policy file written by torch (read with weights_only=True)")
    cp.add_argument("dest", metavar="NEW.safetensors", nargs="?",
                    help="output (default: OLD with the suffix .safetensors); its sidecar is NEW.safetensors.json")
    cp.add_argument("--force", action="store_true", help="replace NEW (and its sidecar) if it exists")
    _finish(cp, _app("convert_policy"), progress=False)


#: one function per command, each adding its parser (in the order ``robofish --help`` lists them)
COMMANDS = (_swim, _bench, _train, _sweep, _evaluate, _compare, _robustness, _seeds, _report, _tune_pid, _bag_eval, _convert_policy)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="robofish", description="Robotic fish: lamprey CPG + deep RL modulation")
    sub = p.add_subparsers(dest="cmd", required=True)
    for add in COMMANDS:
        add(sub)
    return p


def _error(cmd: str, message: str, code: int, extra: dict | None = None) -> int:
    print(f"robofish {cmd}: error: {message}", file=sys.stderr, flush=True)
    if _WANT_JSON:
        print(json.dumps({"error": message, "command": cmd, "exit_code": code, **(extra or {})}), flush=True)
    return code


def main(argv: list[str] | None = None) -> int:
    global _WANT_JSON
    argv = sys.argv[1:] if argv is None else list(argv)
    _WANT_JSON = "--json" in argv
    got = []

    def _int(signum, frame):  # numpy turns a KeyboardInterrupt inside its import into an ImportError
        got.append(signum)
        raise KeyboardInterrupt
    prev_int = signal.signal(signal.SIGINT, _int) if threading.current_thread() is threading.main_thread() else None
    try:
        from .apps.output import Terminated, interrupt_code
    except (KeyboardInterrupt, ImportError):
        if not got:
            raise
        print("robofish: interrupted (SIGINT) while starting", file=sys.stderr)
        return 130
    finally:
        if prev_int is not None:
            signal.signal(signal.SIGINT, prev_int)

    def _term(signum, frame):  # SIGTERM (kill, CI timeouts) unwinds like Ctrl-C, with its own exit code
        raise Terminated()
    prev = signal.signal(signal.SIGTERM, _term) if threading.current_thread() is threading.main_thread() else None
    prev_hook = sys.unraisablehook
    if prev is not None:
        sys.unraisablehook = _rearm_swallowed_interrupt
    cmd = next((x for x in argv if not x.startswith("-")), "")
    try:
        try:
            args = build_parser().parse_args(argv)  # imports the libraries the choices come from
        except KeyboardInterrupt as e:
            code, name = interrupt_code(e)
            return _error(cmd, f"interrupted ({name}) while starting", code, {"interrupted": name})
        cmd = args.cmd
        return args.func(args)
    except BrokenPipeError:  # output piped into `head`: stop quietly, as a Unix tool does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt as e:  # Ctrl-C / SIGTERM where the command has nothing of its own to write
        code, name = interrupt_code(e)
        return _error(cmd, f"interrupted ({name}) before it finished", code, {"interrupted": name})
    except (ValueError, OSError) as e:  # config errors are ValueErrors too; FileNotFoundError is an OSError
        return _error(cmd, str(e), 2)
    except Exception as e:  # a bug: the traceback for the report, and under --json still one JSON object
        if not _WANT_JSON:
            raise
        import traceback
        traceback.print_exc()
        return _error(cmd, f"internal error: {type(e).__name__}: {e}", 1)
    finally:
        if prev is not None:
            signal.signal(signal.SIGTERM, prev)
            sys.unraisablehook = prev_hook


def _rearm_swallowed_interrupt(unraisable) -> None:
    """A Ctrl-C / SIGTERM that landed in a C callback (numba's compiler, llvmlite's object cache) is
    printed and dropped by CPython ("Exception ignored ..."), and the command would run on and exit 0.
    Deliver the same signal again once the main thread has left this hook (see `_redeliver`)."""
    exc = unraisable.exc_value
    if not isinstance(exc, KeyboardInterrupt):
        sys.__unraisablehook__(unraisable)
        return
    from .apps.output import Terminated
    signum = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
    t = threading.Thread(target=_redeliver, name="redeliver-interrupt", daemon=True,
                         args=(signum, threading.get_ident(), _rearm_swallowed_interrupt.__code__))
    t.start()


#: How long `_redeliver` waits for the main thread to leave the hook before it sends the signal anyway.
REDELIVER_WAIT_S = 5.0


def _redeliver(signum: int, main_ident: int, hook_code) -> None:
    """Send `signum` to the main thread once no frame of `hook_code` is on its stack.

    A signal handled while the hook still runs raises inside the hook, and CPython drops that exception
    too ("Exception ignored in sys.unraisablehook"): a CI run saw exit 1 where 130 was due, the re-sent
    Ctrl-C lost that way on a loaded host (a fixed 10 ms delay was shorter than the main thread's
    time left in the hook). Once the hook's frame is gone the main thread cannot re-enter it without a
    new unraisable exception, so the signal, sent after that check, is handled outside it: in the command's
    code, or in another C callback, where it is swallowed and re-sent again the same way."""
    import _thread
    import time
    deadline = time.monotonic() + REDELIVER_WAIT_S
    while time.monotonic() < deadline:
        frame = sys._current_frames().get(main_ident)
        inside = False
        while frame is not None and not inside:
            inside, frame = frame.f_code is hook_code, frame.f_back
        del frame
        if not inside:
            break
        time.sleep(0.002)
    _thread.interrupt_main(signum)


if __name__ == "__main__":
    sys.exit(main())
