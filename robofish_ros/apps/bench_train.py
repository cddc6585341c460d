"""``robofish bench train``: wall time until TD3-CPG reaches a success rate on the target benchmark.

Ours: ``robofish train --task target --algo td3`` with its defaults (32 fish, 1 update per 8
transitions, lr 1e-3, 3-step returns, the Polyak-averaged actor validated; :mod:`robofish_ros.learning.config`),
evaluated every ``eval_every`` finished episodes on the target benchmark itself (seed 0, 100
targets, no early stop); the clock includes the evaluations. Reference: Stable-Baselines3's TD3 on
the same environment (``RoboFishEnv``, early stop on) with the paper's hyperparameters (two 128-unit
layers, batch 256, gamma 0.99, tau 5e-3, lr 3e-4, one-step targets: :class:`~robofish_ros.learning.config.TD3Config`'s
defaults) and, for what the paper leaves open, the setup the training-speed issue measured it in:
8 fish as a ``DummyVecEnv``, 0.5 gradient updates per transition, 4000 random transitions first.
It is evaluated by the same runner on the same benchmark at the same cadence as ours. Both sides
run with the same torch threads.
"""

from __future__ import annotations

import math
import os
import signal
import tempfile
import time

import numpy as np
import torch

from ..core import config as _config
from ..core import protocols
from ..evaluation import runner
from ..evaluation.evaluate import evaluate
from ..learning.config import MAX_EPISODES, TD3Config
from ..learning.train import POLICY_FILE, TrainArgs, td3_config
from .ring_probe import RESULT_KEY as RING_KEY
from .output import Terminated, emit, json_safe, machine, save_json
from .training import EVAL_EVERY, EVAL_SEED, SB3_NUM_FISH, SB3_UTD, THREADS, THREADS_BATCHED, settings, train

#: what ``bench train --num-fish/--utd/--lr/--n-step/--deploy`` may change on our side (an ablation of the recipe)
RECIPE = ("num_fish", "utd", "lr", "n_step", "deploy")

#: ``bench train --task obstacle|station``: each task's shipped TD3-CPG training command
#: (scripts/train_all.sh, whose test checks the two agree) and its validation bar, the score that command
#: stops at (``--stop-score``), and for station its gust aim too (``--stop-aims gust=0.99``). Station: 0.975,
#: just under the mean of the margins the training-speed issue asks for on seeds the policy never saw (97 %
#: constant, 99 % gust; at 0.98 one seed needed more than 3 min: reports/station_probes/stop_score_0.98.json),
#: and the gust's lower 95 % bootstrap bound at least its aim on both validation draws: the score alone stopped
#: seed 0 at a policy at 98.6 % in the gust on protocol seed 0 (a draw of 100 episodes moves one policy's figure by
#: up to a point: reports/station_probes/draws.json). The constant current on its bound too left three seeds short of it in 3 min, their policies
#: at 98.9-99.5 % there (reports/station_probes/stop_aims_constant_and_gust.json; docs/training.md).
#: Obstacle: 0.99, circle and rectangles each at least 0.98 (the mean of
#: their shipped bars, 0.95, let a checkpoint pass at 94 % circle validation success that had 7 %
#: collisions on the circle benchmark, below the shipped policy's bars; docs/training.md). These runs
#: are validated as ``robofish train`` validates (seed 100, the second draw of the selection rule at
#: 1100), not on the report's seeds; target keeps its benchmark on seed 0 (the module doc).
#: ``protocols``: each run's chosen policy is then evaluated on the report's protocols of its task (protocol
#: seed 0, which no training run validates on): what the policy does on episodes it never saw, the
#: figure the shipped bars are judged by. ``aims``: what each seed's chosen policy should reach on those
#: protocols (config/protocols.yaml ``bars``: obstacle the shipped policy's success bars, station the
#: training-speed issue's margins above the shipped bars).
_BAR = _config.default()
TASK_RUNS = {
    "obstacle": {"recipe": {"n_step": 1}, "eval_every": 100, "bar": 0.99, "threads": 1,
                 "protocols": ("circle", "rect"), "figure": "success_rate",
                 "aims": {"circle": _BAR.num("protocols.bars.circle_success"),
                          "rect": _BAR.num("protocols.bars.rect_success")}},
    "station": {"recipe": {"n_step": 3}, "eval_every": 100, "bar": 0.975, "threads": 1,
                "protocols": ("constant", "gust"), "figure": "stay_ratio_mean",
                "aims": {"constant": _BAR.num("protocols.bars.station_margin_constant"),
                         "gust": _BAR.num("protocols.bars.station_margin_gust")}},
}
# station stops at its gust aim itself too (--stop-aims): the gust's lower 95 % bound on both validation draws
TASK_RUNS["station"]["stop_aims"] = f"gust={TASK_RUNS['station']['aims']['gust']:g}"
#: the protocol seed the chosen policies are evaluated on (the report's)
PROTOCOL_SEED = 0
TRAIN_EVAL_SEED = TrainArgs.eval_seed


