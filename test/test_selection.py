"""The selection rule (learning/train.py: Selection): a checkpoint that passes the validation draw once
by luck is neither selected as the best policy nor stops the run; one that passes both draws is."""

import csv
import json

import pytest

from robofish_ros.learning.train import CONFIRM_SEED_OFFSET, Selection, TrainArgs, train


class _Draw:
    """A stand-in validator: the score it gives depends only on its seed (the draw), so a 'lucky' draw
    can be told from a fair one; it counts its calls."""

    fields: list[str] = []

    def __init__(self, scores_by_seed: dict, seed: int):
        self.score, self.calls = scores_by_seed[seed], 0

    def __call__(self, policy) -> dict:
        self.calls += 1
        return {"score": self.score, "tiebreak": 10.0}


def test_a_lucky_first_draw_is_judged_on_the_second():
    second = _Draw({1: 0.40}, 1)
    judged = Selection(second)(object(), {"score": 1.0, "tiebreak": 9.0}, (-float("inf"), float("inf")))
    assert judged == {"score": 0.40, "tiebreak": 9.5, "confirm_score": 0.40, "confirmed": True, "lower": {}}
    # below the best confirmed score the second draw is skipped: it could only lower the score
    judged = Selection(second)(object(), {"score": 0.3, "tiebreak": 9.0}, (0.40, 9.5))
    assert judged["confirmed"] is False and judged["confirm_score"] is None and second.calls == 1
    # without confirmation (--no-confirm) the first draw decides, as the earlier rule did
    assert Selection(None)(object(), {"score": 1.0, "tiebreak": 9.0}, (0.5, 1.0))["score"] == 1.0


