"""``robofish report``: every table of the paper as paper | ours, figures, and an honest summary.

One step runs the shipped policies through every protocol (seed 0, plus a fresh seed 1 for the
target benchmark), writes per-episode CSVs under ``episodes/``, PNG figures under ``figures/`` and
everything the report states into ``results.json``; ``REPORT.md`` is then rendered from that file
alone (:mod:`robofish_ros.evaluation.report_text`), with the paper's numbers from
:mod:`robofish_ros.evaluation.paper` and our settings from the config. ``--render-only``
re-renders REPORT.md from an existing results.json.
"""

from __future__ import annotations

import csv
import inspect
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from ..control import POLICY_DIR, PIDCPGPolicy, PIDConfig, load_policy
from ..control.policy_file import SUFFIX
from ..core import config as _config
from ..core import layout
from ..core.modulation import kappa_range
from ..core.openloop import gait_metrics, simulate, turn_time
from ..evaluation import compare as _compare
from ..core import protocols
from ..evaluation import figures, reach, results_schema, runner, stats, verdicts
from ..evaluation.evaluate import write_episodes
from ..evaluation.metrics import sine_fit_r2
from ..evaluation.report_sections.currents import CURRENT_BARRED
from ..evaluation.report_text import render
from ..learning.config import TrainArgs
from ..files.atomic import atomic_write
from .output import emit, json_safe
from .pid_search import grid_search

TARGET_METHODS = [("TD3-CPG", "builtin:td3-target"), ("DDPG-CPG", "builtin:ddpg-target"),
                  ("PPO-CPG", "builtin:ppo-target"), ("PID-CPG", "pid"), ("TD3 (no CPG)", "builtin:td3nocpg-target")]
#: beyond the paper, in currents: the target learners, and each learner again trained with
#: currents (`robofish train --train-currents cross`, the same command with another --algo); the first is the one
#: the currents study sets bars for (and the one measured in still water too)
CURRENT_POLICIES = [("TD3-CPG (trained in currents)", "builtin:td3-target-current"),
                    ("DDPG-CPG (trained in currents)", "builtin:ddpg-target-current"),
                    ("PPO-CPG (trained in currents)", "builtin:ppo-target-current"),
                    ("TD3 (no CPG, trained in currents)", "builtin:td3nocpg-target-current")]
CURRENT_POLICY = next(p for p in CURRENT_POLICIES if p[0] == CURRENT_BARRED)
CURRENT_SEEDS = (0, 1)
REPORT_SEED, FRESH_SEED = 0, 1
TUNE_SEED = inspect.signature(grid_search).parameters["seed"].default
TURN_DEG = 150.0  # the turn quoted next to the target benchmark's arrival times


class _Runner:
    def __init__(self, cfg, progress, out):
        self.cfg, self.progress, self.out = cfg, progress, out
        self.cache = {}
        self.missing = []

    def __call__(self, name, spec, protocol, seed=0, policy=None):
        key = (name, protocol, seed)
        if key not in self.cache:
            pr = protocols.build(protocol, seed, self.cfg)
            try:
                pol = policy or load_policy(spec, task=pr.task, cfg=self.cfg)
            except FileNotFoundError as e:
                self.missing.append(f"{name} ({spec}): {e}")
                self.cache[key] = None
                return None
            if self.progress:
                print(f"report: {name} on {protocol} (seed {seed}, {len(pr)} episodes)", flush=True)
            res = runner.run(pol, pr, self.cfg)
            res.policy = name
            self.cache[key] = res
            safe = name.replace(" ", "_").replace("(", "").replace(")", "")
            write_episodes(self.out / "episodes" / f"{protocol}_seed{seed}_{safe}.csv", res.episodes)
        return self.cache[key]


#: bins of the target's bearing from the fish's start heading (deg) in the PID failure breakdown
BEARING_BINS = (0, 30, 60, 90, 120, 150, 180)


