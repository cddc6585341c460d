"""The report's PID-failure breakdown (apps/report.py: pid_failures, evaluation/report_text.py)."""

import math

from robofish_ros.apps.report import pid_failures, target_bearing_deg
from robofish_ros.evaluation.report_sections.paper_tables import pid_failures as text


def _episode(bearing_deg, success, group="front"):
    b = math.radians(bearing_deg)
    return {"group": group, "start_x": 1.0, "start_y": 2.0, "start_psi_deg": 90.0,
            "target_x": 1.0 + 5 * math.cos(b + math.pi / 2), "target_y": 2.0 + 5 * math.sin(b + math.pi / 2),
            "success": success, "collision": False, "timeout": not success, "path_stretch": 1.2 if success else 2.8,
            "distance_mean_m": 3.5 if success else 2.1, "mean_abs_lambda": 1.0 if success else 2.0,
            "initial_distance_m": 5.0, "end_time_s": 15.0 if success else 30.0,
            "arrival_time_s": 15.0 if success else math.nan}


def test_bearing_is_from_the_start_heading_and_symmetric():
    assert abs(target_bearing_deg(_episode(0.0, True))) < 1e-9
    assert abs(target_bearing_deg(_episode(-70.0, True)) - 70.0) < 1e-9
    assert abs(target_bearing_deg(_episode(170.0, True)) - 170.0) < 1e-9


def test_the_breakdown_counts_each_miss_where_it_happened_and_the_text_says_it():
    es = [_episode(10.0, True), _episode(20.0, True), _episode(75.0, False), _episode(-80.0, True),
          _episode(140.0, False, "deep_rear_left")]
    f = pid_failures(es)
    assert (f["episodes"], f["failures"], f["kinds"]["timeout"]) == (5, 2, 2)
    assert [b["failures"] for b in f["by_bearing"]] == [0, 0, 1, 0, 1, 0]
    assert [b["episodes"] for b in f["by_bearing"]] == [2, 0, 2, 0, 1, 0]
    assert f["by_group"] == {"deep_rear_left": {"episodes": 1, "failures": 1}, "front": {"episodes": 4, "failures": 1}}
    assert round(f["min_failed_bearing_deg"]) == 75 and f["failed"]["path_stretch"] == 2.8
    md = "\n".join(text({"pid_failures": f}))
    assert "reaches 60 % (paper 89 %)" in md and "misses 2 of 5 targets (two timeouts)" in md
    assert "60–90°: 1 of 2" in md and "no miss below 75°" in md and "Every failure is a timeout" in md
