"""The results file's schema (evaluation/results_schema.py): the committed results.json and what the
report writes are of its shape; a file of another shape is refused with one line naming the file, the
key and what is wrong, and `robofish report --render-only` says so instead of a traceback."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from robofish_ros.evaluation.results_schema import ResultsError, check

ROOT = Path(__file__).resolve().parents[1]


def _committed() -> dict:
    return json.loads((ROOT / "reports" / "results.json").read_text())


def test_the_committed_results_file_is_of_the_schema():
    check(_committed(), "reports/results.json")
    check(json.loads((ROOT / "test" / "fixtures" / "report_results.json").read_text()), "the fixture of an older version")


def test_what_the_report_writes_is_of_the_schema(tmp_path):
    """collect() checks what it writes; with no policy measured it still writes every required part."""
    from robofish_ros.apps import report

    class Nothing:  # a runner whose policies are all missing
        def __init__(self, cfg, progress, out):
            self.missing = ["every policy"]

        def __call__(self, *a, **k):
            return None

    real = report._Runner
    report._Runner = Nothing
    try:
        report.collect(tmp_path, progress=False, tune_pid=False)
    finally:
        report._Runner = real
    check(json.loads((tmp_path / "results.json").read_text()), "written")


@pytest.mark.parametrize("edit, needle", [
    (lambda R: R.pop("meta"), "/: no key 'meta'"),
    (lambda R: R.__setitem__("surprise", 1), "/: unknown key 'surprise'"),
    (lambda R: R["target_seed0"]["TD3-CPG"].__setitem__("episodes", "100"), "/target_seed0/TD3-CPG/episodes: str"),
    (lambda R: R["meta"].__setitem__("wall_s", [1]), "/meta/wall_s: list"),
    (lambda R: R.__setitem__("circle", 3), "/circle: int"),
])
def test_a_results_file_of_another_shape_is_refused_naming_the_key(edit, needle):
    text = _refusal(edit)
    assert text.startswith("r.json: ") and needle in text, text


def _refusal(edit) -> str:
    """check()'s refusal of the committed results file after ``edit``."""
    R = _committed()
    edit(R)
    with pytest.raises(ResultsError) as e:
        check(R, "r.json")
    return str(e.value)


@pytest.mark.parametrize("edit, text", [
    (lambda R: R["target_seed0"]["TD3-CPG"].pop("success_rate"),
     "r.json: /target_seed0/TD3-CPG: no key 'success_rate' (a Summary has success_rate)"),
    (lambda R: R["meta"].pop("seeds"), "r.json: /meta: no key 'seeds' (a Meta has cpu_count, seeds, wall_s)"),
    (lambda R: R["target_seed0"]["TD3-CPG"].__setitem__("protocol", 5),
     "r.json: /target_seed0/TD3-CPG/protocol: int '5', expected str"),
    (lambda R: R.__setitem__("methods", "m" * 50), f"r.json: /methods: str '{'m' * 40}', expected list"),
    (lambda R: R["meta"].__setitem__("wall_s", "slow"), "r.json: /meta/wall_s: str 'slow', expected float or int"),
    (lambda R: R["fresh"].__setitem__("gust", []), "r.json: /fresh/gust: list, expected an object"),
])
def test_each_refusal_is_one_line_naming_the_key_and_what_it_should_be(edit, text):
    assert _refusal(edit) == text


def test_an_unknown_key_is_refused_listing_the_keys_of_its_part():
    # (the parts inside may hold more than the renderer reads; the file's top may not)
    text = _refusal(lambda R: R.__setitem__("surprise", 1))
    assert text.startswith("r.json: /: unknown key 'surprise' (a Results has bench, circle, circle_detail, constant, ")
    assert text.endswith(", tuned_pid, verdicts)") and "\n" not in text
    with pytest.raises(ResultsError) as e:
        check([_committed()])
    assert str(e.value) == "results: list, expected an object"


def test_the_kinds_of_a_hint():
    """What a declared type lets through: an optional part is its kinds or null, and inside it is still
    checked; a dict of parts checks each value; a dict of numbers checks none."""
    import typing

    from robofish_ros.evaluation.results_schema import Gains, _kinds

    assert _kinds(typing.Optional[Gains]) == ((dict, type(None)), Gains)
    assert _kinds(typing.Optional[int]) == ((int, type(None)), None)
    assert _kinds(dict[str, Gains]) == ((dict,), (Gains,))
    assert _kinds(dict[str, float]) == ((dict,), None)
    assert _kinds(list) == ((list,), None) and _kinds(list[int]) == ((list,), None)
    assert _kinds(str) == ((str,), None) and _kinds(float) == ((int, float), None)
    assert _kinds(typing.Any) == ((object,), None)


def test_a_figure_that_could_not_be_measured_is_null():
    R = _committed()
    R["target_seed0"]["TD3-CPG"]["arrival_time_mean_s"] = None  # NaN in memory, null in the file
    check(R, "r.json")


def test_render_only_refuses_a_damaged_results_file_in_one_line(tmp_path):
    R = _committed()
    del R["target_seed1"]
    (tmp_path / "results.json").write_text(json.dumps(R))
    r = subprocess.run([sys.executable, "-m", "robofish_ros.cli", "report", "--render-only", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert f"{tmp_path / 'results.json'}: /: no key 'target_seed1'" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "REPORT.md").exists()
    (tmp_path / "results.json").write_text("{ not json")
    r = subprocess.run([sys.executable, "-m", "robofish_ros.cli", "report", "--render-only", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "not a JSON file" in r.stderr and "Traceback" not in r.stderr


def test_the_training_speed_section_keeps_a_files_settings_and_fills_in_todays(tmp_path):
    """bench_section: the settings the first bench_train file was measured with; today's recipe for a file
    saved before files held them, or for none (imported only then: render-only needs no torch)."""
    from robofish_ros.apps.report import bench_section
    from robofish_ros.learning.config import TrainArgs

    empty = bench_section(tmp_path)
    assert empty["runs"] == [] and empty["settings"]["num_fish"] == TrainArgs().num_fish
    (tmp_path / "bench_train.json").write_text(json.dumps({"settings": {"num_fish": 7}}))
    assert bench_section(tmp_path)["settings"] == {"num_fish": 7}
    (tmp_path / "bench_train.json").write_text(json.dumps({"ours": []}))
    got = bench_section(tmp_path)
    assert got["runs"] == [{"ours": []}] and got["settings"]["num_fish"] == TrainArgs().num_fish
    assert got["settings"]["changed"] == {}
