"""Validation in a second process (learning/background.py, learning/train.py: _Validation): it changes
when a checkpoint's score is known, never which checkpoints are scored, how they are judged or which
one is kept -- so a run selects the same policy, to the byte, with it and without it; a checkpoint
that stops the run drops the ones queued after it; a validation process that dies leaves the run to
validate in its own process, with the same choices."""

import csv
import json
import multiprocessing
import os
import time

import pytest

from robofish_ros.evaluation.validation import Validator
from robofish_ros.learning.train import CONFIRM_SEED_OFFSET, TrainArgs, _Validation, train

pytestmark = pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="background validation needs a second core")

#: the first draw's score of the n-th checkpoint it scores (call count: a run whose validations all run in
#: one process, the child, scores them in order); the second draw always confirms
SCRIPT = (0.30, 0.50, 0.97, 0.20, 0.98, 0.99, 0.99, 0.99)
SCRIPT_SEED, DYING_SEED = 7, 8


def _in_child() -> bool:
    return multiprocessing.parent_process() is not None


def _wait_for_marker():
    """In the validation process, at the stopping (third) checkpoint: hold its score until the test's
    trainer has queued a later checkpoint (it writes the marker then), so there is one to drop."""
    marker = os.environ.get("ROBOFISH_TEST_MARKER")
    end = time.monotonic() + 60.0
    while marker and _in_child() and not os.path.exists(marker) and time.monotonic() < end:
        time.sleep(0.02)


class Scripted:
    """A validator (a module-level class, so the validation process can be handed it). Draw SCRIPT_SEED:
    SCRIPT by call (the third waits for :func:`_wait_for_marker`). Draw DYING_SEED: a score made from
    the checkpoint's weights, and in the validation process it dies at its second call."""

    fields = ["calls"]

    def __init__(self, task, seed, cfg):
        self.seed, self.calls = seed, 0

    def __call__(self, policy) -> dict:
        self.calls += 1
        if self.seed == SCRIPT_SEED:
            if self.calls == 3:
                _wait_for_marker()
            return {"score": SCRIPT[self.calls - 1], "tiebreak": 1.0, "calls": self.calls}
        if self.seed == SCRIPT_SEED + CONFIRM_SEED_OFFSET:
            return {"score": 0.99, "tiebreak": 1.0, "calls": self.calls}
        if self.seed == DYING_SEED and _in_child() and self.calls == 2:
            os._exit(3)
        score = float(abs(policy.layers[-1][0]).sum() * 1e3 % 1.0)  # a function of the weights alone
        return {"score": score, "tiebreak": 1.0, "calls": 0}


def _run(tmp_path, name, background, make_validator=Scripted, **kw):
    out = tmp_path / name
    kw = {**dict(task="target", algo="td3", episodes=40, num_fish=4, learning_starts=300, eval_every=4,
                 eval_seed=SCRIPT_SEED, stop_score=0.95), **kw}
    r = train(TrainArgs(out=str(out), progress=False, force=True, threads=1, background_validation=background, **kw),
              make_validator=make_validator)
    with open(out / "eval.csv") as f:
        rows = [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]
    return r, rows, out


def _same_policy(a, b):
    assert (a / "policy.safetensors").read_bytes() == (b / "policy.safetensors").read_bytes()
    va, vb = (json.loads((d / "policy.safetensors.json").read_text())["validation"] for d in (a, b))
    assert {k: v for k, v in va.items() if k != "wall_s"} == {k: v for k, v in vb.items() if k != "wall_s"}