def _args(out: str, minutes: float, target: float | None, seed: int, eval_every: int, progress: bool = False,
          seeds: tuple[int, ...] | None = None, recipe: dict | None = None, task: str = "target",
          background: bool = False, threads: int | None = None, stop_aims: str | None = None) -> TrainArgs:
    """Our side's run: ``robofish train --task TASK --algo td3`` with its defaults (``recipe`` changes some).
    ``background``: validation in a second process, as ``robofish train`` does by default; off where the
    run is compared with the Stable-Baselines3 reference (which validates in its own process) or shares
    the machine with another run (``--jobs 2``: a core each)."""
    return TrainArgs(task=task, algo="td3", out=out, episodes=MAX_EPISODES, minutes=minutes, seed=seed, seeds=seeds,
                     eval_every=eval_every, eval_seed=EVAL_SEED if task == "target" else TRAIN_EVAL_SEED,
                     stop_score=target, stop_aims=stop_aims, threads=threads or (THREADS_BATCHED if seeds else THREADS),
                     progress=progress, background_validation=background, **(recipe or {}))


def sb3_hyperparameters(c: TD3Config, num_fish: int) -> dict:
    """Stable-Baselines3 TD3 keyword arguments equal to our TD3Config (one optimiser learning rate in SB3)."""
    if c.actor_lr != c.critic_lr:
        raise ValueError(f"Stable-Baselines3 uses one learning rate; TD3Config has actor {c.actor_lr}, critic {c.critic_lr}")
    if not c.twin_critics:
        raise ValueError("the Stable-Baselines3 reference is TD3 (twin critics)")
    if c.n_step != 1:
        raise ValueError(f"the Stable-Baselines3 reference keeps the paper's one-step targets, got n_step {c.n_step}")
    return dict(learning_rate=c.actor_lr, buffer_size=c.buffer_size, learning_starts=c.learning_starts,
                batch_size=c.batch_size, tau=c.tau, gamma=c.gamma, train_freq=1,
                gradient_steps=max(1, int(round(c.updates_per_step * num_fish))),
                policy_delay=c.policy_delay, target_policy_noise=c.policy_noise, target_noise_clip=c.noise_clip,
                policy_kwargs={"net_arch": [c.hidden, c.hidden]})


