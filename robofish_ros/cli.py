"""``robofish``: the command-line entry point.

    robofish swim --duration 20 --bias 0 --freq-gain 1 [--json] [--plot out.png]
    robofish bench sim [--envs 1024] [--seconds 5] [--json]

With ``--json`` the last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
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


def _print(result: dict, as_json: bool, lines: list[str]) -> None:
    if not as_json:
        print("\n".join(lines))
    else:
        for ln in lines:
            print(ln)
        print(json.dumps(result))


def cmd_swim(a) -> int:
    from .core.openloop import gait_metrics, simulate

    run = simulate(a.duration, bias=a.bias, freq_gain=a.freq_gain)
    m = gait_metrics(run)
    m.update(duration_s=a.duration, bias=a.bias, freq_gain=a.freq_gain)
    lines = [
        f"open-loop swim: lambda = {a.bias:g}, kappa = {a.freq_gain:g}, {a.duration:g} s from rest",
        f"  mean speed (2nd half)  {m['mean_speed_mps']:.3f} m/s   (net {m['net_speed_mps']:.3f} m/s)",
        f"  tail beat              {m['tail_beat_hz']:.3f} Hz   (estimator f_hat {m['f_hat_hz']:.3f} Hz)",
        f"  joint amplitude        {m['joint_amplitude_deg'][0]:.1f} / {m['joint_amplitude_deg'][1]:.1f} deg"
        f"   (max |theta| {m['joint_max_abs_deg'][0]:.1f} / {m['joint_max_abs_deg'][1]:.1f} deg)",
        f"  phase lag joint 2      {m['phase_lag_deg']:.1f} deg behind joint 1",
        f"  mean yaw rate          {m['mean_yaw_rate_dps']:.2f} deg/s",
        f"  tail-tip amplitude     {m['A_hat_m']:.3f} m,  energy proxy {m['energy_proxy_m2ps']:.3f} m^2/s",
    ]
    if a.plot:
        from .plots import swim_figure

        p = swim_figure(run, m, a.plot, title=f"open-loop swim, lambda={a.bias:g}, kappa={a.freq_gain:g}")
        m["plot"] = str(p)
        lines.append(f"  figure                 {p}")
    _print(m, a.json, lines)
    return 0


def cmd_bench(a) -> int:
    from .bench import bench_sim

    r = bench_sim(envs=a.envs, seconds=a.seconds)
    lines = [
        f"bench sim: {r['envs']} fish batched on {r['threads']} threads, RK4 dt = {r['dt_s']} s",
        f"  batched                {r['fish_steps_per_s']:,.0f} fish-steps/s",
        f"  single fish, 1 step    {r['single_fish_step_us']:.1f} us per call  ({r['realtime_factor_single']:.0f}x real time)",
        f"  single fish, in place  {r['single_fish_step_inplace_us']:.1f} us per step",
    ]
    _print(r, a.json, lines)
    return 0


def _nonneg_int(name):
    return _number(name, int, lambda v: v >= 0, ">= 0")


def _fraction(name):
    return _number(name, float, lambda v: 0.0 <= v <= 1.0, "between 0 and 1")


def json_safe(o):
    """NaN/inf -> None so the JSON line is strict JSON."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if hasattr(o, "item"):
        return json_safe(o.item())
    return o


def cmd_train(a) -> int:
    from .learning.train import TrainArgs, train

    ta = TrainArgs(task=a.task, algo=a.algo, out=a.out, episodes=a.episodes, minutes=a.minutes, seed=a.seed,
                   num_fish=a.num_fish, utd=a.utd, learning_starts=a.learning_starts, eval_every=a.eval_every,
                   eval_seed=a.eval_seed, stop_score=a.stop_score, early_stop=not a.no_early_stop,
                   device=a.device, threads=a.threads, resume=a.resume, force=a.force,
                   progress=not a.no_progress)
    r = train(ta)
    lines = [f"train {r['algo']} on {r['task']}: {r['episodes']} episodes, {r['env_steps']:,} transitions, "
             f"{r['updates']:,} updates in {r['wall_s']:.0f} s ({r['stop_reason']})",
             f"  best validation score {r['best_validation_score']:.3f}; policy {r['policy']}"]
    _print(json_safe(r), a.json, lines)
    return 0


