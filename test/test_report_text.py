"""REPORT.md rendered from a results file: a small fixture (3 target methods) through every section,
claims that follow the numbers, settings from the config, and no measured figure typed into the text."""

import ast
import copy
import json
import re
from pathlib import Path

import pytest

from robofish_ros.core import config
from robofish_ros.evaluation import paper, report_text
from robofish_ros.evaluation.report_text import render

FIXTURE = Path(__file__).parent / "fixtures" / "report_results.json"


@pytest.fixture
def R():
    return json.loads(FIXTURE.read_text())


def section(md, title):
    """The text of one '## ' or '### ' section."""
    m = re.search(rf"^#+ {re.escape(title)}.*?$(.*?)(?=^#+ |\Z)", md, re.S | re.M)
    assert m, title
    return m.group(1)


def row(md, first):
    return next(ln for ln in md.splitlines() if ln.startswith(f"| {first} |"))


def test_every_section_renders_from_the_fixture(R):
    md = render(R)
    for title in ("Headline: paper vs ours", "Where we fall short", "Table 2", "Table 3", "Table 4", "Table 5", "Table 6",
                  "Table 7", "Table 9", "Joint motion", "Training (", "Training speed", "Check against a benchmark",
                  "Figures"):
        assert re.search(rf"^#+ {re.escape(title)}", md, re.M), title
    # Table 2: one row per method, in the fixture's order, ours next to the paper's
    t2 = section(md, "Table 2")
    assert [ln.split(" | ")[0][2:] for ln in t2.splitlines() if ln.startswith("| ") and "---" not in ln][1:] == \
        R["methods"]
    s = R["target_seed0"]["TD3-CPG"]
    assert row(t2, "TD3-CPG").split(" | ")[5] == f"{s['arrival_time_mean_s']:.3f} ± {s['arrival_time_std_s']:.3f}"
    assert row(t2, "TD3-CPG").split(" | ")[4] == f"{paper.TABLE2['TD3-CPG'][2][0]:.3f} ± {paper.TABLE2['TD3-CPG'][2][1]:.3f}"
    assert "Table 2 — controller comparison, target benchmark (100 targets)" in md
    # Table 3 has 5 sectors per method
    assert len([ln for ln in section(md, "Table 3").splitlines() if ln.startswith("| TD3-CPG |")]) == 5
    # Table 4 has one block of 4 metrics per baseline
    t4 = section(md, "Table 4")
    assert t4.count("Arrival time (s)") == 2 and "(10 000 resamples, seeded)" in t4
    assert "PID-CPG uses the paper's gains" not in md  # no tuned PID in the fixture
    assert md.rstrip().endswith("_Report generated in 60 s._")


def test_headline_verdicts_and_claims_follow_the_numbers(R):
    md = render(R)
    assert row(md, "TD3-CPG arrival time (lower is better)").endswith("| worse |")
    assert "**TD3-CPG is slower and less direct than the paper's**" in md
    a = R["target_seed0"]["TD3-CPG"]["arrival_time_mean_s"]
    assert f"arrival {a:.2f} s vs {paper.TABLE2['TD3-CPG'][2][0]:.2f} s" in md
    fast = copy.deepcopy(R)
    fast["target_seed0"]["TD3-CPG"].update(arrival_time_mean_s=13.5, path_stretch_mean=1.05)
    md2 = render(fast)
    assert row(md2, "TD3-CPG arrival time (lower is better)") == "| TD3-CPG arrival time (lower is better) | 14.76 s | 13.50 s | – | **better** |"
    assert "slower and less direct" not in md2
    # clearance claims: passing wider than the paper removes the "closer" bullet
    wide = copy.deepcopy(R)
    wide["circle"].update(min_clearance_mean_m=0.6, min_com_clearance_mean_m=0.62)
    assert "Obstacles are passed closer" in md and "Obstacles are passed closer" not in render(wide)
    assert row(render(wide), "circle minimum clearance, centre of mass, m").endswith("| 0.620 | – | **better** |")
    assert row(render(wide), "circle minimum clearance, hull, m").endswith("| 0.600 | – | **better** |")
    # the verdict covers the fresh seed too: better on both, mixed, worse on both
    both = copy.deepcopy(fast)
    both["target_seed1"]["TD3-CPG"]["arrival_time_mean_s"] = 14.0
    assert row(render(both), "TD3-CPG arrival time (lower is better)").endswith("| 13.50 s | 14.00 s | **better** |")
    both["target_seed1"]["TD3-CPG"]["arrival_time_mean_s"] = 15.0
    assert row(render(both), "TD3-CPG arrival time (lower is better)").endswith("| 13.50 s | 15.00 s | mixed |")
    both["fresh"] = {"circle": {"success_rate": 0.5}}
    assert row(render(both), "circle success").endswith("| 100.0 % | 50.0 % | mixed |")
    both["circle"]["success_rate"] = 0.9
    assert row(render(both), "circle success").endswith("| 90.0 % | 50.0 % | worse |")
    # the bullet names which reading falls short: here only the centre of mass
    com_only = copy.deepcopy(R)
    com_only["circle"].update(min_clearance_mean_m=0.6, min_com_clearance_mean_m=0.3)
    assert "passed closer than in the paper** (centre of mass):" in render(com_only)
    # "although nothing collides" only when nothing collides
    hit = copy.deepcopy(R)
    hit["circle"]["collisions"] = 3
    assert "although nothing collides" in md and "although nothing collides" not in render(hit)


