"""REPORT.md's sections beyond the paper on harder targets and on currents."""

from __future__ import annotations

import math
import statistics
from ...core import config as _config
from .. import paper
from .claims import ALPHA
from .format import _BARS, _ci, _f, _fin, _ms, _pct, _table


def target_hard(R: dict, cfg: _config.Config) -> list[str]:
    """The target-hard protocol: every learner and PID, McNemar and paired bootstrap against TD3-CPG."""
    H = R.get("target_hard")
    if not H:
        return []
    p = "protocols.target_hard."
    dlo, dhi = cfg[p + "distance_range"]
    vlo, vhi = cfg[p + "current_speed_range"]
    alo, ahi = cfg[p + "cross_angle_range"]
    n_boot = int(cfg.num("protocols.metrics.bootstrap_resamples"))
    rows = []
    for name, s in H.items():
        c = R.get("paired_hard", {}).get(name)
        rows.append([name, f"**{_pct(s['success_rate'])}** {_ci(s['wilson_ci'])}",
                     _ms(s["arrival_time_mean_s"], s["arrival_time_std_s"], 2),
                     _ms(s["path_stretch_mean"], s["path_stretch_std"]), *_comparison_cells(c)])
    ranked = sorted(H.items(), key=lambda kv: (-kv[1]["success_rate"], kv[1]["arrival_time_mean_s"]))
    sig = [n for n, c in R.get("paired_hard", {}).items() if c["mcnemar_p"] < ALPHA]
    n = next(iter(H.values()))["episodes"]
    return [f"## target-hard: a benchmark on which learners can differ ({n} targets, seed "
            f"{R['meta']['seeds']['report']})", "",
            f"The benchmark's sectors at {dlo:g}–{dhi:g} m, a constant current of {vlo:g}–{vhi:g} m/s flowing at "
            f"{alo:g}–{ahi:g}° to the start–target line (either side), and {cfg.num(p + 'time_limit'):g} s instead of "
            f"{cfg.num('tasks.control.episode_time'):g} s (`config/protocols.yaml: target_hard`). The policies are the "
            "shipped target-task ones, trained without currents" + (", and each learner trained in currents (see target-current)"
                                                       if any("currents" in k for k in H) else "") + ". Differences are TD3-CPG minus the row (success in "
            "percentage points, paired bootstrap over episodes; arrival over the episodes both solved, "
            f"{format(n_boot, ',').replace(',', ' ')} resamples); McNemar: χ² with continuity correction "
            "(discordant pairs TD3-CPG only / row only).", "",
            _table(["controller", "success % [Wilson]", "arrival (s)", "stretch", "success diff [95 % CI]",
                    "McNemar p (discordant)", "arrival diff (s) [95 % CI]"], rows), "",
            "Ranking by success (then arrival): " + " > ".join(k for k, _ in ranked) + ". "
            + (f"TD3-CPG differs from {', '.join(sig)} at p < {ALPHA:g} (McNemar)." if sig else
               f"McNemar separates none of them from TD3-CPG at p < {ALPHA:g}."), ""]



#: the bars set for the TD3-CPG trained in currents (the other learners trained in currents are compared,
#: not held to bars)
CURRENT_BARRED = "TD3-CPG (trained in currents)"


CURRENT_BARRED = "TD3-CPG (trained in currents)"
CURRENT_BAR = _BARS.num("protocols.bars.target_current_success")  # success on target-current, each seed


CURRENT_BAR = _BARS.num("protocols.bars.target_current_success")  # success on target-current, each seed
# the Table-2 bars in still water: success, arrival within a tolerance of the paper's
STILL_BAR, ARRIVAL_TOLERANCE = _BARS.num("protocols.bars.target_success"), _BARS.num("protocols.bars.arrival_tolerance")



def _paired_row(name, s, c):
    return [name, f"**{_pct(s['success_rate'])}** {_ci(s['wilson_ci'])}", s["timeouts"],
            _ms(s["arrival_time_mean_s"], s["arrival_time_std_s"], 2), *_comparison_cells(c)]



def _comparison_cells(c):
    """A row's paired comparison with TD3-CPG (None: the reference row): success difference with its
    bootstrap CI, McNemar p with the discordant pairs, arrival difference over the episodes both solved."""
    arr = c["metrics"]["arrival_time_s"] if c else None
    return ["reference" if c is None else
            f"{100 * c['success_rate_difference']:+.0f} pts [{100 * c['success_rate_difference_ci'][0]:+.0f}, "
            f"{100 * c['success_rate_difference_ci'][1]:+.0f}]",
            "–" if c is None else f"{c['mcnemar_p']:.3g} ({c['a_only']}/{c['b_only']})",
            "–" if c is None else ("none solved by both" if not c["both_solved"] else
                                   f"{_f(arr['mean_difference'], 2)} [{_f(arr['bootstrap_ci'][0], 2)}, "
                                   f"{_f(arr['bootstrap_ci'][1], 2)}] (n={c['both_solved']})")]



