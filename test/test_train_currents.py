"""Training with currents: ``robofish train --train-currents NAME`` gives every drawn
training episode the water of config/currents.yaml's ``train_NAME``; without it the target task trains in
still water. Checked on what the trainer's own environment resets to, not on the sampler alone."""

import math

import numpy as np
import pytest

from robofish_ros.core import config as _config
from robofish_ros.core import layout
from robofish_ros.core import tasks as core_tasks
from robofish_ros.learning.train import TrainArgs, train, validate


def _relative_angle_deg(current, start, target):
    line = math.atan2(target[1] - start[1], target[0] - start[0])
    return (math.degrees(current[layout.CUR_DIR] - line) + 180.0) % 360.0 - 180.0


class _Recorder:
    """Wraps BatchTask.reset_one: the scenario every reset of a drawn (not given) episode started."""

    def __init__(self, monkeypatch):
        self.seen = []
        original = core_tasks.BatchTask.reset_one

        def reset_one(task, i, seed=None, scenario=None):
            original(task, i, seed=seed, scenario=scenario)
            if scenario is None:
                self.seen.append((task.CP[i].copy(), tuple(task.start[i]), tuple(task.target[i])))

        monkeypatch.setattr(core_tasks.BatchTask, "reset_one", reset_one)


class _StubValidator:
    """A validator that scores nothing (the test is about the training episodes), and records how it was made."""

    made = []

    def __init__(self, task, seed, cfg, **kw):
        _StubValidator.made.append(kw)
        self.fields = []

    def __call__(self, policy):
        return {"score": 0.0, "tiebreak": math.inf}


def _train(tmp_path, monkeypatch, **kw):
    rec = _Recorder(monkeypatch)
    _StubValidator.made.clear()
    # 8 fish, 48 episodes: a few hundred transitions, all before --learning-starts (no gradient step needed)
    train(TrainArgs(task="target", out=str(tmp_path / "run"), episodes=48, num_fish=8, eval_every=1000,
                    progress=False, threads=1, **kw), make_validator=_StubValidator)
    return rec.seen


def test_training_episodes_see_the_declared_currents(tmp_path, monkeypatch):
    cfg = _config.default()
    lo, hi = (float(v) for v in cfg["currents.train_cross.speed_range"])
    alo, ahi = (float(v) for v in cfg["currents.train_cross.angle_range"])
    seen = _train(tmp_path, monkeypatch, train_currents="cross")
    assert len(seen) >= 48
    wet = [(cp, s, t) for cp, s, t in seen if cp[layout.CUR_KIND] != layout.CURRENT_NONE]
    share = len(wet) / len(seen)
    p = cfg.num("currents.train_cross.probability")
    assert abs(share - p) < 4 * math.sqrt(p * (1 - p) / len(seen)) + 1e-9, (share, p)
    speeds = np.array([cp[layout.CUR_SPEED] for cp, _, _ in wet])
    angles = np.array([_relative_angle_deg(cp, s, t) for cp, s, t in wet])
    assert all(cp[layout.CUR_KIND] == layout.CURRENT_CONSTANT for cp, _, _ in wet)
    assert speeds.min() >= lo and speeds.max() <= hi and speeds.std() > 0.02  # drawn, not one value
    assert np.all(np.abs(angles) >= alo - 1e-9) and np.all(np.abs(angles) <= ahi + 1e-9)
    assert (angles > 0).any() and (angles < 0).any()  # both sides of the line
    assert len({round(float(v), 9) for v in speeds}) == len(speeds)  # one draw per episode
    # the validation adds target-current, for its confirming second draw too (the selection rule)
    assert _StubValidator.made == [{"currents": True}] * 2


def test_without_the_option_training_is_in_still_water(tmp_path, monkeypatch):
    seen = _train(tmp_path, monkeypatch)
    assert len(seen) >= 48
    assert all(cp[layout.CUR_KIND] == layout.CURRENT_NONE and cp[layout.CUR_SPEED] == 0.0 for cp, _, _ in seen)
    assert _StubValidator.made == [{}] * 2  # the validation draw and its confirming second draw


def test_the_option_leaves_the_task_draw_alone():
    """With or without water, episode i of a seed starts at the same place and swims to the same target:
    the current's numbers are drawn after the task's own."""
    dry, wet = core_tasks.BatchTask("target", 1), core_tasks.BatchTask("target", 1, train_currents="cross")
    for seed in range(20):
        dry.reset_one(0, seed=seed)
        wet.reset_one(0, seed=seed)
        assert np.array_equal(dry.start, wet.start) and np.array_equal(dry.target, wet.target)


def test_bad_training_currents_are_refused_in_one_line():
    with pytest.raises(ValueError, match=r"^--train-currents must be one of cross .*got 'crosss'$"):
        validate(TrainArgs(train_currents="crosss"))
    with pytest.raises(ValueError, match="--train-currents applies to the tasks target, obstacle; --task station"):
        validate(TrainArgs(task="station", train_currents="cross"))
    validate(TrainArgs(train_currents="cross"))
    with pytest.raises(ValueError, match="train_currents 'cross'.*task 'station'"):
        core_tasks.BatchTask("station", 1, train_currents="cross")


def test_the_command_line_takes_the_option(capsys):
    from robofish_ros.apps.train import args_from_cli
    from robofish_ros.cli import build_parser
    a = build_parser().parse_args(["train", "--out", "x", "--train-currents", "cross"])
    assert args_from_cli(a).train_currents == "cross"
    assert args_from_cli(build_parser().parse_args(["train", "--out", "x"])).train_currents is None
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--out", "x", "--train-currents", "gale"])
    assert "--train-currents: invalid choice: 'gale'" in capsys.readouterr().err


def test_the_training_scenario_is_range_checked_in_config(tmp_path):
    import shutil
    cfg_dir = tmp_path / "cfg"
    shutil.copytree(_config.config_dir(), cfg_dir)
    path = cfg_dir / "currents.yaml"
    path.write_text(path.read_text().replace("probability:  {value: 0.75,", "probability:  {value: 1.5,"))
    with pytest.raises(_config.ConfigError, match=r"currents\.yaml: train_cross\.probability = 1\.5: must be in \[0, 1\]"):
        _config.load(cfg_dir)