def target_bearing_deg(e: dict) -> float:
    """|bearing| of the target from the start heading (0: dead ahead, 180: straight behind), degrees."""
    b = math.degrees(math.atan2(e["target_y"] - e["start_y"], e["target_x"] - e["start_x"])) - e["start_psi_deg"]
    return abs((b + 180.0) % 360.0 - 180.0)


def pid_failures(episodes: list[dict]) -> dict:
    """Which targets the PID with the paper's gains misses, and how: per start sector and per bearing of
    the target, successes and failures, each failure's kind (timeout, collision), and the failures'
    path stretch, mean distance to the target and mean |lambda| next to the successes'."""
    def kind(e):
        return "success" if e["success"] else "collision" if e["collision"] else "timeout" if e["timeout"] else "other"
    groups = sorted({e["group"] for e in episodes})
    by_group = {g: {"episodes": sum(e["group"] == g for e in episodes),
                    "failures": sum(e["group"] == g and not e["success"] for e in episodes)} for g in groups}
    bins = []
    for lo, hi in zip(BEARING_BINS[:-1], BEARING_BINS[1:]):
        es = [e for e in episodes if lo <= target_bearing_deg(e) < hi or (hi == 180 and target_bearing_deg(e) == 180)]
        bins.append({"bearing_deg": [lo, hi], "episodes": len(es), "failures": sum(not e["success"] for e in es)})
    fail = [e for e in episodes if not e["success"]]
    ok = [e for e in episodes if e["success"]]

    def med(es, k):
        v = [float(e[k]) for e in es if _finite(e[k])]
        return float(np.median(v)) if v else math.nan
    return {"episodes": len(episodes), "failures": len(fail),
            "kinds": {k: sum(kind(e) == k for e in fail) for k in ("timeout", "collision", "other")},
            "by_group": by_group, "by_bearing": bins,
            "min_failed_bearing_deg": min((target_bearing_deg(e) for e in fail), default=math.nan),
            "failed": {k: med(fail, k) for k in ("path_stretch", "distance_mean_m", "mean_abs_lambda",
                                                  "initial_distance_m", "end_time_s")},
            "succeeded": {k: med(ok, k) for k in ("path_stretch", "distance_mean_m", "mean_abs_lambda",
                                                   "initial_distance_m", "arrival_time_s")}}


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _mean_std(values) -> list:
    v = np.asarray(list(values), float)
    return [float(np.nanmean(v)) if len(v) else math.nan, float(np.nanstd(v, ddof=1)) if len(v) > 1 else math.nan]


def collect(out: str | Path = "reports", cfg: _config.Config | None = None, progress: bool = True,
            tune_pid: bool = True) -> dict:
    """Run everything the report states; write episodes/, figures/ and results.json; return the results."""
    cfg = cfg if cfg is not None else _config.default()
    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    run = _Runner(cfg, progress, out)
    R = {}
    seeds = {"report": REPORT_SEED, "fresh": FRESH_SEED, "validation": TrainArgs.eval_seed}
    methods, pid_tuned, res0 = target_tables(R, cfg, run, tune_pid, progress)  # Tables 2 / 3 / 4
    currents_parts(R, cfg, run, methods, pid_tuned)  # beyond the paper: target-hard, target-current
    # seeds (measured by `robofish seeds`), robustness (`robofish robustness --save OUT/robustness*.json`),
    # the paper's claims on the seeds studies (OUT/seeds*.json)
    seeds_file = out / "seeds.json"
    R["seeds"] = json.loads(seeds_file.read_text()) if seeds_file.is_file() else None
    R["robustness"] = _robustness(out)
    R["verdicts"] = _verdicts(out)
    random_start_table(R, cfg, run)  # Table 5
    circ, rect = obstacle_tables(R, cfg, run)  # Tables 6 / 7
    fresh_seed_rows(R, cfg, run)  # every protocol on a fresh seed too
    cst, gst = station_table(R, cfg, run)  # Table 9
    model_figures(R, cfg, res0)  # the joints, the model's own figures
    # training, benchmarks
    R["training"] = _training_rows()
    R["bench"] = bench_section(out)
    R["pendulum"] = {a: json.loads((out / f"pendulum_{a}.json").read_text())
                     for a in ("td3", "ppo") if (out / f"pendulum_{a}.json").is_file()}
    R["figures"] = [[cap, Path(p).name] for cap, p in _figures(out, res0, circ, rect, cst, gst, R["seeds"])]
    R["missing"] = run.missing
    R["meta"] = {"seeds": seeds, "cpu_count": os.cpu_count(), "wall_s": time.time() - t0}
    data = json_safe(R)
    results_schema.check(data, str(out / "results.json"))  # what the renderer and the docs read
    (out / "results.json").write_text(json.dumps(data, indent=1))
    return R