def ours(minutes: float, target: float | None, seed: int = 0, eval_every: int = EVAL_EVERY, progress: bool = False,
         seeds: tuple[int, ...] | None = None, recipe: dict | None = None, task: str = "target",
         background: bool = False, threads: int | None = None, judge_on: tuple[str, ...] = (),
         stop_aims: str | None = None) -> dict:
    """One seed's run, or with ``seeds`` one K-seed batched run (then ``per_seed`` and the time until all reached).
    It reaches its bar at the first confirmed score of ``target``, or with ``stop_aims`` (``--stop-aims``) at the
    first validation that met the aims (and ``target`` if one is given too).

    Besides the wall time to the bar it states the process CPU time of the whole run and the machine's
    1-minute load before and after (the wall time on a shared machine depends on both). ``judge_on``
    (one-seed runs): the chosen policy's summary on each of them at :data:`PROTOCOL_SEED`, after the clock."""
    load0, cpu0, child0 = os.getloadavg()[0], time.process_time(), _children_cpu()
    with tempfile.TemporaryDirectory() as d:
        r = train(_args(d, minutes, target, seed, eval_every, progress, seeds, recipe, task, background, threads,
                        stop_aims))
        # the validation process's CPU time too (it has ended and been waited for by now)
        cpu_s, load1 = time.process_time() - cpu0 + _children_cpu() - child0, os.getloadavg()[0]
        if r.get("interrupted"):  # Ctrl-C / SIGTERM stopped our side: no benchmark result, exit 130 / 143
            raise Terminated() if r["interrupted"] == "SIGTERM" else KeyboardInterrupt()
        chosen = {p: _protocol_figures(p, os.path.join(d, POLICY_FILE)) for p in judge_on} if not seeds else {}

    def one(s):
        # a fresh run's one stop rule (the score bar, with any aims): the first time it was met
        reached = [float(v) for v in s.get("first_time_to_stop_s", {}).values()]
        return {"seed": s.get("seed", seed), "reached": bool(reached), "time_to_target_s": min(reached) if reached else None,
                "best_score": s["best_validation_score"], "episodes": s["episodes"]}
    if not seeds:
        return {"impl": "robofish_ros TD3", **one(r), "wall_s": r["wall_s"], "updates": r["updates"],
                "cpu_s": round(cpu_s, 1), "load_1min": [round(load0, 2), round(load1, 2)],
                "stop_reason": r["stop_reason"], **({"protocols": chosen} if chosen else {})}
    per = [one(s) for s in r["per_seed"]]
    every = all(p["reached"] for p in per)
    return {"impl": f"robofish_ros TD3, {len(seeds)} seeds batched", "seeds": list(seeds), "per_seed": per,
            "reached": every, "time_to_target_s": max(p["time_to_target_s"] for p in per) if every else None,
            "wall_s": r["wall_s"], "updates": r["updates"], "threads": THREADS_BATCHED}


#: what :func:`_protocol_figures` keeps of a protocol's summary
PROTOCOL_KEYS = ("episodes", "success_rate", "stay_ratio_mean", "stay_ratio_bootstrap_ci", "collision_rate",
                 "min_com_clearance_mean_m")


def _protocol_figures(protocol: str, policy_path: str) -> dict:
    """The chosen policy (``policy.safetensors`` of the run) on ``protocol`` at :data:`PROTOCOL_SEED`."""
    if not os.path.exists(policy_path):  # no validation chose one (the budget ran out before the first)
        return {"policy": None}
    summary = evaluate(protocol, policy_path, seed=PROTOCOL_SEED)[1]
    return {k: summary[k] for k in PROTOCOL_KEYS if summary.get(k) is not None}


def _children_cpu() -> float:
    import resource
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


class _SB3Policy:
    direct = False
    frequency = False
    obs_dim = 12
    act_dim = 1

    def __init__(self, model):
        self.model, self.name = model, "sb3-td3"

    def reset(self, n):
        pass

    def act(self, obs, info):
        a, _ = self.model.predict(obs, deterministic=True)
        return a


def sb3(minutes: float, target: float, seed: int = 0, num_fish: int = SB3_NUM_FISH, utd: float = SB3_UTD,
        eval_every: int = EVAL_EVERY) -> dict:
    try:
        from stable_baselines3 import TD3 as SB3TD3
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.noise import NormalActionNoise
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError as e:
        raise RuntimeError("bench train --sb3 needs stable-baselines3 (pip install -e '.[dev]')") from e
    from ..envs import RoboFishEnv
    torch.set_num_threads(THREADS)
    cfg = _config.default()
    bench = protocols.build("target", 0, cfg)
    venv = DummyVecEnv([lambda: RoboFishEnv("target", early_stop=True) for _ in range(num_fish)])
    venv.seed(seed)
    c = TD3Config(updates_per_step=utd)  # the paper's hyperparameters
    model = SB3TD3("MlpPolicy", venv, **sb3_hyperparameters(c, num_fish),
                   action_noise=NormalActionNoise(np.zeros(1), c.exploration_noise * np.ones(1)),
                   seed=seed, device="cpu", verbose=0)
    log = {"best": -math.inf, "reached": None, "evals": 0, "episodes": None}
    t0 = time.time()

    class Cb(BaseCallback):
        """Evaluates on the same cadence as ours: every ``eval_every`` finished episodes."""

        def __init__(self):
            super().__init__()
            self.episodes, self.next = 0, eval_every

        def _on_step(self):
            self.episodes += int(np.sum(self.locals["dones"]))
            if self.episodes >= self.next:
                self.next += eval_every
                s = runner.summarize(runner.run(_SB3Policy(self.model), bench, cfg), cfg)["success_rate"]
                log["evals"] += 1
                log["best"] = max(log["best"], s)
                if s >= target and log["reached"] is None:
                    log["reached"] = time.time() - t0
                    log["episodes"] = self.episodes
                    return False
            return time.time() - t0 < 60.0 * minutes

    model.learn(total_timesteps=10**9, callback=Cb())
    return {"impl": "stable-baselines3 TD3", "reached": log["reached"] is not None,
            "time_to_target_s": log["reached"], "best_score": log["best"], "wall_s": round(time.time() - t0, 1),
            "updates": int(model._n_updates), "transitions": int(model.num_timesteps), "episodes": log["episodes"]}