def test_the_station_and_ranking_bullets(R):
    md = render(R)
    f = R["constant"]["frequency_mean_hz_all"]
    assert f"at a lower beat frequency ({f:.2f} Hz vs {paper.TABLE9['constant'][5][0]:.2f} Hz)" in md
    assert "our gust pulse times (8 s, 18 s)" in md
    cfg = config.default().override("currents.gust.pulse1_time", 6.0)
    assert "our gust pulse times (6 s, 18 s)" in render(R, cfg)
    worse = copy.deepcopy(R)
    worse["constant"]["stay_ratio_mean"] = 0.5
    assert "Station keeping beats" not in render(worse)
    # TD3 (no CPG) reaches every target in the fixture: the ranking is not reproduced; PID below the paper's
    assert "**The paper's ranking of learners is not reproduced**: TD3 (no CPG) also reach" in md
    pid = R["target_seed0"]["PID-CPG"]["success_rate"]
    assert f"does worse than the paper's ({100 * pid:.0f} % vs {paper.TABLE2['PID-CPG'][0]:.0f} %)." in md


def test_the_joint_limit_comes_from_the_config(R):
    """The stale claim (a ±45° direct-drive range) is rendered from fish.yaml's joint_servo.angle_limit."""
    cfg = config.default()
    lim = cfg.num("fish.joint_servo.angle_limit")
    md = render(R, cfg)
    assert lim == 30.0 and "full ±30° joint range" in md and "of the 30° joint limit" in md
    assert "45°" not in md
    md40 = render(R, cfg.override("fish.joint_servo.angle_limit", 40.0))
    assert "full ±40° joint range" in md40 and "of the 40° joint limit" in md40


def test_protocol_geometry_comes_from_the_config(R):
    md = render(R)
    assert "at 35–65 % of the way, within 0.25 m of the straight path" in md
    assert "distance (5.5 m)" in md and "U[−0.3, 0.3] m" in md and "U[−10°, 10°]" in md
    assert "Narrow gap (0.70 m): paper 43/48" in md and "wide gap (0.90 m): paper 45/48" in md
    assert "(path length / 30 s)" in md and "hull ≥ 0.10 m" in md
    cfg = config.default().override("protocols.circle.lateral_offset_range", [-0.4, 0.4])
    assert "within 0.40 m of the straight path" in render(R, cfg)


def test_render_only_rewrites_the_report_from_the_file(tmp_path, R):
    """``robofish report --render-only``: REPORT.md from results.json, nothing run."""
    from types import SimpleNamespace

    from robofish_ros.apps import report
    (tmp_path / "results.json").write_text(json.dumps(R))
    assert report.command(SimpleNamespace(out=str(tmp_path), render_only=True, json=True)) == 0
    assert (tmp_path / "REPORT.md").read_text() == render(R)