def target_tables(R: dict, cfg, run, tune_pid: bool, progress: bool):
    """Tables 2 / 3 / 4: every target method on the report's seed and a fresh one, paired against TD3-CPG;
    with ``tune_pid`` the PID-CPG baseline retuned by grid search too. (methods, the retuned PID, seed-0 runs)."""
    methods = list(TARGET_METHODS)
    pid_tuned = None
    if tune_pid:
        if progress:
            print(f"report: tune-pid grid search (seed {TUNE_SEED})", flush=True)
        rows = grid_search(seed=TUNE_SEED, cfg=cfg, progress=False)
        t = rows[0]
        pid_tuned = PIDCPGPolicy(cfg, PIDConfig(kp=t["kp"], ki=t["ki"], kd=t["kd"]), name="PID-CPG retuned")
        methods.append(("PID-CPG (retuned)", None))
        R["tuned_pid"] = {"kp": t["kp"], "ki": t["ki"], "kd": t["kd"], "success_rate": t["success_rate"],
                          "seed": TUNE_SEED, "grid_size": len(rows)}
    d = PIDConfig()
    R["pid_paper_gains"] = {"kp": d.kp, "ki": d.ki, "kd": d.kd}
    res0, res1 = {}, {}
    for name, spec in methods:
        pol = pid_tuned if spec is None else None
        r0 = run(name, spec, "target", REPORT_SEED, policy=pol)
        if r0 is None:
            continue
        res0[name] = r0
        res1[name] = run(name, spec, "target", FRESH_SEED, policy=pol)
    R["methods"] = [name for name, _ in methods]
    R["target_seed0"] = {k: runner.summarize(v, cfg) for k, v in res0.items()}
    R["target_seed1"] = {k: runner.summarize(v, cfg) for k, v in res1.items()}
    n_boot = int(cfg.num("protocols.metrics.bootstrap_resamples"))
    R["paired"] = {}
    if "TD3-CPG" in res0:
        for name, r in res0.items():
            if name != "TD3-CPG":
                R["paired"][name] = _compare.paired(res0["TD3-CPG"], r, n_boot, seed=REPORT_SEED)

    if "PID-CPG" in res0:
        R["pid_failures"] = pid_failures(res0["PID-CPG"].episodes)
    return methods, pid_tuned, res0


def random_start_table(R: dict, cfg, run) -> None:
    """Table 5: TD3-CPG from random starts."""
    rs = run("TD3-CPG", "builtin:td3-target", "random-start", REPORT_SEED)
    if rs is not None:
        R["random_start"] = runner.summarize(rs, cfg)
        R["random_start_detail"] = {
            "arrival_ci": list(stats.mean_ci([e["arrival_time_s"] for e in rs.episodes if e["success"]])),
            "failed": [{k: e[k] for k in ("episode", "start_x", "start_y", "start_psi_deg")}
                       for e in rs.episodes if not e["success"]]}


