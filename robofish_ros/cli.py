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
    bs.add_argument("--json", action="store_true")
    bs.set_defaults(func=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, OSError) as e:  # config errors are ValueErrors too
        print(f"robofish {args.cmd}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
