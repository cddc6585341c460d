"""REPORT.md's list of where the shipped policies fall short of the paper or of the bars."""

from __future__ import annotations

import math
from ...core import config as _config
from .. import paper
from .format import SOLVED, _f, _fin


def shortfalls(R: dict, cfg: _config.Config) -> list[str]:
    """Plain statements of where we lose to the paper or where the comparison is weaker than it looks."""
    out = ["### Where we fall short, and what the numbers do not show", ""]
    for part in (_short_target, _short_no_cpg, _short_ranking, _short_obstacles, _short_rect, _short_station,
                 _short_training):
        out += part(R, cfg)
    return out + [""]



def _target_rows(R: dict):
    """(every target method's seed-0 summary, TD3-CPG's, the paper's Table 2)."""
    t0 = R.get("target_seed0", {})
    return t0, t0.get("TD3-CPG"), paper.TABLE2



def _short_target(R: dict, cfg: _config.Config) -> list[str]:
    """TD3-CPG against the paper's Table 2, and the limit every CPG controller shares."""
    out = []
    t0, td3, p2 = _target_rows(R)
    model = R.get("model", {})
    if td3:
        pa, ps, pe = p2["TD3-CPG"][2][0], p2["TD3-CPG"][3][0], p2["TD3-CPG"][4][0]
        a, s, e = td3["arrival_time_mean_s"], td3["path_stretch_mean"], td3["energy_proxy_mean"]
        if a > pa and s > ps:
            text = (f"- **TD3-CPG is slower and less direct than the paper's**: arrival {a:.2f} s vs {pa:.2f} s, stretch "
                    f"{s:.3f} vs {ps:.3f}, energy {e:.3f} vs {pe:.3f} m²/s.")
            if "speed_mps" in model:
                turn = model["turn"]
                text += (f" Our fish swims {model['speed_mps']:.2f} m/s at κ = 1 (the target task does not modulate κ) "
                         f"and turns with λ ≤ {turn['lambda']:g} (a {turn['angle_deg']:g}° turn takes "
                         f"~{turn['seconds']:.0f} s), so rear targets cost a wide arc; a larger λ_max or letting the "
                         "target policy use κ are the obvious levers, not tried here.")
            out.append(text)
        cpg = {k: v["arrival_time_mean_s"] for k, v in t0.items() if k != "TD3 (no CPG)" and v["success_rate"] >= SOLVED}
        if len(cpg) > 1:
            out.append(f"- The limit looks like the model's, not the learner's: every CPG controller that reaches all targets "
                       f"arrives within {min(cpg.values()):.2f}–{max(cpg.values()):.2f} s ({', '.join(sorted(cpg))})"
                       + (", the retuned PID included." if "PID-CPG (retuned)" in cpg else "."))
    return out



def _short_no_cpg(R: dict, cfg: _config.Config) -> list[str]:
    """TD3 without CPG on our model: its speed and its joints."""
    out = []
    t0, td3, p2 = _target_rows(R)
    if "TD3 (no CPG)" in t0 and td3:
        n = t0["TD3 (no CPG)"]
        fastest = all(n["arrival_time_mean_s"] < v["arrival_time_mean_s"] for k, v in t0.items() if k != "TD3 (no CPG)")
        lim = cfg.num("fish.joint_servo.angle_limit")
        thr = cfg.num("protocols.metrics.sine_r2_threshold")
        lead = ("**TD3 without CPG is the fastest controller on our model**" if fastest
                else "**TD3 without CPG**")
        out.append(f"- {lead} ({n['arrival_time_mean_s']:.2f} s, energy {n['energy_proxy_mean']:.3f} m²/s), unlike the "
                   f"paper's ({p2['TD3 (no CPG)'][2][0]:.2f} s). Direct joint commands may use the full ±{lim:g}° joint "
                   "range at any rhythm, and our quasi-steady drag model rewards large tail amplitude; its joint motion "
                   f"is {'still not ' if n['biomimetic_rate'] < 0.5 else ''}biomimetic "
                   f"({100 * n['biomimetic_rate']:.0f} % of episodes with both sine-fit R² ≥ {thr:g}; R² "
                   f"{n['r2_theta1_mean']:.2f} / {n['r2_theta2_mean']:.2f}, θ2 saturated "
                   f"{100 * n['saturation_theta2_mean']:.0f} % of the time vs the paper's "
                   f"{paper.JOINTS_NOCPG['saturation_theta2'][0]:.0f} %).")
    return out