def test_a_run_stops_at_the_same_checkpoint_and_keeps_the_same_policy_as_without_it(tmp_path, monkeypatch):
    marker = tmp_path / "later-checkpoint-queued"
    monkeypatch.setenv("ROBOFISH_TEST_MARKER", str(marker))
    submit = _Validation.submit

    def submit_and_tell(self, r):
        submit(self, r)
        if len(self.pending) >= 2 and self.pending[0][1].episodes == 12:  # queued behind the stopping one
            marker.touch()
    monkeypatch.setattr(_Validation, "submit", submit_and_tell)
    fg, fg_rows, fg_out = _run(tmp_path, "fg", False)
    bg, bg_rows, bg_out = _run(tmp_path, "bg", True)
    assert marker.exists()
    assert fg["validation"] == "in the training process" and bg["validation"] == "in a second process"
    # the third checkpoint (0.97, confirmed 0.99) stops both; nothing after it is recorded
    assert fg["stop_reason"] == bg["stop_reason"] == "confirmed validation score 0.970 >= 0.95"
    assert len(fg_rows) == 3 and bg_rows == fg_rows
    _same_policy(fg_out, bg_out)
    # the background run trained on while the third was scored: a later checkpoint was taken (the
    # marker) and dropped, not recorded (its 0.20, then a 0.98, would have been)
    assert bg["episodes"] >= 16 > fg["episodes"] == int(fg_rows[-1]["episodes"]) == 12


def test_a_dead_validation_process_leaves_the_run_validating_in_its_own_with_the_same_choices(tmp_path):
    kw = dict(eval_seed=DYING_SEED, stop_score=None, episodes=16, confirm=False)
    fg, fg_rows, fg_out = _run(tmp_path, "fg", False, **kw)
    bg, bg_rows, bg_out = _run(tmp_path, "bg", True, **kw)
    assert len(fg_rows) == 4 and bg_rows == fg_rows
    _same_policy(fg_out, bg_out)
    assert bg["validation"].startswith("in a second process, then in the training process (the validation process died")


def test_the_real_validator_is_run_in_the_background_and_agrees(tmp_path):
    """The validator `robofish train` passes (evaluation's, with the configuration) goes to the child as is."""
    kw = dict(eval_seed=100, stop_score=None, episodes=8, eval_every=4)
    fg, fg_rows, fg_out = _run(tmp_path, "fg", False, make_validator=Validator, **kw)
    bg, bg_rows, bg_out = _run(tmp_path, "bg", True, make_validator=Validator, **kw)
    assert bg["validation"] == "in a second process" and len(bg_rows) == 2 and bg_rows == fg_rows
    _same_policy(fg_out, bg_out)


def test_a_validator_made_in_a_function_stays_in_the_training_process(tmp_path):
    def make(task, seed, cfg):  # a closure cannot be handed to another process
        return Scripted(task, seed, cfg)
    r, rows, _ = _run(tmp_path, "closure", True, make_validator=make)
    assert r["validation"] == "in the training process" and len(rows) == 3


def test_ctrl_c_with_a_validation_process_exits_130_and_leaves_no_process_behind(tmp_path):
    """Ctrl-C reaches the whole process group (the trainer and its validation process): the trainer
    stops after its step, writes its checkpoint and exits 130; the validation process is gone with it."""
    import signal
    import subprocess
    import sys
    from pathlib import Path

    import psutil
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "robofish_ros.cli", "train", "--out", str(out), "--episodes", "100000",
                          "--num-fish", "4", "--learning-starts", "100", "--eval-every", "4", "--no-progress", "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # a shell's background job ignores it
                         cwd=Path(__file__).resolve().parents[1])
    try:
        deadline = time.time() + 180
        while not ((out / "eval.csv").is_file() and len((out / "eval.csv").read_text().splitlines()) >= 3):
            assert time.time() < deadline and p.poll() is None, "no validation recorded"
            time.sleep(0.2)
        children = psutil.Process(p.pid).children(recursive=True)
        assert children, "no validation process"
        os.killpg(p.pid, signal.SIGINT)  # as a terminal's Ctrl-C
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130 and "Traceback" not in stderr, stderr
    r = json.loads(stdout.strip().splitlines()[-1])
    assert r["interrupted"] == "SIGINT" and Path(r["checkpoint"]).is_file() and r["validation"] == "in a second process"
    gone, alive = psutil.wait_procs(children, timeout=10)
    assert not alive, f"left running: {alive}"