def obstacle_tables(R: dict, cfg, run):
    """Tables 6 / 7: the circle and the rectangles, with the detail the report reads; (circle, rect) runs."""
    circ = run("TD3-CPG", "builtin:td3-obstacle", "circle", REPORT_SEED)
    rect = run("TD3-CPG", "builtin:td3-obstacle", "rect", REPORT_SEED)
    if circ is not None:
        R["circle"] = runner.summarize(circ, cfg)
        parts = {"all": circ.episodes, "ok": [e for e in circ.episodes if e["success"]],
                 "bad": [e for e in circ.episodes if not e["success"]]}
        keys = ("arrival_time_s", "path_stretch", "min_clearance_m", "min_com_clearance_m", "mean_speed_mps",
                "energy_proxy_m2ps", "mean_abs_lambda")
        R["circle_detail"] = {"n_ok": len(parts["ok"]), "n_bad": len(parts["bad"]),
                              **{p: {k: _mean_std(e[k] for e in es) for k in keys} for p, es in parts.items()}}
    if rect is not None:
        R["rect"] = runner.summarize(rect, cfg)
        scen = cfg["protocols.rect.scenarios"]
        gap_of = {f"scenario_{k + 1}": float(sc[2]) for k, sc in enumerate(scen)}
        gaps = sorted(set(gap_of.values()))
        R["rect_detail"] = {
            "arrival_time_p50_s": float(np.percentile([e["arrival_time_s"] for e in rect.episodes if e["success"]], 50))
            if any(e["success"] for e in rect.episodes) else math.nan,
            "gaps": [{"gap": g, "label": "narrow" if g == gaps[0] else ("wide" if g == gaps[-1] else "medium"),
                      "scenarios": [int(k.split("_")[1]) for k, v in gap_of.items() if v == g],
                      "episodes": sum(1 for e in rect.episodes if gap_of[e["group"]] == g),
                      "successes": sum(bool(e["success"]) for e in rect.episodes if gap_of[e["group"]] == g),
                      "collisions": sum(bool(e["collision"]) for e in rect.episodes if gap_of[e["group"]] == g)}
                     for g in gaps]}
    return circ, rect


def fresh_seed_rows(R: dict, cfg, run) -> None:
    """Every protocol of TD3-CPG on a fresh seed too."""
    R["fresh"] = {}
    for proto, spec in (("random-start", "builtin:td3-target"), ("circle", "builtin:td3-obstacle"),
                        ("rect", "builtin:td3-obstacle"), ("constant", "builtin:td3-station"),
                        ("gust", "builtin:td3-station")):
        r = run("TD3-CPG", spec, proto, FRESH_SEED)
        if r is not None:
            R["fresh"][proto] = runner.summarize(r, cfg)


def station_table(R: dict, cfg, run):
    """Table 9: station keeping in the constant current and the gust; (constant, gust) runs."""
    cst = run("TD3-CPG", "builtin:td3-station", "constant", REPORT_SEED)
    gst = run("TD3-CPG", "builtin:td3-station", "gust", REPORT_SEED)
    if cst is not None and gst is not None:
        R["constant"], R["gust"] = runner.summarize(cst, cfg), runner.summarize(gst, cfg)
    return cst, gst


def model_figures(R: dict, cfg, res0: dict) -> None:
    """The joints' fit to sinusoids and the model's own figures (free swimming speed, a turn's time)."""
    if "TD3 (no CPG)" in res0 and "TD3-CPG" in res0:
        r2 = [_r2(res0["TD3-CPG"], i) for i in range(len(res0["TD3-CPG"].episodes))]
        R["joints"] = {"td3cpg_r2_theta1": float(np.nanmean([c[0] for c in r2])),
                       "td3cpg_r2_theta2": float(np.nanmean([c[1] for c in r2]))}
    lam = cfg.num("tasks.modulation.lambda_max_target")
    R["model"] = {"speed_mps": gait_metrics(simulate(20.0, cfg=cfg))["mean_speed_mps"],
                  "turn": {"angle_deg": TURN_DEG, "lambda": lam, "seconds": turn_time(TURN_DEG, lam, cfg=cfg)}}