def profile(seconds: float = 2.0) -> dict:
    """Where a run's wall time goes: one gradient update (K = 1 and 5 seeds, 1 and all threads), one
    vector step of the default fish, one validation of the target benchmark."""
    from ..core import config as cfgmod
    from ..envs import RoboFishVectorEnv
    from ..evaluation.validation import Validator
    from ..learning.policies import from_agent
    from ..learning.td3 import TD3

    def per_call(f) -> float:
        for _ in range(5):
            f()
        t, n = time.perf_counter(), 0
        while time.perf_counter() - t < seconds:
            f()
            n += 1
        return 1e3 * (time.perf_counter() - t) / n
    c = TD3Config()
    rng = np.random.default_rng(0)
    out = {}
    for threads in sorted({1, THREADS_BATCHED}):
        torch.set_num_threads(threads)
        for K in (1, 5):
            ag = TD3(12, 1, c, seeds=list(range(K)))
            b = tuple(torch.as_tensor(x, dtype=torch.float32) for x in (
                rng.standard_normal((K, c.batch_size, 12)), rng.uniform(-1, 1, (K, c.batch_size, 1)),
                rng.standard_normal((K, c.batch_size)), rng.standard_normal((K, c.batch_size, 12)),
                np.zeros((K, c.batch_size))))
            out[f"update_ms_K{K}_threads{threads}"] = round(per_call(lambda: ag.update(b)), 3)
    torch.set_num_threads(THREADS)
    n = TrainArgs.num_fish
    env = RoboFishVectorEnv("target", num_envs=n, early_stop=True)
    env.reset(seed=0)
    out[f"env_step_ms_{n}_fish"] = round(per_call(lambda: env.step(rng.uniform(-1, 1, (n, 1)))), 3)
    ag = TD3(12, 1, c)
    obs = rng.standard_normal((n, 12)).astype(np.float32)
    out[f"act_ms_{n}_fish"] = round(per_call(lambda: ag.predict(obs, c.exploration_noise)), 3)
    v = Validator("target", EVAL_SEED, cfgmod.default())
    t = time.perf_counter()
    v(from_agent(ag))
    out["validation_s"] = round(time.perf_counter() - t, 2)
    out["update_ms_per_transition_at_utd"] = round(out["update_ms_K1_threads1"] * TrainArgs.utd, 3)
    out["env_ms_per_transition"] = round(out[f"env_step_ms_{n}_fish"] / n, 3)
    return out


