"""``robofish bench sim`` (simulator throughput: batched fish-steps per second, the cost of one single-fish
step) and ``robofish bench pendulum`` (our agents on Gymnasium's Pendulum-v1)."""

from __future__ import annotations

import time

import numpy as np

from ..core import layout
from ..core.sim import FishModel
from .output import emit, save_json


def bench_sim(envs: int = 1024, seconds: float = 5.0, substeps: int = 10) -> dict:
    if envs < 1:
        raise ValueError(f"--envs must be >= 1, got {envs}")
    if not seconds > 0:
        raise ValueError(f"--seconds must be > 0, got {seconds}")
    m = FishModel.from_config()
    rng = np.random.default_rng(0)
    S = m.initial_state(envs, psi=0.0)
    T = np.zeros(envs)
    INP = m.inputs(envs, lam=rng.uniform(-3, 3, envs), kappa=rng.uniform(0.6, 1.4, envs))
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
        "fish_steps_per_s": float(batched),
        "single_fish_step_us": float(single),
        "single_fish_step_inplace_us": float(inplace),
        "threads": int(numba.get_num_threads()),
        "dt_s": m.dt,
        "realtime_factor_single": float(m.dt * 1e6 / single),
    }


def command_sim(a) -> int:
    r = bench_sim(envs=a.envs, seconds=a.seconds)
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