def _run(tmp_path, scores, **kw):
    draws = {}

    def make_validator(task, seed, cfg):
        draws[seed] = _Draw(scores, seed)
        return draws[seed]
    out = tmp_path / "run"
    args = TrainArgs(task="target", algo="td3", out=str(out), episodes=8, num_fish=4, learning_starts=10**6,
                     eval_every=4, eval_seed=7, stop_score=0.95, progress=False, force=True, **kw)
    r = train(args, make_validator=make_validator)
    with open(out / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    return r, rows, draws, out


def test_the_trainer_rejects_a_checkpoint_that_passes_once_by_luck(tmp_path):
    """Validation draw 1.00, second draw 0.40: the run does not stop at its stop score, the best
    score it reports is 0.40, and the policy's sidecar says both draws."""
    r, rows, draws, out = _run(tmp_path, {7: 1.0, 7 + CONFIRM_SEED_OFFSET: 0.40})
    assert r["stop_reason"] == "episodes" and r["episodes"] >= 8  # not "validation score 1.000 >= 0.95"
    assert r["best_validation_score"] == pytest.approx(0.40) and "0.95" not in r["first_time_to_score_s"]
    assert r["first_time_to_stop_s"] == {}  # never met: the lucky draw alone does not time the rule
    assert [float(x["score"]) for x in rows] == [1.0] * len(rows) and float(rows[0]["confirm_score"]) == 0.40
    side = json.loads((out / "policy.safetensors.json").read_text())["validation"]
    assert (side["score"], side["confirm_score"], side["selected_score"]) == (1.0, 0.40, 0.40)
    assert side["confirm_seed"] == 7 + CONFIRM_SEED_OFFSET


def test_the_trainer_stops_when_both_draws_pass(tmp_path):
    r, rows, draws, _ = _run(tmp_path, {7: 0.97, 7 + CONFIRM_SEED_OFFSET: 0.96})
    assert r["stop_reason"].startswith("confirmed validation score 0.960 >= 0.95") and len(rows) == 1
    assert r["first_time_to_score_s"]["0.95"] == float(rows[0]["wall_s"])
    # a score bar alone is a stop rule too: its first time is recorded under its words
    assert r["first_time_to_stop_s"] == {"score 0.95": float(rows[0]["wall_s"])}
    # the rule off: the first draw alone decides (and no second validator is made)
    r, rows, draws, _ = _run(tmp_path, {7: 1.0, 7 + CONFIRM_SEED_OFFSET: 0.40}, confirm=False)
    assert r["stop_reason"].startswith("validation score 1.000") and set(draws) == {7}


class _BoundedDraw(_Draw):
    """A draw that also states a lower confidence bound for its one protocol ``a`` (as station's validator does)."""

    fields = ["a_lower"]
    lower_keys = {"a": "a_lower"}

    def __init__(self, bounds_by_seed: dict, seed: int):
        super().__init__({s: 1.0 for s in bounds_by_seed}, seed)
        self.bound = bounds_by_seed[seed]

    def __call__(self, policy) -> dict:
        return {**super().__call__(policy), "a_lower": self.bound}


def _run_with_aims(tmp_path, bounds, aims="a=0.98"):
    def make_validator(task, seed, cfg):
        return _BoundedDraw(bounds, seed)
    out = tmp_path / "run"
    args = TrainArgs(task="target", algo="td3", out=str(out), episodes=8, num_fish=4, learning_starts=10**6,
                     eval_every=4, eval_seed=7, stop_aims=aims, progress=False, force=True)
    r = train(args, make_validator=make_validator)
    with open(out / "eval.csv") as f:
        return r, list(csv.DictReader(f))


def test_the_trainer_stops_at_its_aims_only_when_both_draws_bounds_reach_them(tmp_path):
    """Both draws score 1.00; the second draw's bound 0.97 is below the aim 0.98: no stop. At 0.985 it stops, and
    the summary times the first validation that met the aims."""
    r, rows = _run_with_aims(tmp_path, {7: 0.99, 7 + CONFIRM_SEED_OFFSET: 0.97})
    assert r["stop_reason"] == "episodes" and r["first_time_to_stop_s"] == {}
    assert [float(x["a_lower"]) for x in rows] == [0.99] * len(rows)  # eval.csv: the first draw's bound
    assert float(rows[0]["selected_a_lower"]) == 0.97  # and the lower of both draws', what the rule judged
    r, rows = _run_with_aims(tmp_path, {7: 0.99, 7 + CONFIRM_SEED_OFFSET: 0.985})
    assert r["stop_reason"] == "lower 95 % bounds on both draws a 0.985 >= 0.98" and len(rows) == 1
    assert r["first_time_to_stop_s"] == {"a 0.98": float(rows[0]["wall_s"])}
    side = json.loads((tmp_path / "run" / "policy.safetensors.json").read_text())["validation"]
    assert side["selected_lower"] == {"a": 0.985} and side["a_lower"] == 0.99
    with pytest.raises(ValueError, match=r"^--stop-aims 'b=0.9': 'b=0.9' is not an aim; want PROTOCOL=AIM"):
        _run_with_aims(tmp_path / "refused", {7: 0.99, 7 + CONFIRM_SEED_OFFSET: 0.985}, aims="b=0.9")
    assert not (tmp_path / "refused").exists()  # refused before the run folder is made


def test_with_aims_only_a_checkpoint_that_becomes_the_best_stops_the_run():
    """A checkpoint that meets the aims but does not beat the best so far (whose bounds did not meet them) leaves
    the run going: it would otherwise stop with a policy file that never met them."""
    from robofish_ros.learning.train import _StopRule

    stop = _StopRule(None, {"a": 0.98})
    judged = {"score": 0.99, "confirmed": True, "confirm_score": 0.99, "lower": {"a": 0.985}}
    assert stop.reason({**judged, "kept": False}) is None
    assert stop.reason({**judged, "kept": True}) == "lower 95 % bounds on both draws a 0.985 >= 0.98"
    assert _StopRule(0.95).reason({**judged, "kept": False}) is not None  # the score alone as before


def test_a_resumed_eval_csv_keeps_its_own_columns_and_an_empty_one_gets_a_header(tmp_path):
    from robofish_ros.learning.train import _CSV

    old = tmp_path / "eval.csv"
    old.write_text("wall_s,score\n1.0,0.5\n")  # saved before a column existed
    log = _CSV(old, ["wall_s", "score", "a_lower"], append=True)
    log.row({"wall_s": 2.0, "score": 0.6, "a_lower": 0.55})
    log.close()
    assert old.read_text() == "wall_s,score\n1.0,0.5\n2.0,0.6\n"
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    log = _CSV(empty, ["wall_s", "score"], append=True)
    log.row({"wall_s": 2.0, "score": 0.6})
    log.close()
    assert empty.read_text() == "wall_s,score\n2.0,0.6\n"


def test_a_resumed_run_keeps_its_aims_and_the_first_time_it_met_them(tmp_path):
    """--resume without --stop-aims goes on with the saved aims; a run that goes on past its stop keeps the time it
    first met them (a later checkpoint that meets them again does not move it)."""
    from robofish_ros.learning.train import resume_args

    bounds = {7: 0.99, 7 + CONFIRM_SEED_OFFSET: 0.985}
    r, _ = _run_with_aims(tmp_path, bounds)
    first = r["first_time_to_stop_s"]["a 0.98"]
    out = tmp_path / "run"
    given = ("out", "resume", "episodes", "stop_score")
    resumed, _, _ = resume_args(TrainArgs(out=str(out), resume=True, episodes=16, stop_score=None, given=given), out)
    assert resumed.stop_aims == "a=0.98"

    class Improving(_BoundedDraw):  # each checkpoint a little closer than the last: each is kept, and meets the aims
        def __call__(self, policy):
            return {**super().__call__(policy), "tiebreak": 10.0 - self.calls}

    def make_validator(task, seed, cfg):
        return Improving(bounds, seed)
    r2 = train(resumed, make_validator=make_validator)
    assert r2["episodes"] > r["episodes"] and r2["stop_reason"].startswith("lower 95 % bounds")
    assert r2["first_time_to_stop_s"] == {"a 0.98": first}


def test_an_unconfirmed_checkpoint_has_no_selected_bound_in_eval_csv(tmp_path):
    """Below the best so far the second draw is skipped: the row states the first draw's bound, no judged one."""
    class Falling(_BoundedDraw):
        def __call__(self, policy):
            return {**super().__call__(policy), "score": 1.0 - 0.1 * self.calls}

    def make_validator(task, seed, cfg):
        return Falling({7: 0.99, 7 + CONFIRM_SEED_OFFSET: 0.97}, seed)
    out = tmp_path / "run"
    train(TrainArgs(task="target", algo="td3", out=str(out), episodes=8, num_fish=4, learning_starts=10**6,
                    eval_every=4, eval_seed=7, stop_aims="a=0.98", progress=False, force=True), make_validator=make_validator)
    with open(out / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    assert [x["selected_a_lower"] for x in rows] == ["0.97", ""] and [x["a_lower"] for x in rows] == ["0.99", "0.99"]
