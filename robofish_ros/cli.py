"""``robofish``: the command-line entry point -- argument parsing only; each command runs in
:mod:`robofish_ros.apps`.

    robofish evaluate --protocol target --policy builtin:td3-target [--episodes N] [--seed S] [--out DIR] [--list] [--plot PNG]
    robofish compare --protocol target --policies builtin:td3-target pid ...
    robofish report [--out reports/] [--no-tune-pid]
    robofish train --task {target,obstacle,station} --algo {td3,ddpg,ppo,td3-nocpg} --out DIR [...]
    robofish tune-pid [--kp 0.5,1,...] [--ki ...] [--kd ...] [--seed 200] [--out DIR]
    robofish convert-policy OLD.pt [NEW.safetensors]
    robofish bench sim [--envs 1024] [--seconds 5]
    robofish bench pendulum --algo {td3,ppo} [--steps N] [--save JSON]
    robofish bench train [--minutes 20] [--sb3 | --sb3-only] [--save JSON]
    robofish bench graph [--episodes 10] [--rt-episodes 1] [--save JSON]
    robofish bag-eval BAG [--out DIR] [--list] [--plot PNG]
    robofish swim --duration 20 --bias 0 --freq-gain 1 [--plot out.png]

With ``--json`` the last line printed is one JSON object; bad arguments, files or configs exit 2
with a message that names the problem.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys


def _number(name, cast, ok, requirement):
    """argparse type: parse with ``cast`` and reject values failing ``ok`` with a message naming the flag."""
    def conv(text):
        try:
            v = cast(text)
        except ValueError:
            kind = "a whole number" if cast is int else "a number"
            raise argparse.ArgumentTypeError(f"{name} must be {kind}, got {text!r}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"{name} must be {requirement}, got {text!r}")
        return v
    return conv


def _positive(name):
    return _number(name, float, lambda v: v > 0 and math.isfinite(v), "> 0")


def _finite(name):
    return _number(name, float, math.isfinite, "finite")


def _pos_int(name):
    return _number(name, int, lambda v: v >= 1, ">= 1")


def _nonneg_int(name):
    return _number(name, int, lambda v: v >= 0, ">= 0")


def _fraction(name):
    return _number(name, float, lambda v: 0.0 <= v <= 1.0, "between 0 and 1")


def _floats(name):
    def conv(text):
        try:
            vals = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be comma-separated numbers, got {text!r}") from None
        if not all(math.isfinite(v) and v >= 0 for v in vals):
            raise argparse.ArgumentTypeError(f"{name} values must be finite and >= 0, got {text!r}")
        return vals
    return conv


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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="robofish", description="Robotic fish: lamprey CPG + deep RL modulation")
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("swim", help="open-loop swim from rest at fixed lambda, kappa")
    s.add_argument("--duration", type=_positive("--duration"), default=20.0, help="seconds (default 20)")
    s.add_argument("--bias", type=_finite("--bias"), default=0.0, help="turning bias lambda (> 0 turns left)")
    s.add_argument("--freq-gain", type=_positive("--freq-gain"), default=1.0, help="frequency gain kappa (eq. 29)")
    s.add_argument("--json", action="store_true", help="print a JSON object as the last line")
    s.add_argument("--plot", metavar="PNG", help="write a trajectory / joint / speed figure")
    s.set_defaults(func=_app("swim"))
    b = sub.add_parser("bench", help="benchmarks")
    bsub = b.add_subparsers(dest="what", required=True)
    bs = bsub.add_parser("sim", help="physics throughput")
    bs.add_argument("--envs", type=_pos_int("--envs"), default=1024)
    bs.add_argument("--seconds", type=_positive("--seconds"), default=5.0)
    _finish(bs, _app("bench", "command_sim"), progress=False)

    from .evaluation.protocols import PROTOCOLS
    from .learning.config import ALGOS, TD3Config
    t = sub.add_parser("train", help="train a policy (TD3, DDPG, PPO, TD3 without CPG) on a task")
    t.add_argument("--task", choices=("target", "obstacle", "station"), default="target")
    t.add_argument("--algo", choices=ALGOS, default="td3")
    t.add_argument("--out", required=True, help="run folder: logs, checkpoints, policy.safetensors")
    t.add_argument("--episodes", type=_pos_int("--episodes"), default=1000, help="training episodes, all fish together")
    t.add_argument("--minutes", type=_positive("--minutes"), help="wall-time budget (stops at whichever comes first)")
    t.add_argument("--seed", type=_nonneg_int("--seed"), default=0)
    t.add_argument("--num-fish", type=_pos_int("--num-fish"), default=8, help="fish simulated in parallel")
    t.add_argument("--utd", type=_positive("--utd"), default=0.5, help="gradient updates per transition (TD3/DDPG)")
    t.add_argument("--learning-starts", type=_nonneg_int("--learning-starts"), default=TD3Config.learning_starts,
                   help=f"random-action transitions before learning (TD3/DDPG; default {TD3Config.learning_starts})")
    t.add_argument("--eval-every", type=_pos_int("--eval-every"), default=200, help="episodes between evaluations")
    t.add_argument("--eval-seed", type=_nonneg_int("--eval-seed"), default=100,
                   help="validation protocol seed (the report uses 0 and 1)")
    t.add_argument("--stop-score", type=_fraction("--stop-score"), help="stop once the validation score reaches this")
    t.add_argument("--no-early-stop", action="store_true", help="train without the no-progress early stop")
    t.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    t.add_argument("--threads", type=_pos_int("--threads"), default=1, help="torch threads (1 is fastest for 128-unit nets)")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    t.add_argument("--force", action="store_true", help="start afresh even if OUT already holds a run")
    _finish(t, _app("train"))

    e = sub.add_parser("evaluate", help="run a policy on an evaluation protocol")
    e.add_argument("--protocol", choices=PROTOCOLS, default="target")
    e.add_argument("--policy", default="builtin:td3-target", help="builtin:NAME, pid, or a policy .safetensors path")
    e.add_argument("--episodes", type=_pos_int("--episodes"), help="first N episodes of the protocol (default all)")
    e.add_argument("--seed", type=_nonneg_int("--seed"), default=0, help="protocol seed (another seed = fresh draw)")
    e.add_argument("--out", help="folder for episodes.csv and summary.json")
    e.add_argument("--plot", metavar="PNG", help="write the trajectories figure")
    e.add_argument("--list", action="store_true", help="print one line per episode")
    _finish(e, _app("evaluate"))

    c = sub.add_parser("compare", help="paired McNemar and bootstrap comparison against the first policy")
    c.add_argument("--protocol", choices=PROTOCOLS, default="target")
    c.add_argument("--policies", nargs="+", required=True, help="reference first, e.g. builtin:td3-target pid")
    c.add_argument("--seed", type=_nonneg_int("--seed"), default=0)
    _finish(c, _app("compare"))

    rp = sub.add_parser("report", help="regenerate REPORT.md: every paper table as paper | ours, with figures")
    rp.add_argument("--out", default="reports", help="folder (default reports/)")
    rp.add_argument("--no-tune-pid", action="store_true", help="skip the retuned-PID row (saves ~30 s)")
    _finish(rp, _app("report"))

    from .apps.tune_pid import DEFAULT_GRID
    tp = sub.add_parser("tune-pid", help="grid-search PID-CPG gains on the target distribution")
    for k in ("kp", "ki", "kd"):
        tp.add_argument(f"--{k}", type=_floats(f"--{k}"), default=DEFAULT_GRID[k],
                        help=f"comma-separated values (default {','.join(f'{v:g}' for v in DEFAULT_GRID[k])})")
    tp.add_argument("--seed", type=_nonneg_int("--seed"), default=200, help="tuning seed (not a report seed)")
    tp.add_argument("--episodes", type=_pos_int("--episodes"), help="first N targets only")
    tp.add_argument("--out", help="folder for tune_pid.csv and tune_pid.png")
    _finish(tp, _app("tune_pid"))

    bp = bsub.add_parser("pendulum", help="our TD3/PPO on Gymnasium's Pendulum-v1 (solved: mean return >= -250)")
    bp.add_argument("--algo", choices=("td3", "ppo"), default="td3")
    bp.add_argument("--steps", type=_pos_int("--steps"), help="training steps (default: the documented budget)")
    bp.add_argument("--seed", type=_nonneg_int("--seed"), default=0)
    bp.add_argument("--save", metavar="JSON", help="also write the result here (the report reads reports/pendulum_ALGO.json)")
    _finish(bp, _app("bench", "command_pendulum"), progress=False)

    bt = bsub.add_parser("train", help="wall time for TD3-CPG to reach a success rate on the target benchmark")
    bt.add_argument("--minutes", type=_positive("--minutes"), default=20.0, help="budget per implementation")
    bt.add_argument("--target", type=_fraction("--target"), default=0.95, help="success rate to reach")
    bt.add_argument("--seed", type=_nonneg_int("--seed"), default=0)
    bt.add_argument("--sb3", action="store_true", help="also run Stable-Baselines3's TD3 under the same budget")
    bt.add_argument("--sb3-only", action="store_true", help="run only Stable-Baselines3's TD3 (more seeds of the reference)")
    bt.add_argument("--save", metavar="JSON", help="also write the result here (the report reads reports/bench_train.json)")
    _finish(bt, _app("bench_train"))

    bg = bsub.add_parser("graph", help="the ROS 2 node graph: real-time factor, period latency, messages/s, "
                         "real-time deadline misses, CPU per node")
    bg.add_argument("--episodes", type=_pos_int("--episodes"), default=10, help="lockstep target episodes (default 10)")
    bg.add_argument("--rt-episodes", type=_nonneg_int("--rt-episodes"), default=1,
                    help="episodes paced at real-time factor 1 for the deadline-miss rate (default 1; 0 skips)")
    bg.add_argument("--save", metavar="JSON", help="also write the result here")
    _finish(bg, _app("bench_graph"), progress=False)

    be = sub.add_parser("bag-eval", help="evaluation metrics of every episode in a bag recorded by the node graph")
    be.add_argument("bag", help="rosbag2 folder (scripts/run_stack.py writes RUN/bag)")
    be.add_argument("--out", help="folder for episodes.csv and summary.json")
    be.add_argument("--list", action="store_true", help="print one line per episode")
    be.add_argument("--plot", metavar="PNG", help="write the protocol's figure")
    _finish(be, _app("bag_eval"), progress=False)

    cp = sub.add_parser("convert-policy", help="convert a torch .pt policy (and its .pt.json sidecar) to safetensors")
    cp.add_argument("source", metavar="OLD.pt", help="policy file written by torch (read with weights_only=True)")
    cp.add_argument("dest", metavar="NEW.safetensors", nargs="?",
                    help="output (default: OLD with the suffix .safetensors); its sidecar is NEW.safetensors.json")
    _finish(cp, _app("convert_policy"), progress=False)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except BrokenPipeError:  # output piped into `head`: stop quietly, as a Unix tool does
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (ValueError, OSError) as e:  # config errors are ValueErrors too; FileNotFoundError is an OSError
        print(f"robofish {args.cmd}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
