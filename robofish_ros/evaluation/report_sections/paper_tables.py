"""REPORT.md's versions of the paper's Tables 2-9 (and the PID baseline's failures)."""

from __future__ import annotations

import math
from ...core import config as _config
from .. import paper
from ..compare import PAIRED_METRICS
from .format import SECTORS, _capital, _ci, _count, _f, _minus, _ms, _pci, _pct, _table


# --------------------------------------------------------------------- tables
def table2(R: dict) -> list[str]:
    sm0, sm1 = R.get("target_seed0", {}), R.get("target_seed1", {})
    if not sm0:
        return []
    rows = []
    for name in R["methods"]:
        p = paper.TABLE2.get(name)
        s = sm0.get(name)
        if s is None:
            continue
        rows.append([name,
                     f"{p[0]:.1f} {_pci(p[1])}" if p else "–",
                     f"**{_pct(s['success_rate'])}** {_ci(s['wilson_ci'])}",
                     _pct(sm1[name]["success_rate"]),
                     _ms(*p[2]) if p else "–", _ms(s["arrival_time_mean_s"], s["arrival_time_std_s"]),
                     _ms(*p[3]) if p else "–", _ms(s["path_stretch_mean"], s["path_stretch_std"]),
                     _ms(*p[4]) if p else "–", _ms(s["energy_proxy_mean"], s["energy_proxy_std"])])
    n = next(iter(sm0.values()))["episodes"]
    md = [f"## Table 2 — controller comparison, target benchmark ({n} targets)", "",
          _table(["method", "paper success % [Wilson]", "ours success % [Wilson]",
                  f"ours, fresh seed {R['meta']['seeds']['fresh']} %", "paper arrival (s)", "ours arrival (s)",
                  "paper stretch", "ours stretch", "paper energy (m²/s)", "ours energy (m²/s)"], rows), ""]
    tuned = R.get("tuned_pid")
    if tuned:
        g = R["pid_paper_gains"]
        md += [f"PID-CPG uses the paper's gains (Kp {g['kp']:g}, Ki {g['ki']:g}, Kd {g['kd']:g}). `robofish tune-pid` "
               f"(seed {tuned['seed']}, {tuned['grid_size']} gain sets) picks Kp {tuned['kp']:g}, Ki {tuned['ki']:g}, "
               f"Kd {tuned['kd']:g} on our model ({_pct(tuned['success_rate'], 0)} % on the tuning draw); the retuned row "
               "shows how much of the PID gap is tuning rather than method.", ""]
    return md + pid_failures(R)



def pid_failures(R: dict) -> list[str]:
    """Which targets PID-CPG with the paper's gains misses, and why (apps/report.py: pid_failures)."""
    f, p2 = R.get("pid_failures"), paper.TABLE2.get("PID-CPG")
    if not f or not f["failures"]:
        return []
    n, k = f["episodes"], f["failures"]
    kinds = ", ".join(_count(v, name) for name, v in f["kinds"].items() if v)
    bins = "; ".join(f"{b['bearing_deg'][0]}–{b['bearing_deg'][1]}°: {b['failures']} of {b['episodes']}"
                     for b in f["by_bearing"] if b["episodes"])
    groups = "; ".join(f"{g} {v['failures']} of {v['episodes']}" for g, v in f["by_group"].items())
    a, b = f["failed"], f["succeeded"]
    all_timeouts = f["kinds"]["timeout"] == k
    why = (f"Every failure is a timeout: the fish keeps swimming (path stretch {_f(a['path_stretch'], 2)} against "
           f"{_f(b['path_stretch'], 2)} in the successes; mean |λ| {_f(a['mean_abs_lambda'], 2)} against "
           f"{_f(b['mean_abs_lambda'], 2)}) but its mean distance to the target stays {_f(a['distance_mean_m'], 2)} m "
           f"(successes {_f(b['distance_mean_m'], 2)} m): it turns hard for the whole episode without closing on the "
           "target, which reads as circling it (episode means, `episodes/target_seed0_PID-CPG.csv`). A target "
           "near the start heading is always reached; every miss is one the fish must first turn towards. "
           if all_timeouts else f"The failures are {kinds}. ")
    return [f"**Why PID-CPG with the paper's gains reaches {100 * (n - k) / n:.0f} %"
            + (f" (paper {p2[0]:.0f} %)" if p2 else "") + f".** It misses {k} of {n} targets ({kinds}). "
            f"By the target's bearing from the start heading: {bins} (no miss below "
            f"{f['min_failed_bearing_deg']:.0f}°). By start sector: {groups}. " + why
            + (f"The paper does not break its {100 - p2[0]:.0f} % of failures down, so" if p2 else "So") +
            " which part of the gap is our model's turn dynamics and which the gains' cannot be told from its text; "
            "the retuned row above measures the gains' share on our model.", ""]