def currents_parts(R: dict, cfg, run, methods, pid_tuned) -> None:
    """target-hard and target-current into R: every learner, PID and the TD3-CPG trained
    in currents, Wilson CIs, McNemar and paired bootstrap against TD3-CPG; the currents policy in still
    water too; and per target-hard episode the straight-swim times at the model's top speed and at
    0.47 m/s (:mod:`robofish_ros.evaluation.reach`)."""
    n_boot = int(cfg.num("protocols.metrics.bootstrap_resamples"))
    everyone = list(methods) + CURRENT_POLICIES

    def play(protocol, seed):
        got = {}
        for name, spec in everyone:
            r = run(name, spec, protocol, seed, policy=pid_tuned if spec is None else None)
            if r is not None:
                got[name] = r
        paired = ({name: _compare.paired(got["TD3-CPG"], r, n_boot, seed=seed) for name, r in got.items()
                   if name != "TD3-CPG"} if "TD3-CPG" in got else {})
        return got, {k: runner.summarize(v, cfg) for k, v in got.items()}, paired

    hard, R["target_hard"], R["paired_hard"] = play("target-hard", REPORT_SEED)
    R["target_hard_reach"] = hard_reach(cfg, hard)
    R["target_current"] = {"seeds": {}, "paired": {}, "still_water": {}}
    for seed in CURRENT_SEEDS:
        _, summaries, paired = play("target-current", seed)
        R["target_current"]["seeds"][str(seed)], R["target_current"]["paired"][str(seed)] = summaries, paired
        still = run(CURRENT_POLICY[0], CURRENT_POLICY[1], "target", seed)
        if still is not None:
            R["target_current"]["still_water"][str(seed)] = runner.summarize(still, cfg)


def top_speed(cfg) -> dict:
    """The fish's top speed from the model: the net speed of a straight open-loop swim (bias 0) at the largest
    CPG frequency gain the modulation allows (kappa_max = 1 + k_f tanh 1, eq. 28), over the second half of
    30 s; and the same at kappa = 1, the target task's only gait (eq. 26 keeps kappa = 1)."""
    k_max = float(kappa_range(cfg.num("tasks.modulation.k_f"))[1])
    top, nominal = (gait_metrics(simulate(30.0, freq_gain=k, cfg=cfg)) for k in (k_max, 1.0))
    return {"kappa_max": k_max, "top_speed_mps": top["net_speed_mps"], "top_beat_hz": top["tail_beat_hz"],
            "unit_gain_speed_mps": nominal["net_speed_mps"], "unit_gain_beat_hz": nominal["tail_beat_hz"]}