def target_hard_reach(R: dict, cfg: _config.Config) -> list[str]:
    """Which target-hard episodes a straight swim can make in time at all, at the model's top speed and at 0.47 m/s."""
    H = R.get("target_hard_reach")
    if not H:
        return []
    rows_all = H["episodes"]
    limit = H["time_limit_s"]
    cannot, cannot_top = H["cannot_nominal"], H["cannot_top"]
    # a swim that can never be made is inf in memory and null in results.json
    t_top = [r["straight_time_top_s"] for r in rows_all if _fin(r["straight_time_top_s"])]
    t_nom = [r["straight_time_nominal_s"] for r in rows_all if _fin(r["straight_time_nominal_s"])]
    rows = _reach_rows(H)
    solved = {k: v for k, v in H["solved_though_cannot_nominal"].items() if v}
    nom = f"{H['nominal_speed_mps']:g} m/s"
    md = [f"### target-hard: what a straight swim can make in {limit:g} s", "",
          f"Each episode's lower bound: a straight swim at constant speed through the water, heading so as to cancel "
          "the current's cross component (the fastest path in a uniform current), from the start to the "
          f"{H['goal_radius_m']:g} m goal radius; the turn from the start heading and the start from rest come on top "
          f"(`robofish_ros/evaluation/reach.py`). **Top speed** = the model's net speed of a straight open-loop CPG "
          f"swim at the largest frequency gain the modulation allows (eq. 28 at a full action: κ_max = "
          f"{H['kappa_max']:.3f}, {H['top_beat_hz']:.2f} Hz): **{H['top_speed_mps']:.3f} m/s**. The target task's CPG "
          f"learners cannot reach it: eq. 26 keeps κ = 1 ({H['unit_gain_beat_hz']:.2f} Hz, "
          f"{H['unit_gain_speed_mps']:.3f} m/s on this model), so {nom} is their bound; only direct drive (TD3 "
          "without CPG) may beat faster.", "",
          f"- at the top speed: straight-swim times {_f(min(t_top, default=None), 1)}–{_f(max(t_top, default=None), 1)} s "
          f"(median {_f(statistics.median(t_top) if t_top else None, 1)} s); {len(cannot_top)} of {len(rows_all)} episodes cannot be made in "
          f"{limit:g} s" + (f" ({', '.join(map(str, cannot_top))})" if cannot_top else "") + ".",
          f"- at {nom}: **{len(cannot)} of {len(rows_all)} episodes cannot be made at all** in {limit:g} s (straight-swim "
          "time over the limit, or a current too strong to hold the line)"
          + (f": episodes {', '.join(map(str, cannot))}" if cannot else "") + "; the straight swims take "
          f"{_f(min(t_nom), 1) if t_nom else '–'}–{_f(max(t_nom), 1) if t_nom else '–'} s.",
          "- solved although a straight swim at that speed cannot make them: "
          + ("; ".join(f"{k} {len(v)}" for k, v in solved.items()) if solved else "by no controller") + "."]
    md += _reach_against_runs(H, nom)
    md.append("")
    if rows:
        md += [_table(["episode", "sector", "distance (m)", "bearing (°)", "current (m/s)", "along (m/s)",
                       "across (m/s)", f"straight at {nom} (s)", "turn (s)", "turn + straight (s)",
                       "straight at top speed (s)", "solved by"], rows), ""]
    return md



def _reach_rows(H: dict) -> list[list]:
    """The table's rows: the episodes that cannot be made at the nominal speed, or not with the turn first."""
    cannot = H["cannot_nominal"]
    tight = set(cannot) | set(H.get("over_limit_with_turn", []))
    never = "never"
    rows = [[r["episode"], r["group"], _f(r["distance_m"], 2), _f(r.get("bearing_deg"), 0), _f(r["current_mps"], 3),
             _f(r["along_mps"], 3), _f(r["across_mps"], 3),
             _f(r["straight_time_nominal_s"], 1) if _fin(r["straight_time_nominal_s"]) else never,
             _f(r.get("turn_s"), 1),
             _f(r.get("turn_then_straight_nominal_s"), 1) if _fin(r.get("turn_then_straight_nominal_s")) else never,
             _f(r["straight_time_top_s"], 1) if _fin(r["straight_time_top_s"]) else never,
             ", ".join(r["solved_by"]) or "nobody"]
            for r in H["episodes"] if r["episode"] in tight]
    return rows



