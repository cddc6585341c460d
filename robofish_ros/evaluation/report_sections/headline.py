"""REPORT.md's headline: each task's figure beside the paper's, and what falls short."""

from __future__ import annotations

from ...core import config as _config
from .. import paper
from .format import _fin, _percent, _seconds, _table, _three
from .shortfalls import shortfalls


# ------------------------------------------------------------------- headline
def headline(R: dict, cfg: _config.Config) -> list[str]:
    """Paper vs ours on each headline row, on the report's seed and on a fresh seed, with a plain
    verdict over both (higher is better unless noted): better / worse only when both seeds agree."""
    seeds = R["meta"]["seeds"]
    rows = _HeadlineRows()
    _headline_target(rows.add, R)
    _headline_tasks(rows.add, R)
    if not rows.rows:
        return []
    return ["## Headline: paper vs ours", "",
            _table(["row", "paper", f"ours (seed {seeds['report']})", f"ours (fresh seed {seeds['fresh']})", "verdict"],
                   rows.rows), "", *shortfalls(R, cfg)]



class _HeadlineRows:
    """The headline table's rows: paper, ours on both seeds, and the verdict over both."""

    def __init__(self):
        self.rows: list[list[str]] = []

    def add(self, what, paper_v, ours_v, fmt, lower_better=False, fresh_v=None):
        if not _fin(ours_v):
            return
        verdicts = []
        for v in (ours_v, fresh_v):
            if _fin(v):
                verdicts.append("equal" if abs(v - paper_v) <= 1e-9 else
                                ("better" if (v < paper_v if lower_better else v > paper_v) else "worse"))
        v = verdicts[0] if len(set(verdicts)) == 1 else ("mixed" if "better" in verdicts and "worse" in verdicts
                                                         else next(x for x in verdicts if x != "equal"))
        self.rows.append([what, fmt(paper_v), fmt(ours_v), fmt(fresh_v) if _fin(fresh_v) else "–",
                          "**better**" if v == "better" else v])



def _headline_target(add, R: dict) -> None:
    """The target benchmark's rows: TD3-CPG against Table 2, and the baselines' success."""
    t0, t1 = R.get("target_seed0", {}), R.get("target_seed1", {})
    td3, td3f = t0.get("TD3-CPG"), t1.get("TD3-CPG", {})
    p2 = paper.TABLE2
    if td3:
        add("TD3-CPG target benchmark success", p2["TD3-CPG"][0] / 100, td3["success_rate"], _percent,
            fresh_v=td3f.get("success_rate"))
        add("TD3-CPG arrival time (lower is better)", p2["TD3-CPG"][2][0], td3["arrival_time_mean_s"], _seconds, True,
            td3f.get("arrival_time_mean_s"))
        add("TD3-CPG path stretch (lower is better)", p2["TD3-CPG"][3][0], td3["path_stretch_mean"], _three, True,
            td3f.get("path_stretch_mean"))
        add("TD3-CPG energy proxy, m²/s (lower is better)", p2["TD3-CPG"][4][0], td3["energy_proxy_mean"], _three, True,
            td3f.get("energy_proxy_mean"))
    for name in ("DDPG-CPG", "PPO-CPG", "PID-CPG", "TD3 (no CPG)"):
        if name in t0:
            add(f"{name} success (baseline; measured, not a target)", p2[name][0] / 100, t0[name]["success_rate"], _percent,
                fresh_v=t1.get(name, {}).get("success_rate"))



def _headline_tasks(add, R: dict) -> None:
    """The other tasks' rows: random start, the circle, the rectangles, station keeping."""
    fresh = R.get("fresh", {})
    if "random_start" in R:
        add("random start success", paper.TABLE5["successes"] / paper.TABLE5["n"], R["random_start"]["success_rate"],
            _percent, fresh_v=fresh.get("random-start", {}).get("success_rate"))
    if "circle" in R:
        c, p6, cf = R["circle"], paper.TABLE6, fresh.get("circle", {})
        add("circle success", p6["success"] / 100, c["success_rate"], _percent, fresh_v=cf.get("success_rate"))
        add("circle collisions (lower is better)", p6["collision"] / 100, c["collision_rate"], _percent, True,
            cf.get("collision_rate"))
        add("circle safe-pass rate", p6["safe_pass"] / 100, c["safe_pass_rate"], _percent, fresh_v=cf.get("safe_pass_rate"))
        add("circle minimum clearance, centre of mass, m", p6["min_clearance"][0], c.get("min_com_clearance_mean_m"),
            _three, fresh_v=cf.get("min_com_clearance_mean_m"))
        add("circle minimum clearance, hull, m", p6["min_clearance"][0], c["min_clearance_mean_m"], _three,
            fresh_v=cf.get("min_clearance_mean_m"))
    if "rect" in R:
        add("rectangles success", paper.TABLE7_TOTAL["successes"] / paper.TABLE7_TOTAL["n"], R["rect"]["success_rate"],
            _percent, fresh_v=fresh.get("rect", {}).get("success_rate"))
    if "constant" in R:
        add("station keeping stay ratio, constant", paper.TABLE9["constant"][0][0] / 100,
            R["constant"]["stay_ratio_mean"], _percent, fresh_v=fresh.get("constant", {}).get("stay_ratio_mean"))
        add("station keeping stay ratio, gust", paper.TABLE9["gust"][0][0] / 100, R["gust"]["stay_ratio_mean"], _percent,
            fresh_v=fresh.get("gust", {}).get("stay_ratio_mean"))