# words and labels with digits that are not measured figures
ALLOWED = re.compile(r"Tables? \d|Figs?\. [\d, –]+|95 %|m²|R²|χ²|θ[12]|s[12]\b|§\d|2πft|"
                     r"T[59]0|Pendulum-v1|eq\. \d+|TD3|td3|target_seed\d|r2_theta\d|_p[59]0_|m2ps|"
                     r"sb3|Baselines3|bar [12]|κ = 1|pulse[12]_|r2_|theta2|\.3g|1-minute load|load_1min")


def _literal_texts(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            yield node.lineno, node.value


def test_no_measured_figure_is_typed_into_the_text():
    """Every digit in the renderer's string literals is a label (Table 2, R², 95 %), not a result."""
    sections = Path(report_text.__file__).with_name("report_sections")
    for path in [Path(report_text.__file__), *sorted(sections.glob("*.py"))]:
        assert _typed_figures(ast.parse(path.read_text())) == [], path


def _typed_figures(tree) -> list:
    found = []
    for line, text in _literal_texts(tree):
        if text.startswith(("{", "%")) or re.fullmatch(r"[\d.+\-eEf:,]*", text):
            continue  # format specs
        rest = ALLOWED.sub("", text)
        if re.search(r"\d", rest):
            found.append((line, text))
    docstrings = {n.body[0].value.lineno for n in ast.walk(tree) if isinstance(n, (ast.Module, ast.FunctionDef))
                  and n.body and isinstance(n.body[0], ast.Expr)}
    return [(ln, t) for ln, t in found if ln not in docstrings]


def test_training_speed_states_each_sides_settings_and_budget(R):
    """A bench file where the sides differ (settings.sb3, sb3_minutes_budget): each side's settings
    and each side's own budget in the text; the old one-setting files still read 'Both sides'."""
    old = section(render(R), "Training speed")
    assert "Both sides: " in old
    run = lambda impl, seed, t: {"impl": impl, "seed": seed, "reached": t is not None, "time_to_target_s": t,
                                 "best_score": 1.0 if t else 0.81, "episodes": 100 if t else None, "updates": 1000}
    R["bench"] = {"settings": {"num_fish": 31, "utd": 0.25, "lr": 0.002, "deploy": "target", "eval_every": 40,
                               "eval_seed": 0, "threads": 2,
                               "sb3": {"num_fish": 7, "utd": 0.75, "lr": 0.0003, "deploy": "online"}},
                  "runs": [{"minutes_budget": 3.0, "sb3_minutes_budget": 5.0, "target_success": 0.95, "seeds": [0, 1],
                            "ours": [run("ours", 0, 40.0), run("ours", 1, None)],
                            "sb3": [run("sb3", 0, None), run("sb3", 1, 150.0)]}]}
    text = section(render(R), "Training speed")
    assert "Ours: `robofish train`'s defaults, 31 fish, 0.25 updates per transition, learning rate 0.002, " \
           "one-step returns, the Polyak-averaged (target) actor validated" in text  # a file before --n-step
    assert "the paper's hyperparameters (learning rate 0.0003, one-step returns) and 7 fish, 0.75 updates per " \
           "transition" in text
    R["bench"]["settings"]["n_step"] = 3  # a file since --n-step: ours as recorded
    assert "learning rate 0.002, 3-step returns, the Polyak" in section(render(R), "Training speed")
    assert "the online actor" in text and "evaluated every 40 episodes" in text and "--sb3-minutes 5" in text
    assert row(text, "0").count("40 s") == 1
    ours1 = next(ln for ln in text.splitlines() if ln.startswith("| 1 | ours"))
    sb30 = next(ln for ln in text.splitlines() if ln.startswith("| 0 | sb3"))
    assert "not reached in 3 min (best 81 %)" in ours1 and "not reached in 5 min (best 81 %)" in sb30
    assert "Median over seeds: ours 110 s, Stable-Baselines3 225 s" in text  # (40 + 180) / 2, (300 + 150) / 2


def test_beyond_the_paper_sections_follow_the_numbers(R):
    """Seeds: IQM, CI, every seed and the shipped value; target-hard: ranking and McNemar claims from the data."""
    md = render(R)
    beyond = md[md.index("# Beyond the paper"):]
    assert beyond.index("## Seeds") < beyond.index("## target-hard")
    r = row(md, "TD3-CPG | 5")
    shipped = R["target_seed0"]["TD3-CPG"]["success_rate"]
    assert f"**0.990** [0.960, 1.000] (1.000, 0.980, 1.000, 0.930, 0.990); shipped {shipped:.3f}" in r
    assert "**14.71** [14.50, 15.00]" in r
    hard = section(md, "target-hard")
    # ranking by success: TD3 (no CPG) 88 % > TD3-CPG 81 % > PID-CPG 52 %
    assert "Ranking by success (then arrival): TD3 (no CPG) > TD3-CPG > PID-CPG." in hard
    assert "TD3-CPG differs from PID-CPG at p < 0.05 (McNemar)." in hard
    assert "+29 pts [+21, +37]" in row(hard, "PID-CPG")
    none = copy.deepcopy(R)
    none["paired_hard"]["PID-CPG"]["mcnemar_p"] = 0.2
    assert "McNemar separates none of them from TD3-CPG at p < 0.05." in render(none)
    # results written before these studies: no section, no error
    old = copy.deepcopy(R)
    del old["seeds"], old["target_hard"]
    assert "## Seeds" not in render(old) and "## target-hard" not in render(old)


def test_joint_load_section_follows_the_numbers(R):
    """No joint figures in the results: no section. With them: one row per controller and protocol,
    each figure from the file, the servo's figures and the switch from the config."""
    assert "Joint load" not in render(R)
    R = copy.deepcopy(R)
    name = next(iter(R["target_seed0"]))
    R["target_seed0"][name].update(
        peak_speed_theta1_dps_mean=224.4, peak_speed_theta2_dps_mean=295.2, peak_speed_theta1_dps_max=229.0,
        peak_speed_theta2_dps_max=298.0, rms_speed_theta1_dps_mean=125.0, rms_speed_theta2_dps_mean=155.0,
        peak_torque_theta1_nm_mean=0.572, peak_torque_theta2_nm_mean=0.162, peak_torque_theta1_nm_max=0.585,
        peak_torque_theta2_nm_max=0.166, mean_power_w_mean=0.54, over_envelope_theta1_mean=0.0,
        over_envelope_theta2_mean=0.25, positive_work_j_mean=8.76, work_j_mean=11.14,
        cost_of_transport_jpm_mean=1.416, cost_of_transport_jpm_mean_success=1.384)
    md = render(R)
    text = section(md, "Joint load")
    ln = row(text, name)
    assert ("| target | 224 / 295 | 229 / 298 | 125 / 155 | 0.57 / 0.16 | 0.58 / 0.17 | 0.54 | 8.8 / 11.1 | 1.42 | "
            "1.38 | 0.0 / 25.0 |") in ln
    cfg = config.default()  # the torque-limited servo by default
    assert f"{cfg['fish.joint_actuator.stall_torque']:g} N m stall" in text and "is a hard limit" in text
    assert "`envelope: 2`" in text
    speed = config.default().override("fish.joint_actuator.envelope", 1)
    assert "limits the joint speeds" in section(render(R, speed), "Joint load")
    off = config.default().override("fish.joint_actuator.envelope", 0)
    assert "`envelope` is off" in section(render(R, off), "Joint load")


def _currents_results(R):
    """The fixture plus target-current (two seeds) and the target-hard reach table, built from its own rows."""
    R = copy.deepcopy(R)
    name = "TD3-CPG (trained in currents)"
    wet = copy.deepcopy(R["target_hard"]["TD3-CPG"])
    wet.update(success_rate=0.93, successes=93, timeouts=7, wilson_ci=[0.862, 0.966], arrival_time_mean_s=16.2)
    seed0 = {**copy.deepcopy(R["target_hard"]), name: wet}
    seed1 = copy.deepcopy(seed0)
    seed1[name].update(success_rate=0.97, successes=97, timeouts=3)
    paired = {n: copy.deepcopy(R["paired_hard"]["PID-CPG"]) for n in seed0 if n != "TD3-CPG"}
    still = copy.deepcopy(R["target_seed0"]["TD3-CPG"])
    still.update(success_rate=1.0, wilson_ci=[0.963, 1.0], arrival_time_mean_s=14.37, arrival_time_std_s=1.8)
    far = copy.deepcopy(still)
    far.update(success_rate=0.98, arrival_time_mean_s=16.0)
    R["target_hard"][name] = copy.deepcopy(wet)
    R["target_current"] = {"seeds": {"0": seed0, "1": seed1}, "paired": {"0": paired, "1": paired},
                           "still_water": {"0": still, "1": far}}
    row = lambda i, t, solved: {"episode": i, "group": "front", "distance_m": 7.5, "bearing_deg": 40.0,
                                "current_mps": 0.2, "along_mps": -0.1, "across_mps": 0.17,
                                "straight_time_top_s": t * 0.7 if t is not None else None,
                                "straight_time_nominal_s": t, "turn_s": 2.0,
                                "turn_then_straight_nominal_s": None if t is None else t + 2.0,
                                "makeable_top": True, "makeable_nominal": t is not None and t <= 22.0,
                                "solved_by": solved}
    R["target_hard_reach"] = {"time_limit_s": 22.0, "goal_radius_m": 0.15, "nominal_speed_mps": 0.47,
                              "kappa_max": 1.419, "top_speed_mps": 0.640, "top_beat_hz": 2.08,
                              "unit_gain_speed_mps": 0.466, "unit_gain_beat_hz": 1.46, "turn_lambda": 4.5,
                              "episodes": [row(0, 15.0, ["TD3-CPG"]), row(1, 21.0, []), row(2, 23.5, ["TD3 (no CPG)"]),
                                           row(3, None, [])],
                              "cannot_nominal": [2, 3], "cannot_top": [], "over_limit_with_turn": [1, 2, 3],
                              "solved_though_cannot_nominal": {"TD3-CPG": [], "TD3 (no CPG)": [2]},
                              "faster_than_top": {"TD3-CPG": [], "TD3 (no CPG)": [0, 2]},
                              "faster_than_nominal": {"TD3-CPG": [], "TD3 (no CPG)": [0, 1, 2]},
                              "mean_speed_mps": {"TD3-CPG": 0.41, "TD3 (no CPG)": 0.787}}
    return R


def test_currents_sections_follow_the_numbers(R):
    """target-current: one table per seed with every controller, the bars judged from the numbers (a miss says
    by how much); target-hard's reach: the counts and lists from the rows, an unmakeable swim shown as never."""
    md = render(_currents_results(R))
    cur = section(md, "target-current")
    assert cur.count("| TD3-CPG (trained in currents) |") == 2 and cur.count("| PID-CPG |") == 2
    assert "seed 0: target-current **93.0 %** [86.20, 96.60] (misses the 95 % bar by 2 pts)" in cur
    assert "seed 1: target-current **97.0 %**" in cur and "(meets the 95 % bar)" in cur
    assert "still water (`target`) **100.0 %** [96.30, 100.00] (meets 99 %), arrival 14.37 ± 1.80 s, -2.6 %" in cur
    assert "(misses 99 %), arrival 16.00" in cur and "outside 5 %" in cur
    assert "| 7 |" in row(cur, "TD3-CPG (trained in currents)")  # timeouts
    reach = section(md, "target-hard: what a straight swim")
    assert "**2 of 4 episodes cannot be made at all** in 22 s" in reach and ": episodes 2, 3;" in reach
    assert "0 of 4 episodes cannot be made in 22 s" in reach and "**0.640 m/s**" in reach
    assert "**3 of 4 episodes take longer than 22 s** (1, 2, 3)" in reach
    assert "solved although a straight swim at that speed cannot make them: TD3 (no CPG) 1." in reach
    assert ("arrived sooner than the top-speed bound allows — TD3 (no CPG) on 2 episodes (mean speed over ground "
            "0.787 m/s over its successes); sooner than the 0.47 m/s bound — TD3 (no CPG) 3.") in reach
    assert "never" in row(reach, "3") and "nobody" in row(reach, "3") and "| TD3 (no CPG) |" in row(reach, "2") + " |"
    assert md.index("## target-hard") < md.index("### target-hard: what") < md.index("## target-current")
    # results written before these studies: no section, no error
    plain = render(R)
    assert "## target-current" not in plain and "what a straight swim" not in plain and "see target-current" not in plain
    assert "see target-current" in md


def test_the_ranking_bullet_says_earlier_or_later_from_the_sign(R):
    """TD3-CPG's arrival against DDPG-CPG and PPO-CPG (paired mean difference, TD3-CPG minus the other's
    negated): a controller that arrives before TD3-CPG is 'later', never 'earlier' by a negative time."""
    R = copy.deepcopy(R)
    for name, diff in (("DDPG-CPG", -0.27), ("PPO-CPG", 0.11)):
        R["target_seed0"][name] = copy.deepcopy(R["target_seed0"]["TD3-CPG"])
        R["paired"][name] = copy.deepcopy(R["paired"]["TD3 (no CPG)"])
        R["paired"][name]["metrics"]["arrival_time_s"]["mean_difference"] = diff
    md = render(R)
    assert "TD3-CPG arrives 0.27 s earlier than DDPG-CPG and 0.11 s later than PPO-CPG (Table 4)" in md
    assert "s earlier than PPO-CPG" not in md and "-0." not in md.split("ranking of learners")[1].split("\n")[0]


def _task_bench(task, times, budget_min=8.0):
    """A ``bench train --task`` file: one run per seed, None for a seed that did not reach the bar."""
    ours = [{"seed": s, "reached": t is not None, "time_to_target_s": t, "best_score": 0.97 if t is None else 0.99,
             "episodes": 1500 + 100 * s, "cpu_s": 300.0 + s, "load_1min": [2.0, 2.1 + s]} for s, t in enumerate(times)]
    spent = [budget_min * 60 if t is None else t for t in times]
    return {"task": task, "minutes_budget": budget_min, "bar": 0.99, "seeds": list(range(len(times))),
            "settings": {"num_fish": 32, "utd": 0.125, "lr": 0.001, "n_step": 1, "deploy": "target", "eval_every": 100,
                         "eval_seed": 100, "jobs": 2},
            "ours": ours, "median_s": sorted(spent)[len(spent) // 2], "slowest_s": max(spent),
            "all_reached": all(t is not None for t in times), "machine": "x86_64, 2 CPUs"}


def test_task_training_times_get_their_own_section_beside_the_target_speed(R):
    """bench train --task files: a section per task (seed rows, median, slowest, the 3-minute bar), and the
    target-speed section keeps only the target runs (a task file has no target success rate)."""
    R = copy.deepcopy(R)
    target_rows = len(section(render(R), "Training speed").splitlines())
    R["bench"]["runs"] = R["bench"]["runs"] + [_task_bench("obstacle", [400.0, None, 350.0]),
                                               _task_bench("station", [150.0, 170.0, 120.0])]
    md = render(R)
    assert len(section(md, "Training speed").splitlines()) == target_rows
    obst = section(md, "Training time — obstacle")
    assert "--task obstacle --seeds 0,1,2 --jobs 2 --minutes 8" in obst and "1-step returns" in obst
    assert row(obst, "1") == "| 1 | not reached in 8 min (best 97 %) | 1,600 | 301 s | 2.0 → 3.1 |"
    assert row(obst, "0") == "| 0 | 400 s | 1,500 | 300 s | 2.0 → 2.1 |"
    assert "Median 400 s, slowest 480 s (a seed that did not reach the bar counts as the budget): the issue's bar of " \
           "3 min for every seed is **not met**." in obst
    assert "Median 150 s, slowest 170 s: the issue's bar of 3 min for every seed is **met**." in \
           section(md, "Training time — station")


def test_target_runs_measured_otherwise_are_named_and_kept_out_of_the_comparison_median(R):
    """A target bench file of ours alone, validating in a second process: its seeds are rows of the table and
    a line says how they ran, with their own median; the median against Stable-Baselines3 stays over the
    seeds both sides ran."""
    R = copy.deepcopy(R)
    before = section(render(R), "Training speed")
    median = [ln for ln in before.splitlines() if ln.startswith("Median over seeds")]
    alone = [{"impl": "robofish_ros TD3", "seed": s, "reached": True, "time_to_target_s": t, "best_score": 1.0,
              "episodes": 150, "updates": 2000} for s, t in ((10, 11.0), (11, 9.0), (12, 30.0))]
    R["bench"]["runs"] = R["bench"]["runs"] + [{
        "task": "target", "minutes_budget": 3.0, "target_success": 0.95, "seeds": [10, 11, 12], "ours": alone,
        "ours_median_s": 11.0, "ours_max_s": 30.0, "settings": {"threads": 1, "validation": "background"}}]
    st = section(render(R), "Training speed")
    assert row(st, "12") == "| 12 | robofish_ros TD3 | 30 s | 150 | 2,000 |"
    assert "Seeds 10, 11, 12: ours alone, validating in a second process" in st
    assert "with one torch thread as train_all.sh's lines: median 11 s, slowest 30 s" in st
    assert [ln for ln in st.splitlines() if ln.startswith("Median over seeds")] == median and median


def test_a_task_bench_shows_each_chosen_policy_on_the_report_protocols_against_the_aims(R):
    """A station bench file whose runs judged their chosen policies: a column per protocol, "–" for a seed
    whose figures are absent, and the lowest over the seeds against each aim (one below it: not met)."""
    R = copy.deepcopy(R)
    f = _task_bench("station", [150.0, 170.0])
    f["ours"][0]["protocols"] = {"constant": {"stay_ratio_mean": 0.9912}, "gust": {"stay_ratio_mean": 0.9861}}
    f["ours"][1]["protocols"] = {"constant": {"stay_ratio_mean": 0.9788}}
    f.update(figure="stay_ratio_mean", aims={"constant": 0.97, "gust": 0.99}, protocol_seed=0,
             lowest={"constant": 0.9788, "gust": 0.9861}, all_met_aims=False)
    R["bench"]["runs"] = R["bench"]["runs"] + [f]
    st = section(render(R), "Training time — station")
    assert "| seed | time to the bar | episodes | CPU | constant, stay ratio (protocol seed 0) | gust, stay ratio " \
           "(protocol seed 0) | 1-minute load before → after |" in st
    assert row(st, "0") == "| 0 | 150 s | 1,500 | 300 s | 99.1 % | 98.6 % | 2.0 → 2.1 |"
    assert row(st, "1") == "| 1 | 170 s | 1,600 | 301 s | 97.9 % | – | 2.0 → 3.1 |"
    assert "The lowest over the seeds: constant 97.9 % (aim 97 %), gust 98.6 % (aim 99 %): **not** every aim met." in st
    assert "--stop-aims" not in st
    # a line that stops at its aims too says so, and its times are to the bar and the aims
    f.update(stop_aims="gust=0.99")
    st = section(render(R), "Training time — station")
    assert "until the selection rule's confirmed score reaches 0.99 and, on both validation draws, each stop aim's " \
           "lower 95 % bound reaches its aim (`--stop-aims gust=0.99`); two runs at a time" in st
    assert "| seed | time to the bar and aims | episodes |" in st
    assert "ring probe" not in st  # a file made before the probe: no column
    f["ours"][0]["ring_probe_ms_per_lap_of_4"] = 0.714
    st = section(render(R), "Training time — station")
    assert "| 1-minute load before → after | ring probe before (per lap of 4 hops) |" in st
    assert row(st, "0") == "| 0 | 150 s | 1,500 | 300 s | 99.1 % | 98.6 % | 2.0 → 2.1 | 0.71 ms |"
    assert row(st, "1") == "| 1 | 170 s | 1,600 | 301 s | 97.9 % | – | 2.0 → 3.1 | – |"


def test_the_committed_report_is_what_its_results_file_renders(tmp_path):
    """reports/REPORT.md is exactly what the renderer makes of reports/results.json and the studies beside
    it: a section edited by hand, a renderer changed without re-rendering, or a results file re-measured
    without its report, fails here (``robofish report --out reports --render-only`` renders it again)."""
    import shutil

    from robofish_ros.apps.report import render_file

    reports = Path(__file__).resolve().parents[1] / "reports"
    for f in reports.glob("*.json"):
        shutil.copy(f, tmp_path / f.name)
    assert render_file(tmp_path / "results.json").read_text() == (reports / "REPORT.md").read_text()