def _reach_against_runs(H: dict, nom: str) -> list[str]:
    """The turn-first estimate, and which controllers beat the bounds."""
    rows_all, limit = H["episodes"], H["time_limit_s"]
    md: list[str] = []
    if "over_limit_with_turn" in H:
        over = H["over_limit_with_turn"]
        md.append(f"- an estimate, not a bound: first turning to face the target from rest at full bias (λ = "
                  f"{H['turn_lambda']:g}, open loop; the fish also drifts while it turns), then the straight swim at {nom}: "
                  f"**{len(over)} of {len(rows_all)} episodes take longer than {limit:g} s**"
                  + (f" ({', '.join(map(str, over))})" if over else "") + ".")
    if "faster_than_top" in H:
        beat_top = {k: len(v) for k, v in H["faster_than_top"].items() if v}
        beat_nom = {k: len(v) for k, v in H["faster_than_nominal"].items() if v}
        speed = H.get("mean_speed_mps", {})
        md.append("- the bounds against the runs: arrived sooner than the top-speed bound allows — "
                  + ("; ".join(f"{k} on {n} episodes (mean speed over ground {_f(speed.get(k), 3)} m/s over its "
                               "successes)" for k, n in beat_top.items()) if beat_top else "no controller")
                  + f"; sooner than the {nom} bound — "
                  + ("; ".join(f"{k} {n}" for k, n in beat_nom.items()) if beat_nom else "no controller")
                  + ". A controller that beats a bound swims faster than that speed: the CPG's top speed bounds the "
                  "CPG learners, not direct drive.")
    return md



def target_current(R: dict, cfg: _config.Config) -> list[str]:
    """target-current: the benchmark in target-hard's cross-currents, every learner against TD3-CPG, and the
    TD3-CPG trained in currents against its bars (and in still water)."""
    C = R.get("target_current")
    if not C or not C.get("seeds"):
        return []
    p = "protocols.target_current."
    vlo, vhi = cfg[p + "current_speed_range"]
    alo, ahi = cfg[p + "cross_angle_range"]
    n = next(iter(next(iter(C["seeds"].values())).values()))["episodes"]
    md = [f"## target-current: the benchmark in cross-currents (seeds {', '.join(C['seeds'])})", "",
          f"The benchmark's {n} targets, sectors, noise seeds and {cfg.num('tasks.control.episode_time'):g} s limit (the "
          f"same draw as `target`, seed for seed), each with a constant current of {vlo:g}–{vhi:g} m/s at "
          f"{alo:g}–{ahi:g}° to the start–target line, either side (`config/protocols.yaml: target_current`). Every "
          "shipped target policy was trained in still water except the rows **trained in currents** "
          "(`td3-target-current`, `ddpg-target-current`, `ppo-target-current`, `td3nocpg-target-current`: each "
          "learner's command with `--train-currents cross`, `config/currents.yaml: train_cross`). Differences and "
          "McNemar as in target-hard, against TD3-CPG (trained in still water).", ""]
    for seed, S in C["seeds"].items():
        paired = C.get("paired", {}).get(seed, {})
        rows = [_paired_row(n, s, paired.get(n)) for n, s in S.items()]
        md += [f"Seed {seed}:", "", _table(["controller", "success % [Wilson]", "timeouts", "arrival (s)",
                                            "success diff [95 % CI]", "McNemar p (discordant)",
                                            "arrival diff (s) [95 % CI]"], rows), ""]
    name = CURRENT_BARRED
    if not any(name in S for S in C["seeds"].values()):
        return md
    wet = {seed: S[name] for seed, S in C["seeds"].items() if name in S}
    still = C.get("still_water", {})
    p_arr = paper.TABLE2["TD3-CPG"][2][0]
    lines = []
    for seed in wet:
        w, st = wet[seed], still.get(seed)
        ok_w = w["success_rate"] >= CURRENT_BAR
        line = (f"- seed {seed}: target-current **{_pct(w['success_rate'])} %** {_ci(w['wilson_ci'])} "
                f"({'meets' if ok_w else 'misses'} the {100 * CURRENT_BAR:g} % bar"
                + ("" if ok_w else f" by {100 * (CURRENT_BAR - w['success_rate']):.0f} pts") + ")")
        if st:
            arr = st["arrival_time_mean_s"]
            off = (arr - p_arr) / p_arr if _fin(arr) else math.nan
            ok_s, ok_a = st["success_rate"] >= STILL_BAR, _fin(off) and abs(off) <= ARRIVAL_TOLERANCE
            line += (f"; still water (`target`) **{_pct(st['success_rate'])} %** {_ci(st['wilson_ci'])} "
                     f"({'meets' if ok_s else 'misses'} {100 * STILL_BAR:g} %), arrival {_ms(arr, st['arrival_time_std_s'], 2)} s, "
                     f"{100 * off:+.1f} % from the paper's {p_arr:g} s ({'within' if ok_a else 'outside'} "
                     f"{100 * ARRIVAL_TOLERANCE:g} %)")
        lines.append(line + ".")
    return md + [f"**{name}** against its bars:", "", *lines, ""]