def hard_reach(cfg, results: dict) -> dict:
    """Per target-hard episode: distance, the current's along/across components, the straight-swim time at the
    top speed and at 0.47 m/s (inf: cannot be made), within the limit or not; and which learners solved it."""
    pr = protocols.build("target-hard", REPORT_SEED, cfg)
    limit = pr.time_limit
    goal = cfg.num("tasks.success.goal_radius")
    speeds = top_speed(cfg)
    lam = cfg.num("tasks.modulation.lambda_max_target")
    turned, turn_t = _turn_curve(cfg, lam, limit)
    rows = []
    for i, sc in enumerate(pr.scenarios):
        along, across = reach.cross_component(sc.start, sc.target, sc.current)
        t_top = reach.straight_swim_time(sc.start, sc.target, sc.current, speeds["top_speed_mps"], goal)
        t_nom = reach.straight_swim_time(sc.start, sc.target, sc.current, reach.NOMINAL_SPEED, goal)
        bearing = math.degrees(math.atan2(sc.target[1] - sc.start[1], sc.target[0] - sc.start[0]) - sc.start[2])
        bearing = abs((bearing + 180.0) % 360.0 - 180.0)
        k = int(np.searchsorted(turned, bearing))
        t_turn = float(turn_t[k]) if k < len(turned) else math.inf
        rows.append({"episode": i, "group": pr.groups[i],
                     "distance_m": float(math.hypot(sc.target[0] - sc.start[0], sc.target[1] - sc.start[1])),
                     "bearing_deg": bearing, "current_mps": float(sc.current[layout.CUR_SPEED]), "along_mps": along,
                     "across_mps": across, "straight_time_top_s": t_top, "straight_time_nominal_s": t_nom,
                     "turn_s": t_turn, "turn_then_straight_nominal_s": t_turn + t_nom,
                     "makeable_top": bool(t_top <= limit), "makeable_nominal": bool(t_nom <= limit),
                     "solved_by": [name for name, r in results.items() if r.episodes[i]["success"]]})
    cannot = [r["episode"] for r in rows if not r["makeable_nominal"]]
    return {"time_limit_s": limit, "goal_radius_m": goal, "nominal_speed_mps": reach.NOMINAL_SPEED, **speeds,
            "turn_lambda": lam, "episodes": rows, "cannot_nominal": cannot,
            "over_limit_with_turn": [r["episode"] for r in rows if not r["turn_then_straight_nominal_s"] <= limit],
            "cannot_top": [r["episode"] for r in rows if not r["makeable_top"]],
            "solved_though_cannot_nominal": {name: [i for i in cannot if r.episodes[i]["success"]]
                                             for name, r in results.items()},
            # a controller that arrives sooner than a bound swims faster than that bound's speed
            "faster_than_top": {name: [i for i, e in enumerate(r.episodes)
                                       if e["success"] and e["arrival_time_s"] < rows[i]["straight_time_top_s"]]
                                for name, r in results.items()},
            "faster_than_nominal": {name: [i for i, e in enumerate(r.episodes)
                                           if e["success"] and e["arrival_time_s"] < rows[i]["straight_time_nominal_s"]]
                                    for name, r in results.items()},
            "mean_speed_mps": {name: runner.summarize(r, cfg)["mean_speed_mean_mps"] for name, r in results.items()}}


def _turn_curve(cfg, lam: float, limit: float):
    """(degrees turned so far, time) of a fish that starts from rest with the full bias ``lam`` (open loop): the
    time to face a target at a given bearing, non-decreasing in the angle."""
    run = simulate(limit, bias=lam, cfg=cfg)
    turned = np.abs(np.degrees(np.unwrap(run["states"][:, layout.PSI] - run["states"][0, layout.PSI])))
    return np.maximum.accumulate(turned), run["t"]


def refresh_currents(out: str | Path = "reports", cfg: _config.Config | None = None, progress: bool = True) -> Path:
    """Run only the currents parts again (:func:`currents_parts`: target-hard, target-current) into
    ``out/results.json``, keeping everything else there (the retuned PID's gains too, so no grid search),
    write their episode CSVs, and render REPORT.md."""
    cfg = cfg if cfg is not None else _config.default()
    out = Path(out)
    results = out / "results.json"
    R = json.loads(results.read_text())
    methods = [m for m in TARGET_METHODS if m[0] in R.get("methods", [m[0] for m in TARGET_METHODS])]
    pid_tuned = None
    t = R.get("tuned_pid")
    if t and "PID-CPG (retuned)" in R.get("methods", []):
        pid_tuned = PIDCPGPolicy(cfg, PIDConfig(kp=t["kp"], ki=t["ki"], kd=t["kd"]), name="PID-CPG retuned")
        methods.append(("PID-CPG (retuned)", None))
    run = _Runner(cfg, progress, out)
    currents_parts(R, cfg, run, methods, pid_tuned)
    R["missing"] = sorted(set(R.get("missing", [])) | set(run.missing))
    data = json.dumps(json_safe(R), indent=1).encode()
    atomic_write(results, lambda f: f.write(data))
    return render_file(results, cfg)


def generate(out: str | Path = "reports", cfg: _config.Config | None = None, progress: bool = True,
             tune_pid: bool = True) -> Path:
    """Run everything (:func:`collect`), then render REPORT.md from the results file it wrote."""
    cfg = cfg if cfg is not None else _config.default()
    collect(out, cfg, progress, tune_pid)
    return render_file(Path(out) / "results.json", cfg)


