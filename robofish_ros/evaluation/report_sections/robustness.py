"""REPORT.md's robustness table: each policy under perturbations of the model it never trained on."""

from __future__ import annotations

from .claims import ALPHA
from .format import _ci, _count, _f, _fin, _g, _pct, _table


def robustness_section(R: dict) -> list[str]:
    """The robustness tables (``robofish robustness``, ``reports/robustness*.json``): every controller under
    every declared perturbation, McNemar against its own nominal run; the claims follow the numbers."""
    tables = R.get("robustness") or []
    md = []
    for T in [tables] if isinstance(tables, dict) else tables:
        md += _robustness_table(T)
    return md



def _robustness_table(T: dict) -> list[str]:
    ctrls = [c["name"] for c in T["controllers"]]
    rows = {(r["controller"], r["perturbation"]): r for r in T["rows"]}
    perts = T["perturbations"]
    env_off = T["nominal"].get("envelope") == 0
    table = [["nominal"] + [_robustness_cell(rows.get((c, "nominal")), True) for c in ctrls]]
    table += [[p["label"]] + [_robustness_cell(rows.get((c, p["name"]))) for c in ctrls] for p in perts]
    defs = _robustness_definitions(T)
    md = [f"## Robustness: the shipped controllers under changes they were not trained on ({T['protocol']}, seed "
          f"{T['seed']}, {T['episodes']} episodes)", "",
          "Every controller runs its nominal episodes, then the same episodes (same targets, same noise seeds) under "
          "each perturbation, one change at a time, declared once in `robofish_ros/evaluation/robustness.py` and "
          "applied through `Config.override` (the schema re-checks every value), the scenario's current or a "
          "delaying wrapper around the policy; no model code is touched. Cell: success % with its Wilson 95 % CI · "
          "arrival time, " + T["arrival_statistic"].split(" (")[0] + " · McNemar's exact p against the controller's "
          "own nominal run (paired over episodes). n/a: the change means nothing for that controller (the reason is "
          "in `reports/robustness.json`).", ""]
    if env_off:
        md += ["The nominal configuration runs without the servo's torque-speed envelope "
               "(`fish.joint_actuator.envelope` is off); a lower stall torque means nothing there, so the stall-torque row "
               "switches the envelope on, and the *servo envelope on* row (nominal torque) separates the two: the "
               "stall-torque row's second p is against that row.", ""]
    md += [_table(["perturbation", *ctrls], table), ""]
    md += _robustness_findings(T, rows)
    md += [_table(["perturbation", "what changes", "why"], defs), ""]
    if T.get("figure"):
        md += [f"![Robustness: success and arrival per perturbation and controller]({T['figure']})", ""]
    if T.get("command"):
        md += [f"Regenerate: `{T['command']}` (then `robofish report --render-only`).", ""]
    return md



def _robustness_cell(r, nominal=False) -> str:
    """success % with its CI · arrival, and McNemar's p against the nominal run (and a reference row's)."""
    if r is None:
        return "–"
    if "not_applicable" in r:
        return "n/a"
    s = f"**{_pct(r['success_rate'], 0)}** {_ci(r['wilson_ci'], 0)} · {_f(r['arrival_median_s'], 1)} s"
    if nominal:
        return s
    s += f" · p {r['mcnemar_exact_p']:.3g}"
    ref = r.get("reference")
    return s + (f" (p {ref['mcnemar_exact_p']:.3g} vs {ref['perturbation']})" if ref else "")



def _robustness_definitions(T: dict) -> list[list[str]]:
    """Each perturbation's row of the definitions table: its label, what changes, why."""
    defs = []
    for p in T["perturbations"]:
        what = [f"`{k}` {_g(v['from'])} → {_g(v['to'])} {'' if v['unit'] == '1' else v['unit']}".rstrip()
                for k, v in p["config"].items()]
        if p["delay_steps"]:
            what.append(f"the policy sees the observation of {p['delay_steps']} control period(s) "
                        f"({p['delay_steps'] * T['nominal']['control_period_s']:g} s) ago")
        if p["current"]:
            what.append(f"constant current {p['current']['speed_mps']:g} m/s toward {p['current']['direction_deg']:g}° "
                        "(world frame) in every episode")
        defs.append([p["label"], "; ".join(what), p["reason"]])
    return defs



def _robustness_findings(T: dict, rows: dict) -> list[str]:
    """What the table says: the runs McNemar separates from nominal, the largest loss, the largest slow-down."""
    perts = T["perturbations"]
    md: list[str] = []
    worse, better = [], []
    for (c, name), r in rows.items():
        if name == "nominal" or "mcnemar_exact_p" not in r or r["mcnemar_exact_p"] >= ALPHA:
            continue
        label = next(p["label"] for p in perts if p["name"] == name)
        (worse if r["perturbed_only"] < r["nominal_only"] else better).append(
            f"{c} under {label} ({r['nominal_only']}/{r['perturbed_only']}, p {r['mcnemar_exact_p']:.3g})")
    drops = [(r["success_rate"] - rows[(r["controller"], "nominal")]["success_rate"], r) for r in T["rows"]
             if r["perturbation"] != "nominal" and "success_rate" in r]
    lo = min(drops, key=lambda d: d[0]) if drops else None
    if worse or better:
        md += [f"At p < {ALPHA:g} (McNemar exact; discordant pairs nominal only / perturbed only): "
               + (f"worse: {'; '.join(worse)}." if worse else "none worse.")
               + (f" Better: {'; '.join(better)}." if better else ""), ""]
    else:
        md += [f"McNemar separates no perturbed run from its nominal run at p < {ALPHA:g}.", ""]
    if lo is not None and lo[0] < 0:
        r = lo[1]
        label = next(p["label"] for p in perts if p["name"] == r["perturbation"])
        md += [f"Largest loss of success: {r['controller']} under {label}, {_pct(r['success_rate'], 0)} % against "
               f"{_pct(rows[(r['controller'], 'nominal')]['success_rate'], 0)} % nominal "
               f"({_count(r['timeouts'], 'timeout')}, {_count(r['collisions'], 'collision')}).", ""]
    slow = [r for r in T["rows"] if _fin(r.get("arrival_change_median_s"))]
    if slow:
        r = max(slow, key=lambda r: r["arrival_change_median_s"])
        if r["arrival_change_median_s"] > 0:
            label = next(p["label"] for p in perts if p["name"] == r["perturbation"])
            md += [f"Largest slow-down: {r['controller']} under {label}, {_f(r['arrival_change_median_s'], 2)} s "
                   f"(median paired change of arrival over the {r['both_solved']} episodes both runs solved).", ""]
    return md