def ratios(ours_runs: list[dict], sb3_runs: list[dict], budget: float, sb3_budget: float | None = None) -> dict:
    """Per-seed SB3 / ours time ratios, each exact, a lower bound (SB3 ran out of time), an upper bound (ours
    did) or unknown (both did); the median is stated only when it does not rest on an unknown or mixed bound."""
    per = []
    for o, sr in zip(ours_runs, sb3_runs):
        to = o["time_to_target_s"] if o["reached"] else budget
        ts = sr["time_to_target_s"] if sr["reached"] else (budget if sb3_budget is None else sb3_budget)
        kind = ("exact" if o["reached"] and sr["reached"] else "at least" if o["reached"] else
                "at most" if sr["reached"] else "unknown")
        v = ts / to
        text = {"exact": f"{v:.2f}x", "at least": f">= {v:.2f}x", "at most": f"<= {v:.2f}x", "unknown": "n/a"}[kind]
        per.append({"seed": o["seed"], "ratio": None if kind == "unknown" else v, "kind": kind, "text": text})
    known = sorted(p["ratio"] for p in per if p["ratio"] is not None)
    kinds = {p["kind"] for p in per}
    if len(known) == len(per) and kinds <= {"exact"}:
        med, txt = float(np.median(known)), f"{float(np.median(known)):.2f}x"
    elif len(known) == len(per) and kinds <= {"exact", "at least"}:
        med, txt = float(np.median(known)), f">= {float(np.median(known)):.2f}x"
    elif len(known) == len(per) and kinds <= {"exact", "at most"}:
        med, txt = float(np.median(known)), f"<= {float(np.median(known)):.2f}x"
    else:
        med, txt = None, "not determined (runs on both sides ran out of time; raise --minutes)"
    return {"speedup_vs_sb3_per_seed": per, "speedup_vs_sb3_median": med, "speedup_vs_sb3_median_text": txt}


def _median(xs):
    xs = sorted(xs)
    return None if not xs else float(np.median(xs))


def command(a) -> int:
    if a.profile:
        p = profile()
        lines = ["bench train --profile: where a run's time goes (ms unless _s)"] + [f"  {k:<36} {v}" for k, v in p.items()]
        res = {"profile": p, "machine": machine()}
        save_json(a.save, json_safe(res), lines)
        emit(json_safe(res), a.json, lines)
        return 0
    task = getattr(a, "task", "target")
    if task != "target":
        return task_command(a, task)
    seeds = list(a.seeds) if a.seeds else [a.seed]
    sb3_minutes = a.minutes if a.sb3_minutes is None else a.sb3_minutes
    recipe = {k: getattr(a, k) for k in RECIPE if getattr(a, k, None) is not None}
    a.target = 0.95 if a.target is None else a.target
    # ours validates as ``robofish train`` does by default, in a second process on the other core, with one
    # torch thread as train_all.sh's lines (two would contend with the validation for the cores); beside the
    # Stable-Baselines3 reference, which validates in its training process, in the training process with the
    # same threads on both sides
    background = not (a.sb3 or a.sb3_only) and (os.cpu_count() or 1) >= 2
    threads = 1 if background else THREADS
    res = {"task": "target", "minutes_budget": a.minutes, "sb3_minutes_budget": sb3_minutes, "target_success": a.target,
           "seeds": seeds, "settings": {**settings(recipe), "threads": threads,
                                        "validation": "background" if background else "in the training process"}}
    lines = [f"bench train: TD3-CPG to {100 * a.target:.0f} % on the target benchmark (seed {EVAL_SEED}), budget "
             f"{a.minutes:g} min a run, seeds {', '.join(map(str, seeds))}"]
    budget = 60.0 * a.minutes

    def t_or_budget(r):
        return r["time_to_target_s"] if r["reached"] else budget

    def line(r, who=None, minutes=a.minutes):
        got = f"{r['time_to_target_s']:.0f} s" if r["reached"] else \
            f"not in {minutes:g} min (best {100 * (r['best_score'] or 0):.0f} %)"
        return f"  {who or r['impl']:<34} seed {r['seed']}: {got}"
    if not a.sb3_only:
        res["ours"] = []
        for s in seeds:
            r = ours(a.minutes, a.target, s, progress=not a.no_progress, recipe=recipe, background=background,
                     threads=threads)
            res["ours"].append(r)
            lines.append(line(r))
            print(lines[-1], flush=True)
        ts = [t_or_budget(r) for r in res["ours"]]
        res["ours_median_s"], res["ours_max_s"] = _median(ts), max(ts)
        res["ours_all_reached"] = all(r["reached"] for r in res["ours"])
        lines.append(f"  ours: median {res['ours_median_s']:.0f} s, slowest {res['ours_max_s']:.0f} s"
                     + ("" if res["ours_all_reached"] else " (a seed that did not reach counts as the budget)"))
    if a.batched:
        lines += _batched(a, seeds, recipe, res, line)
    if a.sb3 or a.sb3_only:
        res["sb3"] = []
        for s in seeds:
            r = sb3(sb3_minutes, a.target, s)
            r["seed"] = s
            res["sb3"].append(r)
            lines.append(line(r, minutes=sb3_minutes))
            print(lines[-1], flush=True)
        if res.get("ours"):
            res.update(ratios(res["ours"], res["sb3"], budget, 60.0 * sb3_minutes))
            lines.append("  speed-up vs SB3 per seed (SB3 time / ours; >= or <= where a side ran out of time): "
                         + ", ".join(r["text"] for r in res["speedup_vs_sb3_per_seed"]))
            lines.append(f"  median over seeds: {res['speedup_vs_sb3_median_text']}")
    res["machine"] = machine()
    save_json(a.save, json_safe(res), lines)
    emit(json_safe(res), a.json, lines)
    return 0