def bench_section(out: Path) -> dict:
    """The training-speed data: every ``bench train --save OUT/bench_train*.json`` file, and the shared settings."""
    runs = [json.loads(f.read_text()) for f in sorted(Path(out).glob("bench_train*.json"))]
    if runs and runs[0].get("settings"):  # the settings the first file was measured with
        return {"runs": runs, "settings": runs[0]["settings"]}
    from .training import settings  # (files before they were saved: today's; torch, imported only then)

    return {"runs": runs, "settings": settings()}


def refresh_bench(results: str | Path) -> None:
    """Replace the training data in ``results``: the speed with the bench files beside it (they are measured on
    their own, with ``robofish bench train``), the shipped lines with the policies' sidecars (a line
    retrained and shipped); nothing else in the file changes."""
    results = Path(results)
    R = json.loads(results.read_text())
    R["bench"] = bench_section(results.parent)
    R["training"] = _training_rows()
    data = json.dumps(json_safe(R), indent=1).encode()
    atomic_write(results, lambda f: f.write(data))


def _robustness(folder: Path) -> list[dict] | None:
    """The robustness tables beside the results (``robofish robustness --save robustness*.json``: the target
    benchmark's, then any other protocol's), or None."""
    files = sorted(Path(folder).glob("robustness*.json"), key=lambda f: (f.name != "robustness.json", f.name))
    return [json.loads(f.read_text()) for f in files] or None


#: the seeds studies the verdicts are measured on (``robofish seeds --save``), by protocol
SEED_STUDIES = {"target": "seeds.json", "target-hard": "seeds-target-hard.json", "target-current": "seeds-target-current.json"}


def _verdicts(folder: Path) -> dict | None:
    """The paper's claims judged on the seeds studies beside the results (evaluation.verdicts), written to
    FOLDER/verdicts.json (the data the report's section renders), or None without any study of today's model."""
    cfg = _config.default()
    today = int(cfg["fish.joint_actuator.envelope"])
    studies = {}
    for protocol, name in SEED_STUDIES.items():
        f = Path(folder) / name
        if f.is_file():
            st = json.loads(f.read_text())
            if st.get("servo_envelope") == today:  # a study of an older model judges nothing here
                studies[protocol] = st
    if not studies:
        return None
    V = verdicts.judge(studies, int(cfg.num("protocols.metrics.bootstrap_resamples")))
    data = json.dumps(json_safe(V), indent=1, allow_nan=False).encode()
    atomic_write(Path(folder) / "verdicts.json", lambda fh: fh.write(data))
    return V


def render_file(results: str | Path, cfg: _config.Config | None = None) -> Path:
    """REPORT.md next to ``results``, rendered from that file (and the robustness tables and seeds studies
    beside it, which ``robofish robustness`` and ``robofish seeds`` write on their own, so a re-run table
    shows without re-running the report)."""
    results = Path(results)
    try:
        R = json.loads(results.read_text())
    except json.JSONDecodeError as e:
        raise results_schema.ResultsError(f"{results}: not a JSON file ({e})") from None
    results_schema.check(R, str(results))  # the shape the sections read, before any of them does
    rb = _robustness(results.parent)
    if rb is not None:
        R["robustness"] = rb
    seeds_file = results.parent / "seeds.json"
    if seeds_file.is_file():
        R["seeds"] = json.loads(seeds_file.read_text())
    R["verdicts"] = _verdicts(results.parent)
    md = render(R, cfg)
    path = results.parent / "REPORT.md"
    path.write_text(md)
    return path