def table3(R: dict) -> list[str]:
    sm0 = R.get("target_seed0", {})
    if not sm0:
        return []
    rows = []
    for name in sm0:
        for g in SECTORS:
            d = sm0[name]["groups"][g]
            p = paper.TABLE3.get(name, {}).get(g)
            rows.append([name, g.replace("_", " "), f"{p[0]}/{p[1]}" if p else "–",
                         f"{d['successes']}/{d['episodes']}", _ci(d["wilson_ci"]),
                         _ms(p[2], p[3]) if p and p[2] is not None else ("Failed" if p else "–"),
                         _ms(d["arrival_time_mean_s"], d["arrival_time_std_s"])])
    return ["## Table 3 — target-wise results", "",
            _table(["method", "sector", "paper", "ours", "ours Wilson 95 %", "paper arrival (s)", "ours arrival (s)"],
                   rows), ""]



def table4(R: dict, cfg: _config.Config) -> list[str]:
    if not R.get("paired"):
        return []
    rows = []
    for name, c in R["paired"].items():
        pp = paper.TABLE4.get(name)
        for j, (key, label) in enumerate(PAIRED_METRICS):
            m = c["metrics"][key]
            pm = pp[1].get(key) if pp else None
            rows.append([name if j == 0 else "",
                         (f"{pp[0]:.3g}" if pp else "–") if j == 0 else "",
                         f"{c['mcnemar_p']:.3g} (exact {c['mcnemar_exact_p']:.3g}; {c['a_only']}/{c['b_only']} discordant)"
                         if j == 0 else "", label,
                         f"{pm[0]:+.3f} [{pm[1][0]:+.3f}, {pm[1][1]:+.3f}]" if pm else "–",
                         f"{m['mean_difference']:+.3f} [{m['bootstrap_ci'][0]:+.3f}, {m['bootstrap_ci'][1]:+.3f}]"
                         f" (n={c['both_solved']})"])
    n_boot = int(cfg.num("protocols.metrics.bootstrap_resamples"))
    return [f"## Table 4 — paired differences, TD3-CPG minus baseline (seed {R['meta']['seeds']['report']})", "",
            "McNemar: χ² with continuity correction (the paper's form) and exact binomial. Metric "
            "differences over the episodes both solved, paired bootstrap 95 % CI "
            f"({format(n_boot, ',').replace(',', ' ')} resamples, seeded).", "",
            _table(["baseline", "paper McNemar p", "ours McNemar p", "metric", "paper mean diff [CI]",
                    "ours mean diff [CI]"], rows), ""]



def table5(R: dict) -> list[str]:
    s = R.get("random_start")
    if s is None:
        return []
    d = R["random_start_detail"]
    p = paper.TABLE5
    lo, hi = d["arrival_ci"][1], d["arrival_ci"][2]
    md = [f"## Table 5 — randomised initial state (TD3-CPG, {s['episodes']} trials)", "",
          _table(["metric", "paper", "ours"], [
              ["successful trials", f"{p['successes']}/{p['n']}", f"{s['successes']}/{s['episodes']}"],
              ["success rate %", f"{100 * p['successes'] / p['n']:.1f}", _pct(s["success_rate"])],
              ["Wilson 95 % CI", _pci(p["wilson"]), _ci(s["wilson_ci"])],
              ["arrival time (s)", _ms(*p["arrival"]), _ms(s["arrival_time_mean_s"], s["arrival_time_std_s"])],
              ["95 % CI of mean arrival (s)", _pci(p["arrival_ci"], 3), f"[{_f(lo)}, {_f(hi)}]"]]), ""]
    if d["failed"]:
        md += ["Failed trials: " + "; ".join(
            f"start ({e['start_x']:.2f}, {e['start_y']:.2f}) m, heading {e['start_psi_deg']:.1f}°"
            for e in d["failed"]), ""]
    return md