def _batched(a, seeds: list[int], recipe: dict, res: dict, line) -> list[str]:
    """Every seed in one batched run (``--batched``), into ``res``, and against the median single run; its lines."""
    lines = []
    b = ours(a.minutes, a.target, seeds[0], progress=not a.no_progress, seeds=tuple(seeds), recipe=recipe)
    res["batched"] = b
    for p in b["per_seed"]:
        lines.append(line({**p, "impl": b["impl"]}))
    if b["reached"]:
        lines.append(f"  batched: all {len(seeds)} seeds reached at {b['time_to_target_s']:.0f} s")
    else:
        n_ok = sum(p["reached"] for p in b["per_seed"])
        lines.append(f"  batched: {n_ok} of {len(seeds)} seeds reached within {a.minutes:g} min")
    if res.get("ours_median_s") and b["reached"] and res["ours_all_reached"]:
        res["batched_vs_median_single"] = b["time_to_target_s"] / res["ours_median_s"]
        lines.append(f"  batched / median single run: {res['batched_vs_median_single']:.2f}x")
    elif res.get("ours_median_s"):
        res["batched_vs_median_single"] = None  # a side ran out of time: no ratio to state
        lines.append("  batched / median single run: not measured (a run ran out of time; raise --minutes)")
    return lines