def _short_ranking(R: dict, cfg: _config.Config) -> list[str]:
    """The paper's ranking of learners, and PID-CPG with the paper's gains."""
    out = []
    t0, td3, p2 = _target_rows(R)
    same = [k for k in ("DDPG-CPG", "PPO-CPG", "TD3 (no CPG)") if k in t0 and t0[k]["success_rate"] >= SOLVED]
    if same and td3 and td3["success_rate"] >= SOLVED:
        ps = sorted({f"{R['paired'][k]['mcnemar_p']:.3g}" for k in same if k in R.get("paired", {})})
        text = (f"- **The paper's ranking of learners is not reproduced**: {', '.join(same)} also reach every target, so "
                f"McNemar finds no difference in success (p = {', '.join(ps)})")
        gains = [(k, -R["paired"][k]["metrics"]["arrival_time_s"]["mean_difference"]) for k in ("DDPG-CPG", "PPO-CPG")
                 if k in same and k in R.get("paired", {})]
        if gains:
            text += ("; TD3-CPG arrives " + " and ".join(f"{abs(g):.2f} s {'earlier' if g > 0 else 'later'} than {k}"
                                                          for k, g in gains) + " (Table 4)")
        text += (f". Our target task is easier for every learner ({cfg.num('tasks.control.episode_time'):g} s for a "
                 f"~{td3['arrival_time_mean_s']:.0f} s swim).")
        pid = t0.get("PID-CPG")
        if pid and pid["success_rate"] < p2["PID-CPG"][0] / 100:
            text += (f" PID-CPG with the paper's gains does worse than the paper's ({100 * pid['success_rate']:.0f} % vs "
                     f"{p2['PID-CPG'][0]:.0f} %)")
            tuned = t0.get("PID-CPG (retuned)")
            text += (", but a retuned PID matches TD3-CPG." if tuned and tuned["success_rate"] >= td3["success_rate"]
                     else ".")
        out.append(text)
    return out



def _short_obstacles(R: dict, cfg: _config.Config) -> list[str]:
    """The circle: clearances and safe passes against Table 6."""
    out = []
    if "circle" in R:
        c, p6 = R["circle"], paper.TABLE6
        com, hull = c.get("min_com_clearance_mean_m"), c["min_clearance_mean_m"]
        closer = [w for w, v in (("centre of mass", com), ("hull", hull)) if _fin(v) and v < p6["min_clearance"][0]]
        if closer:
            text = (f"- **Obstacles are passed closer than in the paper** ({' and '.join(closer)}): mean minimum clearance "
                    f"{_f(com, 2)} m from the centre of mass, {_f(hull, 2)} m from the hull, vs the paper's "
                    f"{p6['min_clearance'][0]:.2f} m")
            if c["safe_pass_rate"] < p6["safe_pass"] / 100:
                text += (f", and the safe-pass rate ({100 * c['safe_pass_rate']:.0f} %, hull ≥ "
                         f"{cfg.num('tasks.reward_obstacle.safe_pass_clearance'):.2f} m) is below the paper's "
                         f"{p6['safe_pass']:.0f} %")
                text += " although nothing collides" if c["collisions"] == 0 else ""
            out.append(text + ".")
    return out



def _short_rect(R: dict, cfg: _config.Config) -> list[str]:
    """How mild our reading of the rectangles is."""
    out = []
    if "rect" in R and R["rect"]["success_rate"] >= paper.TABLE7_TOTAL["successes"] / paper.TABLE7_TOTAL["n"]:
        t50 = R.get("rect_detail", {}).get("arrival_time_p50_s")
        out.append("- **Our rectangle reading is mild**: with the opening on or near the straight path the fish threads it "
                   f"with small corrections (T50 ≈ {_f(t50, 1)} s, close to a straight swim); a true slalom reading "
                   "(overlapping bars) would be harder. SPEC §6's reading is what we implement.")
    return out



def _short_station(R: dict, cfg: _config.Config) -> list[str]:
    """Station keeping against Table 9."""
    out = []
    if "constant" in R and "gust" in R:
        pc, pg = paper.TABLE9["constant"], paper.TABLE9["gust"]
        if R["constant"]["stay_ratio_mean"] > pc[0][0] / 100 and R["gust"]["stay_ratio_mean"] > pg[0][0] / 100:
            f, pf = R["constant"]["frequency_mean_hz_all"], pc[5][0]
            t1, t2 = cfg.num("currents.gust.pulse1_time"), cfg.num("currents.gust.pulse2_time")
            text = "- Station keeping beats the paper's stay ratio by a wide margin"
            if f < pf:
                text += (f", at a lower beat frequency ({f:.2f} Hz vs {pf:.2f} Hz): our policy slows the CPG with κ and "
                         "holds position with small heading corrections")
            out.append(text + f"; our gust pulse times ({t1:g} s, {t2:g} s) are our choice.")
    return out



def _short_training(R: dict, cfg: _config.Config) -> list[str]:
    """Training time, not comparable one to one."""
    out = []
    walls = [r["wall_min"] for r in R.get("training", []) if _fin(r.get("wall_min"))]
    here = f"at most {math.ceil(max(walls))} min here" if walls else "minutes here"
    out.append(f"- Training time is not comparable one-to-one: {paper.TRAINING_MINUTES} min in {paper.TRAINING_PLATFORM} "
               f"on a GPU machine vs {here}, on a different model of the fish.")
    return out
