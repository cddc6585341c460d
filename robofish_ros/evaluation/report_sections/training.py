"""REPORT.md's training sections: the recipe, the training-speed bench, the pendulum check."""

from __future__ import annotations

import math
import statistics
from .. import paper
from ..results_schema import RING_PROBE_KEY, RING_PROBE_PROCS
from .format import _BARS, _count, _f, _minus, _table


def training(R: dict) -> list[str]:
    rows = [[r["policy"], r["algo"], r["fish"], r["utd"], r["episodes"], _f(r["wall_min"], 1), _f(r["score"]),
             f"`{r['command']}`"] for r in R.get("training", [])]
    if not rows:
        return []
    m = R["meta"]
    return [f"## Training (this {m['cpu_count']}-core CPU machine; the paper: {paper.TRAINING_MINUTES} min on an "
            f"{paper.TRAINING_HARDWARE})", "",
            f"Selected checkpoint = best validation score (validation draw, seed {m['seeds']['validation']}); wall time is "
            "when that checkpoint was taken, evaluations included.", "",
            _table(["policy", "algo", "fish", "updates/transition", "episodes", "wall (min)", "validation score",
                    "command"], rows), ""]



def _bench_runs(files: list[dict]) -> tuple[list[dict], list[dict]]:
    """One entry per seed (a file of ``bench train --seeds`` holds several), and the files with a batched run."""
    runs, batched = [], []
    for f in files:
        if f.get("task", "target") != "target":  # bench train --task obstacle|station: its own section
            continue
        if isinstance(f.get("ours"), list) or isinstance(f.get("sb3"), list):
            by_seed: dict = {}
            for key in ("ours", "sb3"):
                for x in f.get(key) or []:
                    by_seed.setdefault(x["seed"], {})[key] = x
            for seed, d in sorted(by_seed.items()):
                runs.append({"seed": seed, "minutes_budget": f["minutes_budget"],
                             "sb3_minutes_budget": f.get("sb3_minutes_budget", f["minutes_budget"]),
                             "target_success": f["target_success"], "machine": f.get("machine"), **d})
        else:
            runs.append(f)
        if f.get("batched"):
            batched.append(f)
    return runs, batched



#: each shipped policy's training command reaches its validation bar within this wall time
TASK_TRAINING_BAR_S = _BARS.num("protocols.bars.task_training_s")



def _task_training_times(files: list[dict]) -> list[str]:
    """``bench train --task obstacle|station``: each seed's wall time of the task's train_all.sh command to its
    validation bar, the median and the slowest, against the three-minute bar; the load beside each."""
    md = []
    for f in sorted(files, key=lambda f: f["task"]):
        st = f["settings"]
        # the chosen policies on the report's protocols (files written before bench train judged them have none)
        judged = list(f.get("aims") or {})
        figure = f.get("figure")

        def on(r, p):
            v = (r.get("protocols") or {}).get(p, {}).get(figure)
            return "–" if v is None else f"{100 * v:.1f} %"
        ring_key = RING_PROBE_KEY
        rings = any(ring_key in r for r in f["ours"])  # (files before the probe have none)

        def ring(r):
            v = r.get(ring_key)
            return [] if not rings else ["–" if v is None else f"{v:.2f} ms"]
        rows = [[r["seed"], f"{r['time_to_target_s']:.0f} s" if r["reached"] else
                 f"not reached in {f['minutes_budget']:g} min (best {100 * (r['best_score'] or 0):.0f} %)",
                 f"{r['episodes']:,}", f"{r['cpu_s']:.0f} s"] + [on(r, p) for p in judged]
                + [" → ".join(f"{x:.1f}" for x in r["load_1min"])] + ring(r) for r in f["ours"]]
        met = f["all_reached"] and f["slowest_s"] <= TASK_TRAINING_BAR_S
        md += [f"## Training time — {f['task']}: train_all.sh's command to its validation bar", "",
               f"`robofish bench train --task {f['task']} --seeds {','.join(str(x) for x in f['seeds'])} --jobs "
               f"{st.get('jobs', 1)} --minutes {f['minutes_budget']:g}` on {f.get('machine', 'this machine')}: "
               f"{st['num_fish']} fish, {st['utd']:g} updates per transition, learning rate {st['lr']:g}, "
               f"{st['n_step']}-step returns, the {st['deploy']} actor, validated every {st['eval_every']} "
               f"episodes (seed {st['eval_seed']}) until the selection rule's confirmed score reaches {f['bar']:g}"
               + (f" and, on both validation draws, each stop aim's lower 95 % bound reaches its aim (`--stop-aims "
                  f"{f['stop_aims']}`)" if f.get("stop_aims") else "") + "; "
               + ("one run at a time, each validating in a second process while it trains (the machine's other "
                  "core; the CPU column counts both processes)." if st.get("validation") == "background" else
                  f"{_count(st.get('jobs', 1), 'run')} at a time, one core each."), "",
               _table(["seed", "time to the bar" + (" and aims" if f.get("stop_aims") else ""), "episodes", "CPU"]
                      + [f"{p}, {figure.replace('_mean', '').replace('_', ' ')} (protocol seed {f['protocol_seed']})"
                         for p in judged] + ["1-minute load before → after"]
                      + ([f"ring probe before (per lap of {RING_PROBE_PROCS} hops)"] if rings else []), rows), "",
               f"Median {f['median_s']:.0f} s, slowest {f['slowest_s']:.0f} s"
               + ("" if f["all_reached"] else " (a seed that did not reach the bar counts as the budget)")
               + f": the issue's bar of {TASK_TRAINING_BAR_S / 60:g} min for every seed is "
               + ("**met**." if met else "**not met**.")
               + ("" if not judged else " The lowest over the seeds: " + ", ".join(
                   f"{p} {100 * f['lowest'][p]:.1f} % (aim {100 * f['aims'][p]:g} %)" for p in judged)
                  + (": every aim **met**." if f["all_met_aims"] else ": **not** every aim met.")), ""]
    return md