def table6(R: dict, cfg: _config.Config) -> list[str]:
    s = R.get("circle")
    if s is None:
        return []
    d = R["circle_detail"]
    p = paper.TABLE6

    def col(key, part):
        return _ms(*d[part][key])
    c = "protocols.circle."
    flo, fhi = cfg[c + "path_fraction_range"]
    lat = max(abs(v) for v in cfg[c + "lateral_offset_range"])
    return [f"## Table 6 — circular obstacle (TD3-CPG, {s['episodes']} episodes)", "",
            _table(["metric", "paper (all)", "ours (all)", "ours Wilson 95 %", f"ours successful (n={d['n_ok']})",
                    f"ours failed (n={d['n_bad']})"], [
                ["success rate %", f"{p['success']:.1f} {_pci(p['success_ci'])}", _pct(s["success_rate"]),
                 _ci(s["wilson_ci"]), "–", "–"],
                ["collision rate %", f"{p['collision']:.1f} {_pci(p['collision_ci'])}", _pct(s["collision_rate"]),
                 _ci(s["collision_wilson_ci"]), "–", "–"],
                ["safe-pass rate %", f"{p['safe_pass']:.1f}", _pct(s["safe_pass_rate"]), _ci(s["safe_pass_wilson_ci"]),
                 "–", "–"],
                ["arrival time (s)", _ms(*p["arrival"]), _ms(s["arrival_time_mean_s"], s["arrival_time_std_s"]), "",
                 col("arrival_time_s", "ok"), "–"],
                ["path stretch", _ms(*p["stretch"]), _ms(s["path_stretch_mean"], s["path_stretch_std"]), "",
                 col("path_stretch", "ok"), col("path_stretch", "bad")],
                ["min clearance, centre of mass (m)", _ms(*p["min_clearance"]),
                 _ms(s.get("min_com_clearance_mean_m"), s.get("min_com_clearance_std_m")), "",
                 col("min_com_clearance_m", "ok"), col("min_com_clearance_m", "bad")],
                ["min clearance, hull (m)", "–", _ms(s["min_clearance_mean_m"], s["min_clearance_std_m"]),
                 "", col("min_clearance_m", "ok"), col("min_clearance_m", "bad")],
                ["mean speed (m/s)", _ms(*p["speed"]), col("mean_speed_mps", "all"), "",
                 col("mean_speed_mps", "ok"), col("mean_speed_mps", "bad")],
                ["energy proxy (m²/s)", _ms(*p["energy"]), col("energy_proxy_m2ps", "all"), "",
                 col("energy_proxy_m2ps", "ok"), col("energy_proxy_m2ps", "bad")],
                ["mean abs(lambda)", _ms(*p["abs_lambda"]), col("mean_abs_lambda", "all"), "",
                 col("mean_abs_lambda", "ok"), col("mean_abs_lambda", "bad")]]),
            "", "Clearance: the paper's eq. 34 measures it \"from p_k\", the fish's position, so the centre-of-mass "
            "row is the one that compares with its numbers; the hull clearance (nose, CoM, joints, tail tip, minus "
            f"the {cfg.num('fish.geometry.body_half_width'):.3f} m half width) is what decides a collision "
            f"(≤ {cfg.num('tasks.reward_obstacle.collision_clearance'):g} m) and a safe pass, because the body, not "
            "its centre, is what hits an obstacle. Safe pass: success with the hull never closer than "
            f"{cfg.num('tasks.reward_obstacle.safe_pass_clearance'):.2f} m. Placement rule: circle centre on the "
            f"start–target segment at {100 * flo:.0f}–{100 * fhi:.0f} % of the way, within {lat:.2f} m of the straight "
            "path (`config/protocols.yaml`).", ""]



