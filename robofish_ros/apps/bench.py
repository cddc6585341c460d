"""``robofish bench sim`` (simulator throughput: batched fish-steps per second, the cost of one single-fish
step) and ``robofish bench pendulum`` (our agents on Gymnasium's Pendulum-v1)."""

from __future__ import annotations

import time

import numpy as np

from ..core import config as _config
from ..core import layout
from ..core.sim import FishModel
from .output import emit, save_json


#: the batch's CPG frequency factors when none is given: the station task's range, where the servos saturate
#: in the hard turns at the high end (kappa above about 1.1)
BENCH_KAPPA = (0.6, 1.4)


def bench_sim(envs: int = 1024, seconds: float = 5.0, substeps: int = 10, cfg: _config.Config | None = None,
              kappa: float | None = None) -> dict:
    """Fish-steps per second of one batch (lambda drawn in +-3; kappa drawn in BENCH_KAPPA, or ``kappa`` for
    every fish), and one fish's step time. ``cfg``: the model's configuration (default: config/)."""
    if envs < 1:
        raise ValueError(f"--envs must be >= 1, got {envs}")
    if not seconds > 0:
        raise ValueError(f"--seconds must be > 0, got {seconds}")
    m = FishModel.from_config(cfg)
    rng = np.random.default_rng(0)
    S = m.initial_state(envs, psi=0.0)
    T = np.zeros(envs)
    lam = rng.uniform(-3, 3, envs)
    kap = rng.uniform(*BENCH_KAPPA, envs) if kappa is None else np.full(envs, float(kappa))
    INP = m.inputs(envs, lam=lam, kappa=kap)
    CP = np.zeros((envs, layout.CURRENT_DIM))
    m.advance(S, T, INP, CP, substeps)  # compile / warm up
    steps = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        m.advance(S, T, INP, CP, substeps)
        steps += substeps
    batched = envs * steps / (time.perf_counter() - t0)
    # one fish, one physics step per call, through the public single-fish API
    s1 = m.initial_state(1)[0]
    inp1 = m.inputs(1)[0]
    cp1 = np.zeros(layout.CURRENT_DIM)
    t1 = 0.0
    for _ in range(200):
        s1, t1 = m.step(s1, t1, inp1, cp1, 1)
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < min(seconds, 2.0):
        s1, t1 = m.step(s1, t1, inp1, cp1, 1)
        n += 1
    single = (time.perf_counter() - t0) / n * 1e6
    # the same, arrays kept (what an environment's inner loop pays)
    S1 = m.initial_state(1)
    T1 = np.zeros(1)
    I1 = m.inputs(1)
    C1 = np.zeros((1, layout.CURRENT_DIM))
    k = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < min(seconds, 2.0):
        m.advance(S1, T1, I1, C1, 1)
        k += 1
    inplace = (time.perf_counter() - t0) / k * 1e6
    import numba

    return {
        "envs": envs,
        "kappa": list(BENCH_KAPPA) if kappa is None else float(kappa),
        "envelope": int((cfg if cfg is not None else _config.default()).num("fish.joint_actuator.envelope")),
        "fish_steps_per_s": float(batched),
        "single_fish_step_us": float(single),
        "single_fish_step_inplace_us": float(inplace),
        "threads": int(numba.get_num_threads()),
        "dt_s": m.dt,
        "realtime_factor_single": float(m.dt * 1e6 / single),
    }


def bench_envelopes(envelopes, rounds: int, envs: int, seconds: float, kappa: float | None = None) -> dict:
    """``bench_sim`` under each ``fish.joint_actuator.envelope`` in turn, ``rounds`` times over (alternating,
    so that the host's drift falls on every envelope alike): per envelope its rounds' fish-steps/s."""
    base = _config.default()
    runs = {str(e): [] for e in envelopes}
    for _ in range(rounds):
        for e in envelopes:
            r = bench_sim(envs, seconds, cfg=base.override("fish.joint_actuator.envelope", int(e)), kappa=kappa)
            runs[str(e)].append(r["fish_steps_per_s"])
    return {"envs": envs, "seconds": seconds, "rounds": rounds, "threads": r["threads"],
            "kappa": list(BENCH_KAPPA) if kappa is None else float(kappa),
            "envelopes": {e: {"fish_steps_per_s": v, "min": min(v), "median": float(np.median(v)), "max": max(v)}
                          for e, v in runs.items()}}


def command_sim(a) -> int:
    if a.envelopes:
        r = bench_envelopes(a.envelopes, a.rounds, a.envs, a.seconds, a.kappa)
        kap = f"kappa {r['kappa']:g}" if a.kappa is not None else "kappa in {:g}-{:g}".format(*BENCH_KAPPA)
        lines = [f"bench sim: {r['envs']} fish, {kap}, {r['threads']} threads, {r['rounds']} rounds alternating"]
        lines += [f"  envelope {e}: {v['median']:,.0f} fish-steps/s median ({v['min']:,.0f} to {v['max']:,.0f})"
                  for e, v in r["envelopes"].items()]
        save_json(a.save, r, lines)
        emit(r, a.json, lines)
        return 0
    r = bench_sim(envs=a.envs, seconds=a.seconds, kappa=a.kappa)
    save_json(a.save, r, [])
    lines = [
        f"bench sim: {r['envs']} fish batched on {r['threads']} threads, RK4 dt = {r['dt_s']} s",
        f"  batched                {r['fish_steps_per_s']:,.0f} fish-steps/s",
        f"  single fish, 1 step    {r['single_fish_step_us']:.1f} us per call  ({r['realtime_factor_single']:.0f}x real time)",
        f"  single fish, in place  {r['single_fish_step_inplace_us']:.1f} us per step",
    ]
    emit(r, a.json, lines)
    return 0


def command_pendulum(a) -> int:
    from ..learning.pendulum import solve

    r = solve(a.algo, steps=a.steps, seed=a.seed)
    lines = [f"Pendulum-v1, {r['algo']}: {r['train_steps']:,} steps in {r['wall_s']:.0f} s -> mean return "
             f"{r['mean_return']:.1f} +- {r['std_return']:.1f} over {r['episodes']} episodes "
             f"({'solved' if r['solved'] else 'NOT solved'}, threshold {r['threshold']:g})"]
    save_json(a.save, r, lines)
    emit(r, a.json, lines)
    return 0 if r["solved"] else 1