def _budget(run: dict, key: str) -> float:
    """The minutes a run of side ``key`` ("ours", "sb3") had."""
    return run.get("sb3_minutes_budget", run["minutes_budget"]) if key == "sb3" else run["minutes_budget"]



_ACTOR = {"target": "Polyak-averaged (target) actor", "online": "online actor"}



def _bench_settings(st: dict) -> str:
    """What each side of ``bench train`` ran with (files before the sides differed: one setting for both)."""
    if "sb3" not in st:
        return f"Both sides: {st['num_fish']} fish, {st['utd']:g} updates per transition."
    sb = st["sb3"]
    changed = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in (st.get("changed") or {}).items())
    ours = f"`robofish train` with {changed} (an ablation)" if changed else "`robofish train`'s defaults"
    return (f"Ours: {ours}, {st['num_fish']} fish, {st['utd']:g} updates per transition, "
            f"learning rate {st['lr']:g}, {_returns(st.get('n_step', 1))}, the {_ACTOR[st['deploy']]} validated. "
            f"Stable-Baselines3: the paper's hyperparameters (learning rate {sb['lr']:g}, "
            f"{_returns(sb.get('n_step', 1))}) and {sb['num_fish']} fish, {sb['utd']:g} updates per "
            f"transition (the setup the training-speed issue measured), the {_ACTOR[sb['deploy']]}.")



def _returns(n: int) -> str:
    """The TD target's horizon in words (files before --n-step: one-step)."""
    return "one-step returns" if n == 1 else f"{n}-step returns"



def bench(R: dict) -> list[str]:
    """Training speed (``bench train --save reports/bench_train*.json``) and the Pendulum-v1 check."""
    b = R.get("bench", {})
    runs, batched = _bench_runs(b.get("runs", []))
    md = _training_speed(b, runs, batched) if runs else []
    md += _task_training_times([f for f in b.get("runs", []) if f.get("task", "target") != "target"])
    return md + _pendulum(R)