def _figures(out: Path, res0, circ, rect, cst, gst, seeds=None) -> list[tuple[str, str]]:
    figs = []
    if "TD3-CPG" in res0:
        figs.append(("Target benchmark, TD3-CPG (Figs. 5, 7)", figures.target_trajectories(
            res0["TD3-CPG"], out / "figures/target_td3.png", "TD3-CPG")))
        slow = max(res0["TD3-CPG"].episodes, key=lambda e: e["arrival_time_s"] if e["success"] else -1)
        figs.append(("λ, CPG joint outputs, beat frequency and speed of the slowest TD3-CPG episode (Figs. 8–9)",
                     figures.episode_traces(res0["TD3-CPG"], slow["episode"], out / "figures/traces_td3.png",
                                            f"TD3-CPG, episode {slow['episode']} ({slow['group']})")))
        figs.append(("Arrival times (Fig. 10)", figures.arrival_histograms(res0, out / "figures/arrival_hist.png")))
        for name in res0:
            if name in ("TD3-CPG", "PID-CPG (retuned)"):
                continue
            safe = name.split()[0].lower().replace("-cpg", "")
            figs.append((f"Target benchmark, {name}", figures.target_trajectories(
                res0[name], out / f"figures/target_{safe}{'_nocpg' if 'no CPG' in name else ''}.png", name)))
    if "TD3 (no CPG)" in res0 and "TD3-CPG" in res0:
        figs.append(("Joint angles, TD3 without CPG vs TD3-CPG (Fig. 6)",
                     figures.joints_comparison(res0["TD3 (no CPG)"], res0["TD3-CPG"], out / "figures/joints_nocpg.png")))
    if circ is not None:
        figs.append(("Circular obstacle scenes (Fig. 11)", figures.circle_scenes(circ, out / "figures/circle.png",
                                                                                "TD3-CPG, circle protocol")))
    if rect is not None:
        figs.append(("Rectangular obstacle scenarios (Fig. 12)",
                     figures.obstacle_scenes(rect, out / "figures/rect.png", "TD3-CPG, Table 7 scenarios")))
    if cst is not None and gst is not None:
        figs.append(("Station keeping (Figs. 13–15)", figures.station_figure(cst, gst, out / "figures/station.png")))
    if seeds:
        figs.append((f"Seeds: arrival-time profile and per-seed figures, {seeds['protocol']} (beyond the paper)",
                     figures.seeds_profile(seeds, out / "figures/seeds_profile.png")))
    logs = _training_logs()
    if any(logs.values()):
        figs.append(("Training curves", figures.training_curves(logs, out / "figures/training.png")))
    return figs


def _r2(res, i):
    m = np.isfinite(res.traces["t"][:, i])
    return sine_fit_r2(res.traces["theta1"][m, i], res.control_period), sine_fit_r2(res.traces["theta2"][m, i],
                                                                                    res.control_period)


def _training_logs() -> dict[str, list[dict]]:
    logs = {}
    for f in sorted((POLICY_DIR / "logs").glob("*.eval.csv")):
        with open(f) as fh:
            logs[f.name.split(".")[0]] = list(csv.DictReader(fh))
    return logs


def _training_rows() -> list[dict]:
    rows = []
    for f in sorted(POLICY_DIR.glob(f"*{SUFFIX}.json")):
        side = json.loads(f.read_text())
        v = side.get("validation", {})
        ta = side.get("train_args", {})
        rows.append({"policy": f.name[:-len(SUFFIX + ".json")], "algo": side.get("algo"), "fish": ta.get("num_fish", "–"),
                     "utd": ta.get("utd", "–") if side.get("algo") != "ppo" else "– (on-policy)",
                     "episodes": v.get("episodes", "–"), "wall_min": v.get("wall_s", math.nan) / 60 if v else math.nan,
                     "score": v.get("score", math.nan), "command": side.get("command", "")})
    return rows


def command(a) -> int:
    t0 = time.time()
    if getattr(a, "refresh_currents", False):
        path = refresh_currents(a.out, progress=not a.no_progress)
    elif getattr(a, "render_only", False):
        if getattr(a, "refresh_bench", False):
            refresh_bench(Path(a.out) / "results.json")
        path = render_file(Path(a.out) / "results.json")
    else:
        path = generate(a.out, progress=not a.no_progress, tune_pid=not a.no_tune_pid)
    r = {"report": str(path), "wall_s": round(time.time() - t0, 1)}
    emit(r, a.json, [f"report: wrote {path} in {r['wall_s']:.0f} s"])
    return 0