def cmd_evaluate(a) -> int:
    from .evaluation.evaluate import evaluate_cli

    r, lines = evaluate_cli(a.protocol, a.policy, a.episodes, a.seed, a.out, progress=not a.no_progress,
                            plot=a.plot, per_episode=a.list)
    _print(json_safe(r), a.json, lines)
    return 0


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


def cmd_tune_pid(a) -> int:
    from pathlib import Path

    from .learning.tune_pid import grid_search, write

    rows = grid_search(a.kp, a.ki, a.kd, seed=a.seed, episodes=a.episodes, progress=not a.no_progress)
    paper = next((r for r in rows if (r["kp"], r["ki"], r["kd"]) == (1.65, 0.07, 0.25)), None)
    b = rows[0]
    lines = [f"tune-pid: {len(rows)} gain sets on the target distribution (seed {a.seed})",
             f"  best   Kp {b['kp']:g} Ki {b['ki']:g} Kd {b['kd']:g}: success {100 * b['success_rate']:.0f} %, "
             f"arrival {b['arrival_time_mean_s']:.2f} s"]
    if paper:
        lines.append(f"  paper  Kp 1.65 Ki 0.07 Kd 0.25: success {100 * paper['success_rate']:.0f} %, rank {paper['rank']}")
    res = {"best": b, "paper_gains": paper, "grid_size": len(rows), "seed": a.seed}
    if a.out:
        files = write(rows, Path(a.out))
        lines.append("  wrote " + ", ".join(str(f) for f in files))
        res["files"] = [str(f) for f in files]
    _print(json_safe(res), a.json, lines)
    return 0


def _save_json(path, result, lines) -> None:
    if path:
        from pathlib import Path
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps({**result, "machine": _machine()}, indent=2))
        lines.append(f"  wrote {p}")


def _machine() -> str:
    import os
    import platform
    return f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"


def cmd_bench_pendulum(a) -> int:
    from .learning.pendulum import solve

    r = solve(a.algo, steps=a.steps, seed=a.seed)
    lines = [f"Pendulum-v1, {r['algo']}: {r['train_steps']:,} steps in {r['wall_s']:.0f} s -> mean return "
             f"{r['mean_return']:.1f} +- {r['std_return']:.1f} over {r['episodes']} episodes "
             f"({'solved' if r['solved'] else 'NOT solved'}, threshold {r['threshold']:g})"]
    _save_json(a.save, r, lines)
    _print(r, a.json, lines)
    return 0 if r["solved"] else 1


def cmd_bench_train(a) -> int:
    from .learning import speed_bench

    res = {"minutes_budget": a.minutes, "target_success": a.target, "seed": a.seed}
    if not a.sb3_only:
        res["ours"] = speed_bench.ours(a.minutes, a.target, a.seed, progress=not a.no_progress)
    o = res.get("ours")

    def line(r):
        got = f"{r['time_to_target_s']:.0f} s to {100 * a.target:.0f} %" if r["reached"] else \
            f"did not reach {100 * a.target:.0f} % in {a.minutes:g} min (best {100 * r['best_score']:.0f} %)"
        return f"  {r['impl']:<24} {got}"
    lines = [f"bench train: TD3-CPG on the target benchmark (seed 0), budget {a.minutes:g} min"]
    if o is not None:
        lines.append(line(o))
    if a.sb3 or a.sb3_only:
        res["sb3"] = s = speed_bench.sb3(a.minutes, a.target, a.seed)
        lines.append(line(s))
        t_s = s["time_to_target_s"] if s["reached"] else 60.0 * a.minutes
        if o is not None and o["reached"]:
            res["speedup_vs_sb3"] = t_s / o["time_to_target_s"]
            lines.append(f"  speed-up vs SB3 {'' if s['reached'] else '>= '}{res['speedup_vs_sb3']:.2f}x")
    _save_json(a.save, json_safe(res), lines)
    _print(json_safe(res), a.json, lines)
    return 0