def _in_parallel(jobs: int, calls: list[tuple], kw: dict):
    """(seed, result) of ``ours(*call, **kw)`` for each call, ``jobs`` processes at a time, one torch and one
    numba thread each (a process a core, as two train_all.sh lines can run at once on two cores)."""
    import concurrent.futures as cf
    import multiprocessing

    from ..files.procs import die_with_parent, environ_set

    # one thread each, read by each worker as it starts (spawn)
    with environ_set({"OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}):
        # a killed bench (kill, not Ctrl-C, which reaches the whole process group) takes its seeds with it:
        # SIGKILL, since a seed's run has nothing to save once nobody reads its result (SIGTERM would let it
        # finish its step and then wait on the dead pool's queue for good)
        with cf.ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"),
                                    initializer=die_with_parent, initargs=(signal.SIGKILL, os.getpid())) as pool:
            futures = {pool.submit(ours, *call, **kw): call[2] for call in calls}
            for f in cf.as_completed(futures):
                yield futures[f], f.result()


def task_command(a, task: str) -> int:
    """``bench train --task obstacle|station``: wall time of the task's shipped training command to its
    validation bar (:data:`TASK_RUNS`), one run per seed; the median and the slowest (a seed that does
    not reach the bar counts as the budget, and says so)."""
    if a.sb3 or a.sb3_only or a.batched:
        raise ValueError(f"bench train --task {task}: --sb3, --sb3-only and --batched compare on the target task only")
    run = TASK_RUNS[task]
    recipe = {**run["recipe"], **{k: getattr(a, k) for k in RECIPE if getattr(a, k, None) is not None}}
    bar = run["bar"] if a.target is None else a.target
    stop_aims = run.get("stop_aims") if a.target is None else None  # --target: a score bar instead (an ablation)
    seeds = list(a.seeds) if a.seeds else [a.seed]
    a_ = TrainArgs(**recipe)
    res = {"task": task, "minutes_budget": a.minutes, "bar": bar, "stop_aims": stop_aims, "seeds": seeds,
           "settings": {"num_fish": a_.num_fish, "utd": a_.utd, "lr": td3_config(a_).actor_lr,
                        "n_step": td3_config(a_).n_step, "deploy": a_.deploy, "eval_every": run["eval_every"],
                        "eval_seed": TRAIN_EVAL_SEED, "threads": run["threads"], "selection": "confirmed (learning.train.Selection)",
                        "changed": {k: getattr(a, k) for k in RECIPE if getattr(a, k, None) is not None}},
           "ours": []}
    to = f"to a confirmed validation score of {bar:g}" + (
        "" if stop_aims is None else f" and its aims on both validation draws (lower 95 % bounds: {stop_aims.replace(',', ', ')})")
    lines = [f"bench train --task {task}: TD3-CPG, train_all.sh's recipe, {to} "
             f"(validation seed {TRAIN_EVAL_SEED}), budget {a.minutes:g} min a run, seeds {', '.join(map(str, seeds))}"]
    budget = 60.0 * a.minutes
    jobs = min(getattr(a, "jobs", 1), len(seeds))
    res["settings"]["jobs"] = jobs
    # one run at a time validates in a second process, as the training command does; two at once take a core each
    res["settings"]["validation"] = "background" if jobs == 1 else "in the training process"

    figure, aims = run["figure"], run["aims"]
    res["protocol_seed"], res["figure"], res["aims"] = PROTOCOL_SEED, figure, aims

    def report(s, r):
        res["ours"].append(r)
        got = f"{r['time_to_target_s']:.0f} s" if r["reached"] else \
            f"not in {a.minutes:g} min (best {100 * (r['best_score'] if r['best_score'] is not None and math.isfinite(r['best_score']) else 0):.0f} %)"
        on = "  ".join(f"{p} {100 * f[figure]:.1f} %" if figure in f else f"{p} -"
                       for p, f in r.get("protocols", {}).items())
        ring = r.get(RING_KEY)
        lines.append(f"  seed {s}: {got}  ({r['episodes']} episodes, {r['cpu_s']:.0f} s CPU, load "
                     f"{r['load_1min'][0]:.1f} -> {r['load_1min'][1]:.1f}"
                     + ("" if ring is None else f", ring probe {ring:.2f} ms") + f")  chosen policy, protocol seed "
                     f"{PROTOCOL_SEED}: {on}")
        print(lines[-1], flush=True)
    kw = dict(eval_every=run["eval_every"], recipe=recipe, task=task, background=jobs == 1, threads=run["threads"],
              judge_on=run["protocols"], stop_aims=stop_aims)
    def ring() -> dict:
        """The host's speed for ROS messaging just before a run (apps/ring_probe; it swings within an hour)."""
        if getattr(a, "no_ring_probe", False):
            return {}
        from .ring_probe import ring_ms_per_lap
        return {RING_KEY: ring_ms_per_lap()}
    if jobs == 1:
        for s in seeds:
            before = ring()
            report(s, {**ours(a.minutes, bar, s, progress=not a.no_progress, **kw), **before})
    else:
        res[RING_KEY] = ring().get(RING_KEY)  # before all of them
        for s, r in _in_parallel(jobs, [(a.minutes, bar, s) for s in seeds], kw):  # reported as each ends
            report(s, r)
        res["ours"].sort(key=lambda r: seeds.index(r["seed"]))
    ts = [r["time_to_target_s"] if r["reached"] else budget for r in res["ours"]]
    res["median_s"], res["slowest_s"] = _median(ts), max(ts)
    res["all_reached"] = all(r["reached"] for r in res["ours"])
    lines.append(f"  median {res['median_s']:.0f} s, slowest {res['slowest_s']:.0f} s"
                 + ("" if res["all_reached"] else " (a seed that did not reach counts as the budget)"))
    res["lowest"] = {p: min((r["protocols"][p].get(figure, 0.0) for r in res["ours"]), default=None) for p in aims}
    res["all_met_aims"] = all(v is not None and v >= aims[p] for p, v in res["lowest"].items())
    lines.append("  lowest over seeds on protocol seed {}: {}  (aims {}): {}".format(
        PROTOCOL_SEED, ", ".join(f"{p} {100 * v:.1f} %" for p, v in res["lowest"].items()),
        ", ".join(f"{p} >= {100 * v:g} %" for p, v in aims.items()), "met" if res["all_met_aims"] else "NOT met"))
    res["machine"] = machine()
    save_json(a.save, json_safe(res), lines)
    emit(json_safe(res), a.json, lines)
    return 0