def table7(R: dict, cfg: _config.Config) -> list[str]:
    s = R.get("rect")
    if s is None:
        return []
    scen = cfg["protocols.rect.scenarios"]
    trials = int(cfg.num("protocols.rect.trials"))
    rows = []
    for k in range(1, len(scen) + 1):
        g = s["groups"][f"scenario_{k}"]
        pg = paper.TABLE7[k]
        rows.append([k, str(pg[0]), f"{pg[1]}/{trials}, {pg[2]} coll.", f"{g['successes']}/{g['episodes']}, "
                     f"{g['collisions']} coll.", f"{pg[3]:.2f} / {pg[4]:.2f}",
                     f"{_f(g['arrival_time_p50_s'], 2)} / {_f(g['arrival_time_p90_s'], 2)}",
                     f"{pg[5]:.3f}", f"{_f(g.get('min_com_clearance_mean_m'))} / {_f(g['min_clearance_mean_m'])}"])
    pt = paper.TABLE7_TOTAL
    rows.append(["all", "", f"{pt['successes']}/{pt['n']} = {100 * pt['successes'] / pt['n']:.1f} % {_pci(pt['success_ci'])}",
                 f"{s['successes']}/{s['episodes']} = {_pct(s['success_rate'])} % {_ci(s['wilson_ci'])}", "", "", "", ""])
    tx, ty = cfg["protocols.rect.target"]
    olo, ohi = cfg["protocols.rect.opening_offset_range"]
    hlo, hhi = cfg["protocols.rect.heading_range"]
    gaps = []
    for g in R["rect_detail"]["gaps"]:
        ps = sum(paper.TABLE7[k][1] for k in paper.TABLE7 if abs(paper.TABLE7[k][0][2] - g["gap"]) < 1e-9)
        pn = trials * sum(1 for k in paper.TABLE7 if abs(paper.TABLE7[k][0][2] - g["gap"]) < 1e-9)
        gaps.append(f"{g['label']} gap ({g['gap']:.2f} m): paper {ps}/{pn}, ours {g['successes']}/{g['episodes']} "
                    f"({g['collisions']} collisions)")
    return [f"## Table 7 — rectangular obstacles (TD3-CPG, {len(scen)} scenarios × {trials} trials)", "",
            "Geometry reading (SPEC §6): two w × h bars across the path at fractions s1, s2 of the start–target "
            f"distance ({math.hypot(tx, ty):g} m), bar 1 left and bar 2 right of the path, leaving a lateral opening of "
            f"width `gap`; per trial the opening is shifted sideways by {_minus(f'U[{olo:g}, {ohi:g}]')} m and the start "
            f"heading by {_minus(f'U[{hlo:g}°, {hhi:g}°]')}.", "",
            _table(["scenario", "(s1, s2, gap, w, h)", "paper success", "ours success", "paper T50 / T90 (s)",
                    "ours T50 / T90 (s)", "paper min clear. (m)", "ours min clear., CoM / hull (m)"], rows), "",
            _capital("; ".join(gaps)) + f". Collisions overall: paper {pt['collisions']}/{pt['n']}, ours {s['collisions']}/{s['episodes']} "
            f"{_ci(s['collision_wilson_ci'])}.", ""]



def table9(R: dict, cfg: _config.Config) -> list[str]:
    if "constant" not in R or "gust" not in R:
        return []
    rows = []
    for kind in ("constant", "gust"):
        s = R[kind]
        p = paper.TABLE9[kind]
        rows.append([kind, _ms(*p[0], d=2), f"**{_ms(100 * s['stay_ratio_mean'], 100 * s['stay_ratio_std'], 2)}**",
                     _pci(p[1]), _ci(s["stay_ratio_bootstrap_ci"]),
                     _ms(*p[2]), _ms(s["distance_mean_m_all"], s["distance_mean_m_all_std"]),
                     _ms(*p[3]), _ms(s["mean_speed_mps_all"], s["mean_speed_mps_all_std"]),
                     _ms(*p[4]), _ms(s["mean_abs_lambda_all"], s["mean_abs_lambda_all_std"]),
                     _ms(*p[5]), _ms(s["frequency_mean_hz_all"], s["frequency_mean_hz_all_std"])])
    return [f"## Table 9 — station keeping (TD3-CPG, {R['constant']['episodes']} episodes per current)", "",
            _table(["current", "paper stay %", "ours stay %", "paper bootstrap CI", "ours bootstrap CI",
                    "paper d_mean (m)", "ours d_mean (m)", "paper v_mean (m/s)", "ours v_mean (m/s)",
                    "paper abs(lambda)", "ours abs(lambda)", "paper f_mean (Hz)", "ours f_mean (Hz)"], rows), "",
            f"v_mean is the mean speed over ground (path length / {cfg.num('tasks.control.episode_time'):g} s); "
            "λ_mean is the mean |λ|.", ""]