def cmd_compare(a) -> int:
    from .evaluation.compare import compare

    r = compare(a.protocol, a.policies, a.seed, progress=not a.no_progress)
    lines = [f"compare on {a.protocol} (seed {a.seed}), reference {a.policies[0]}"]
    for s in r["summaries"]:
        lines.append(f"  {s['policy']:<26} {s['successes']:>3}/{s['episodes']}  arrival {s['arrival_time_mean_s']:.2f} s")
    for c in r["comparisons"]:
        lines.append(f"  vs {c['policy']}: success diff {100 * c['success_rate_difference']:+.1f} %  discordant "
                     f"{c['a_only']}/{c['b_only']}  McNemar p {c['mcnemar_p']:.3g} (exact {c['mcnemar_exact_p']:.3g})")
        for m in c["metrics"].values():
            lo, hi = m["bootstrap_ci"]
            lines.append(f"      {m['label']:<22} {m['mean_difference']:+.3f}  [{lo:+.3f}, {hi:+.3f}]")
    _print(json_safe(r), a.json, lines)
    return 0


def cmd_report(a) -> int:
    import time

    from .evaluation.report import generate

    t0 = time.time()
    path = generate(a.out, progress=not a.no_progress, tune_pid=not a.no_tune_pid)
    r = {"report": str(path), "wall_s": round(time.time() - t0, 1)}
    _print(r, a.json, [f"report: wrote {path} in {r['wall_s']:.0f} s"])
    return 0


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
    s.set_defaults(func=cmd_swim)
    b = sub.add_parser("bench", help="benchmarks")
    bsub = b.add_subparsers(dest="what", required=True)
    bs = bsub.add_parser("sim", help="physics throughput")
    bs.add_argument("--envs", type=_pos_int("--envs"), default=1024)
    bs.add_argument("--seconds", type=_positive("--seconds"), default=5.0)
    _finish(bs, cmd_bench, progress=False)

    from .evaluation.protocols import PROTOCOLS
    from .learning.train import ALGOS
    t = sub.add_parser("train", help="train a policy (TD3, DDPG, PPO, TD3 without CPG) on a task")
    t.add_argument("--task", choices=("target", "obstacle", "station"), default="target")
    t.add_argument("--algo", choices=ALGOS, default="td3")
    t.add_argument("--out", required=True, help="run folder: logs, checkpoints, policy.pt")
    t.add_argument("--episodes", type=_pos_int("--episodes"), default=1000, help="training episodes, all fish together")
    t.add_argument("--minutes", type=_positive("--minutes"), help="wall-time budget (stops at whichever comes first)")
    t.add_argument("--seed", type=_nonneg_int("--seed"), default=0)
    t.add_argument("--num-fish", type=_pos_int("--num-fish"), default=8, help="fish simulated in parallel")
    t.add_argument("--utd", type=_positive("--utd"), default=0.5, help="gradient updates per transition (TD3/DDPG)")
    t.add_argument("--learning-starts", type=_nonneg_int("--learning-starts"), default=4000,
                   help="random-action transitions before learning (TD3/DDPG)")
    t.add_argument("--eval-every", type=_pos_int("--eval-every"), default=200, help="episodes between evaluations")
    t.add_argument("--eval-seed", type=_nonneg_int("--eval-seed"), default=100,
                   help="validation protocol seed (the report uses 0 and 1)")
    t.add_argument("--stop-score", type=_fraction("--stop-score"), help="stop once the validation score reaches this")
    t.add_argument("--no-early-stop", action="store_true", help="train without the no-progress early stop")
    t.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    t.add_argument("--threads", type=_pos_int("--threads"), default=1, help="torch threads (1 is fastest for 128-unit nets)")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    t.add_argument("--force", action="store_true", help="start afresh even if OUT already holds a run")
    _finish(t, cmd_train)

    e = sub.add_parser("evaluate", help="run a policy on an evaluation protocol")
    e.add_argument("--protocol", choices=PROTOCOLS, default="target")
    e.add_argument("--policy", default="builtin:td3-target", help="builtin:NAME, pid, or a policy .pt path")
    e.add_argument("--episodes", type=_pos_int("--episodes"), help="first N episodes of the protocol (default all)")
    e.add_argument("--seed", type=_nonneg_int("--seed"), default=0, help="protocol seed (another seed = fresh draw)")
    e.add_argument("--out", help="folder for episodes.csv and summary.json")
    e.add_argument("--plot", metavar="PNG", help="write the trajectories figure")
    e.add_argument("--list", action="store_true", help="print one line per episode")
    _finish(e, cmd_evaluate)

    c = sub.add_parser("compare", help="paired McNemar and bootstrap comparison against the first policy")
    c.add_argument("--protocol", choices=PROTOCOLS, default="target")
    c.add_argument("--policies", nargs="+", required=True, help="reference first, e.g. builtin:td3-target pid")
    c.add_argument("--seed", type=_nonneg_int("--seed"), default=0)
    _finish(c, cmd_compare)

    rp = sub.add_parser("report", help="regenerate REPORT.md: every paper table as paper | ours, with figures")
    rp.add_argument("--out", default="reports", help="folder (default reports/)")
    rp.add_argument("--no-tune-pid", action="store_true", help="skip the retuned-PID row (saves ~30 s)")
    _finish(rp, cmd_report)

    from .learning.tune_pid import DEFAULT_GRID
    tp = sub.add_parser("tune-pid", help="grid-search PID-CPG gains on the target distribution")
    for k in ("kp", "ki", "kd"):
        tp.add_argument(f"--{k}", type=_floats(f"--{k}"), default=DEFAULT_GRID[k],
                        help=f"comma-separated values (default {','.join(f'{v:g}' for v in DEFAULT_GRID[k])})")
    tp.add_argument("--seed", type=_nonneg_int("--seed"), default=200, help="tuning seed (not a report seed)")
    tp.add_argument("--episodes", type=_pos_int("--episodes"), help="first N targets only")
    tp.add_argument("--out", help="folder for tune_pid.csv and tune_pid.png")
    _finish(tp, cmd_tune_pid)

    bp = bsub.add_parser("pendulum", help="our TD3/PPO on Gymnasium's Pendulum-v1 (solved: mean return >= -250)")
    bp.add_argument("--algo", choices=("td3", "ppo"), default="td3")
    bp.add_argument("--steps", type=_pos_int("--steps"), help="training steps (default: the documented budget)")
    bp.add_argument("--seed", type=_nonneg_int("--seed"), default=0)
    bp.add_argument("--save", metavar="JSON", help="also write the result here (the report reads reports/pendulum_ALGO.json)")
    _finish(bp, cmd_bench_pendulum, progress=False)

    bt = bsub.add_parser("train", help="wall time for TD3-CPG to reach a success rate on the target benchmark")
    bt.add_argument("--minutes", type=_positive("--minutes"), default=20.0, help="budget per implementation")
    bt.add_argument("--target", type=_fraction("--target"), default=0.95, help="success rate to reach")
    bt.add_argument("--seed", type=_nonneg_int("--seed"), default=0)
    bt.add_argument("--sb3", action="store_true", help="also run Stable-Baselines3's TD3 under the same budget")
    bt.add_argument("--sb3-only", action="store_true", help="run only Stable-Baselines3's TD3 (more seeds of the reference)")
    bt.add_argument("--save", metavar="JSON", help="also write the result here (the report reads reports/bench_train.json)")
    _finish(bt, cmd_bench_train)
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