def _training_speed(b: dict, runs: list, batched: list) -> list[str]:
    """Wall time to the target bar, ours and Stable-Baselines3's, per seed and in the median."""
    md = []
    r0 = runs[0]
    tgt = 100 * r0["target_success"]
    rows = []
    for r in sorted(runs, key=lambda r: r["seed"]):
        for key in ("ours", "sb3"):
            if key in r:
                x = r[key]
                rows.append([r["seed"], x["impl"], f"{x['time_to_target_s']:.0f} s" if x["reached"] else
                             f"not reached in {_budget(r, key):g} min (best {100 * x['best_score']:.0f} %)",
                             x.get("episodes") or "–", f"{x['updates']:,}" if isinstance(x.get("updates"), int) else "–"])

    def med(key):  # over the seeds both sides ran, each measured alike
        t = [r[key]["time_to_target_s"] if r[key]["reached"] else 60.0 * _budget(r, key) for r in runs
             if "ours" in r and "sb3" in r]
        return float(statistics.median(t)) if t else math.nan
    st = b["settings"]
    md += [f"## Training speed — wall time to ≥ {tgt:.0f} % on the target benchmark", "",
           f"`robofish bench train --minutes {r0['minutes_budget']:g} --seeds "
           f"{','.join(str(r['seed']) for r in sorted(runs, key=lambda r: r['seed']))} [--batched] [--sb3"
           + (f" --sb3-minutes {_budget(r0, 'sb3'):g}" if _budget(r0, "sb3") != r0["minutes_budget"] else "")
           + f"]` on {r0.get('machine', 'this machine')}; paper: {paper.TRAINING_MINUTES} min ({paper.TRAINING_PLATFORM}, "
           f"{paper.TRAINING_HARDWARE}). " + _bench_settings(st)
           + f" Both: {_count(st['threads'], 'torch thread')}, evaluated every {st['eval_every']} episodes on the "
           f"benchmark (seed {st['eval_seed']}) with the same runner; the clock includes the evaluations.", "",
           _table(["seed", "implementation", f"time to {tgt:.0f} %", "episodes", "gradient updates"], rows), ""]
    for f in b.get("runs", []):  # a file measured otherwise than the first says how
        fs = f.get("settings") or {}
        if f.get("task", "target") == "target" and fs.get("validation") == "background":
            md += [f"Seeds {', '.join(str(x['seed']) for x in f.get('ours') or [])}: ours alone, validating in a "
                   "second process on the other core as `robofish train` does by default (the training does not "
                   f"wait for the validation draws), with {_count(fs['threads'], 'torch thread')} as train_all.sh's "
                   f"lines: median {f['ours_median_s']:.0f} s, slowest {f['ours_max_s']:.0f} s (not in the median "
                   "below, which compares the seeds both sides ran).", ""]
    for r in batched:
        x = r["batched"]
        t_all = (f"all reached at **{x['time_to_target_s']:.0f} s**" if x["reached"] else
                 f"**not all reached in {r['minutes_budget']:g} min**")
        each = ", ".join(f"seed {p['seed']} {p['time_to_target_s']:.0f} s" if p["reached"] else
                         f"seed {p['seed']} best {100 * (p['best_score'] or 0):.0f} %" for p in x["per_seed"])
        md += [f"{x['impl']} (`--batched`): {t_all} ({each}); "
               + (f"{r['batched_vs_median_single']:.2f}× the median single run." if r.get("batched_vs_median_single")
                  else "no ratio to the median single run (a run ran out of the budget)."), ""]
    mo, ms = med("ours"), med("sb3")
    if math.isfinite(mo) and math.isfinite(ms):
        per_seed = [f for f in b.get("runs", []) if isinstance(f.get("speedup_vs_sb3_per_seed"), list)
                    and f["speedup_vs_sb3_per_seed"] and isinstance(f["speedup_vs_sb3_per_seed"][0], dict)]
        for f in per_seed:
            md += ["Per seed, Stable-Baselines3 time / ours (≥ or ≤ where one side ran out of the budget): "
                   + ", ".join(f"seed {x['seed']} {x['text']}" for x in f["speedup_vs_sb3_per_seed"])
                   + f"; median over seeds: **{f['speedup_vs_sb3_median_text']}**.", ""]
        cut = any(not r[k]["reached"] for r in runs for k in ("ours", "sb3") if k in r)
        md += [f"Median over seeds: ours {mo:.0f} s, Stable-Baselines3 {ms:.0f} s"
               + (" (a run that ran out of its budget counts as the budget there: a bound, not a measurement)."
                  if cut else f" — **{ms / mo:.1f}×**."), ""]
    return md



def _pendulum(R: dict) -> list[str]:
    """Our agents on Gymnasium's Pendulum-v1."""
    md = []
    rows = []
    pend = R.get("pendulum", {})
    for algo in ("td3", "ppo"):
        x = pend.get(algo)
        if x:
            rows.append([algo.upper(), f"{x['train_steps']:,}", f"{x['wall_s']:.0f} s",
                         f"{x['mean_return']:.1f} ± {x['std_return']:.1f}", "solved" if x["solved"] else "NOT solved"])
    if rows:
        x = next(v for v in pend.values() if v)
        md += ["## Check against a benchmark nobody here wrote — Gymnasium Pendulum-v1", "",
               "`robofish bench pendulum --algo td3|ppo --save reports/pendulum_ALGO.json`: our agents, same code as on "
               f"the fish, {x['episodes']} deterministic evaluation episodes; solved = mean return ≥ "
               f"{_minus(format(x['threshold'], 'g'))}.", "",
               _table(["agent", "training steps", "wall", "mean return", ""], rows), ""]
    return md
