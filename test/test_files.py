"""Atomic writes, strict JSON values and run folders (robofish_ros/files/), one behaviour at a time
(written from the mutation survivors of files/atomic.py and files/rundir.py).

The folder-lock tests across processes are in test_reliability.py; these need no torch and no
conftest fixture (scripts/mutation.sh runs them with --noconftest).
"""

import json
import math
import os
import stat

import numpy as np
import pytest

from robofish_ros.files import rundir
from robofish_ros.files.atomic import atomic_write, json_default, json_safe


# ------------------------------------------------------------------------------------------ atomic.py
def test_atomic_write_makes_the_folders_and_gives_the_usual_permissions(tmp_path):
    target = tmp_path / "a" / "b" / "out.bin"
    old = os.umask(0o027)
    try:
        assert atomic_write(str(target), lambda f: f.write(b"data")) == target
    finally:
        os.umask(old)
    assert target.read_bytes() == b"data"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640  # 0o666 less the umask, not mkstemp's 0600
    assert sorted(p.name for p in target.parent.iterdir()) == ["out.bin"]
    assert os.umask(old) == old  # the umask is left as it was
    os.umask(old)


def test_a_written_file_gets_the_permissions_the_umask_allows(tmp_path):
    old = os.umask(0o002)
    try:
        atomic_write(tmp_path / "f", lambda f: f.write(b"x"))
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "f").stat().st_mode) == 0o664  # never executable


def test_the_temp_file_is_one_a_run_folder_knows_as_its_own(tmp_path):
    """A write killed half-way leaves NAME.xxxx.tmp; --force must recognise it as robofish's."""
    seen = []

    def write(f):
        seen.extend(p.name for p in tmp_path.iterdir())
        f.write(b"x")
    atomic_write(tmp_path / "summary.json", write)
    (tmp,) = seen
    assert tmp.startswith("summary.json.") and tmp.endswith(".tmp") and len(tmp) > len("summary.json..tmp")
    assert rundir._ours(tmp, ["evaluate"]) and not rundir._ours(tmp, ["tune-pid"])


@pytest.mark.parametrize("error", [ValueError("disk full"), KeyboardInterrupt()])
def test_a_failed_write_leaves_the_old_file_and_no_temp_file(tmp_path, error):
    target = tmp_path / "out.json"
    target.write_bytes(b"old")

    def write(f):
        f.write(b"half")
        raise error
    with pytest.raises(type(error)):
        atomic_write(target, write)
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_json_safe_gives_strict_json():
    value = {"a": math.nan, "b": [math.inf, -math.inf, 1.5, (np.float32(2.5), np.int64(3))],
             "c": np.array([1.0, 2.0]).sum(), "d": {"e": np.bool_(True), "f": "text", "g": None, "h": 7}}
    safe = json_safe(value)
    assert safe == {"a": None, "b": [None, None, 1.5, [2.5, 3]], "c": 3.0, "d": {"e": True, "f": "text", "g": None, "h": 7}}
    assert type(safe["b"][3][1]) is int and type(safe["b"][3][0]) is float and type(safe["d"]["e"]) is bool
    json.dumps(safe, allow_nan=False)
    assert json_safe(np.float64(math.nan)) is None


def test_json_default_turns_numpy_into_python_and_names_what_it_cannot():
    assert json.dumps({"i": np.int32(4), "f": np.float32(0.5), "a": np.arange(3)}, default=json_default) == \
        '{"i": 4, "f": 0.5, "a": [0, 1, 2]}'
    assert type(json_default(np.int64(4))) is int and type(json_default(np.float16(1))) is float
    assert json.dumps(np.float64(math.nan), default=json_default) == "NaN"  # kept: Python's json reads it back
    with pytest.raises(TypeError) as e:
        json_default({1})
    assert str(e.value) == "not JSON serialisable: set"


# ------------------------------------------------------------------------------------------ rundir.py
@pytest.mark.parametrize("name, kinds, ours", [
    ("train.csv", ["train"], True), ("train.csv", ["evaluate"], False), ("seed-3", ["train"], True),
    ("policy.safetensors", ["train"], True), ("policy.safetensors.json", ["train"], True),
    ("checkpoint.pt", ["train"], True), ("policy.safetensors", ["evaluate"], False),
    # a training run before manifests (torch policies), a PID tuning, a sweep: --force must know each
    ("checkpoint.pt.json", ["train"], True), ("policy.pt", ["train"], True), ("policy.pt.json", ["train"], True),
    ("last.pt", ["train"], True), ("tune_pid.csv", ["tune-pid"], True), ("tune_pid.png", ["tune-pid"], True),
    ("sweep.csv", ["sweep"], True), ("sweep.json", ["sweep"], True),
    ("checkpoint.pt.replay-2.npz", ["train"], True), ("checkpoint.pt.replay.npz", ["train"], True),
    ("run-td3-s0", ["sweep"], True), ("run-td3-s0", ["train"], False), ("tb", ["train"], True),
    ("summary.json.ab12.tmp", ["evaluate"], True), ("summary.jsonx.tmp", ["evaluate"], False),
    ("notes.tmp", ["evaluate"], False), ("episodes.csv", ["train", "evaluate"], True), ("seed-3x", ["evaluate"], False),
])
def test_which_names_are_robofish_s(name, kinds, ours):
    assert rundir._ours(name, kinds) is ours


def test_a_manifest_counts_only_when_it_names_a_known_kind(tmp_path):
    assert rundir.read_manifest(tmp_path) is None
    for text in ("not json", "[1]", '{"kind": "bake"}', '{"status": "running"}'):
        (tmp_path / rundir.MANIFEST).write_text(text)
        assert rundir.read_manifest(tmp_path) is None, text
    (tmp_path / rundir.MANIFEST).write_text('{"kind": "evaluate", "status": "finished"}')
    assert rundir.read_manifest(tmp_path) == {"kind": "evaluate", "status": "finished"}


def _legacy(tmp_path, files):
    d = tmp_path / "old"
    d.mkdir()
    for name, text in files.items():
        (d / name).write_text(text)
    return rundir.inspect(d)["kind"]


@pytest.mark.parametrize("files, kind", [
    ({"checkpoint.pt.json": '{"train_state": {}}'}, "train"),
    ({"checkpoint.pt.json": '{"algo": "td3"}'}, None),
    ({"checkpoint.pt.json": "broken", "tune_pid.csv": "x"}, "tune-pid"),
    ({"summary.json": '{"protocol": "t", "wilson_ci": [0, 1], "success_rate": 1}'}, "evaluate"),
    ({"summary.json": '{"protocol": "t", "success_rate": 1}'}, None),
    ({"summary.json": '{"task": "target", "algo": "td3", "stop_reason": "episodes"}'}, "train"),
    ({"summary.json": '[1, 2]'}, None),
    ({"summary.json": "{broken"}, None),
    ({"notes.txt": "x"}, None),
])
def test_folders_from_before_manifests_are_recognised_by_their_files(tmp_path, files, kind):
    assert _legacy(tmp_path, files) == kind


def test_inspect_sorts_ours_from_foreign_and_skips_the_lock_and_manifest(tmp_path):
    assert rundir.inspect(tmp_path / "none") == {"exists": False, "kind": None, "manifest": None, "ours": [],
                                                 "foreign": []}
    d = tmp_path / "ev"
    d.mkdir()
    for name in ("episodes.csv", "summary.json", "zz.txt", "aa.txt", rundir.LOCK):
        (d / name).write_text("x")
    (d / rundir.MANIFEST).write_text('{"kind": "evaluate"}')
    info = rundir.inspect(d)
    assert info == {"exists": True, "kind": "evaluate", "manifest": {"kind": "evaluate"},
                    "ours": ["episodes.csv", "summary.json"], "foreign": ["aa.txt", "zz.txt"]}
    (d / rundir.MANIFEST).unlink()
    assert rundir.inspect(d)["ours"] == [] and len(rundir.inspect(d)["foreign"]) == 4  # no kind: nothing is ours
    with pytest.raises(rundir.RunDirError) as e:
        rundir.inspect(d / "zz.txt")
    assert str(e.value) == f"{d / 'zz.txt'} is a file, not a folder; give --out a folder (new or empty)"


def test_describe_and_list():
    assert rundir._describe({"kind": "train", "manifest": None}) == "a training run"
    assert rundir._describe({"kind": None, "manifest": None}) == "robofish output"
    assert rundir._describe({"kind": "tune-pid", "manifest": {}}) == "a PID tuning"
    m = {"command": "robofish train --out x", "started": "2026-01-01T00:00:00", "status": "finished"}
    assert rundir._describe({"kind": "sweep", "manifest": m}) == \
        "a sweep (robofish train --out x; started 2026-01-01T00:00:00; finished)"
    assert rundir._describe({"kind": "evaluate", "manifest": {"status": "failed"}}) == "an evaluation (failed)"
    assert rundir._list(["a", "b", "c", "d"]) == "a, b, c, d"
    assert rundir._list(["a", "b", "c", "d", "e", "f"]) == "a, b, c, d and 2 more"
    assert rundir._list(["a", "b", "c"], n=2) == "a, b and 1 more"


def _manifest(d):
    return json.loads((d / rundir.MANIFEST).read_text())


def test_the_manifest_records_the_run_and_its_end(tmp_path):
    d = tmp_path / "run"
    rd = rundir.claim(d, "evaluate")
    m = _manifest(d)
    assert m["kind"] == "evaluate" and m["status"] == "running" and m["pid"] == os.getpid() and "ended" not in m
    assert m["command"] == rundir.command_line() and m["started"]
    assert rd.produced() == [] and rd.created and rd.kind == "evaluate"
    (d / "episodes.csv").write_text("x")
    (d / "mine.txt").write_text("x")
    assert rd.produced() == ["episodes.csv"]
    rd.write_manifest("running", note=1)
    assert _manifest(d)["started"] == m["started"] and _manifest(d)["note"] == 1  # started stays as it was
    rd.release("interrupted")
    m = _manifest(d)
    assert m["status"] == "interrupted" and m["ended"] and not (d / rundir.LOCK).exists()
    rd.release("finished")  # a second release does nothing
    assert _manifest(d)["status"] == "interrupted"


@pytest.mark.parametrize("error, status", [(None, "finished"), (KeyboardInterrupt, "interrupted"),
                                           (RuntimeError, "failed")])
def test_the_context_manager_records_how_the_run_ended(tmp_path, error, status):
    d = tmp_path / "run"
    try:
        with rundir.claim(d, "evaluate") as rd:
            (d / "summary.json").write_text("{}")
            if error:
                raise error
    except BaseException as e:
        assert error is not None and isinstance(e, error)
    assert _manifest(d)["status"] == status and rd.status == status


def test_a_status_set_during_the_run_is_kept_at_the_end(tmp_path):
    d = tmp_path / "run"
    with rundir.claim(d, "evaluate") as rd:
        (d / "summary.json").write_text("{}")
        rd.write_manifest("stopped early")
    assert _manifest(d)["status"] == "stopped early"


def test_release_without_status_keeps_the_manifest(tmp_path):
    d = tmp_path / "run"
    rd = rundir.claim(d, "evaluate")
    (d / "summary.json").write_text("{}")
    rd.release()
    assert _manifest(d)["status"] == "running" and not (d / rundir.LOCK).exists()


def test_a_folder_left_empty_is_removed_only_if_the_run_made_it(tmp_path):
    d = tmp_path / "new" / "run"
    rundir.claim(d, "train").release("finished")
    assert not d.exists() and (tmp_path / "new").is_dir()
    d.mkdir()
    rundir.claim(d, "train").release("finished")
    assert d.is_dir() and list(d.iterdir()) == []  # no manifest, no lock left behind


def _message(call, *args, **kwargs) -> str:
    with pytest.raises((rundir.RunDirError, ValueError)) as e:
        call(*args, **kwargs)
    return str(e.value)


def test_claim_refusals_name_the_folder_and_the_option(tmp_path):
    assert _message(rundir.claim, tmp_path / "x", "bake") == "unknown run kind 'bake'"
    assert not (tmp_path / "x").exists()
    with pytest.raises(rundir.RunDirError, match=f"--resume and --force contradict each other: --resume continues the "
                                                 f"run in {tmp_path / 'x'}"):
        rundir.claim(tmp_path / "x", "train", force=True, resume=True)
    assert _message(rundir.claim, tmp_path / "x", "train", resume=True) == \
        f"--resume: {tmp_path / 'x'} does not exist; nothing to resume (start a run with --out {tmp_path / 'x'})"
    (tmp_path / "plain").mkdir()
    with pytest.raises(rundir.RunDirError, match="holds no training run; nothing to resume"):
        rundir.claim(tmp_path / "plain", "train", resume=True)
    (tmp_path / "file").write_text("x")
    with pytest.raises(rundir.RunDirError, match=f"^--dir {tmp_path / 'file' / 'sub'}: a parent of it is a file"):
        rundir.claim(tmp_path / "file" / "sub", "evaluate", option="--dir")
    (tmp_path / "plain" / "notes.txt").write_text("x")
    assert _message(rundir.claim, tmp_path / "plain", "evaluate", option="--dir") == (
        f"{tmp_path / 'plain'} holds 1 file(s) robofish did not write (notes.txt); choose a new or empty --dir, or "
        "pass --force to write beside them (they are kept)")
    assert sorted(p.name for p in (tmp_path / "plain").iterdir()) == ["notes.txt"]  # nothing left by the refusal


def test_a_second_training_run_is_offered_resume_others_are_not(tmp_path):
    d = tmp_path / "run"
    with rundir.claim(d, "train"):
        (d / "train.csv").write_text("x")
    with pytest.raises(rundir.RunDirError) as e:
        rundir.claim(d, "train")
    assert "already holds a training run (" in str(e.value) and "; continue it with --resume, or choose another --out" \
        in str(e.value) and "train.csv" in str(e.value)
    with pytest.raises(rundir.RunDirError) as e:
        rundir.claim(d, "evaluate")
    assert "--resume" not in str(e.value) and "choose another --out, or replace it with --force" in str(e.value)


def test_resume_keeps_the_run_and_records_when_it_resumed(tmp_path):
    d = tmp_path / "run"
    with rundir.claim(d, "train"):
        (d / "train.csv").write_text("x")
    (d / "notes.txt").write_text("mine")
    started = _manifest(d)["started"]
    with rundir.claim(d, "train", resume=True) as rd:
        m = _manifest(d)
        assert m["status"] == "running" and m["resumed"] and m["started"] == started and rd.notes == []
    assert (d / "train.csv").read_text() == "x" and (d / "notes.txt").read_text() == "mine"
    ev = tmp_path / "ev"
    with rundir.claim(ev, "evaluate"):
        (ev / "summary.json").write_text("{}")
    with pytest.raises(rundir.RunDirError, match=f"--resume: {ev} holds an evaluation \\("):
        rundir.claim(ev, "train", resume=True)


def test_force_removes_robofish_s_files_and_folders_and_keeps_the_rest(tmp_path):
    d = tmp_path / "run"
    with rundir.claim(d, "train"):
        (d / "seed-0").mkdir()
        (d / "seed-0" / "policy.safetensors").write_text("x")
        (d / "train.csv").write_text("x")
    (d / "keep").mkdir()
    (d / "keep" / "a").write_text("x")
    (d / "notes.txt").write_text("x")
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "precious").write_text("x")
    (d / "tb").symlink_to(outside, target_is_directory=True)  # a link named like ours: the link goes, not its target
    rd = rundir.claim(d, "evaluate", force=True)
    assert sorted(p.name for p in d.iterdir() if not p.name.startswith(".")) == ["keep", "notes.txt"]
    assert (outside / "precious").is_file()
    assert rd.notes[0].startswith("--force: removed 3 file(s) of a training run (") and rd.notes[0].endswith(
        "seed-0, tb, train.csv")
    assert rd.notes[1] == "kept 2 file(s) robofish did not write: keep, notes.txt"
    assert _manifest(d)["kind"] == "evaluate" and "ended" not in _manifest(d)  # the old run's manifest is replaced
    rd.release()


def test_a_held_folder_names_its_holder(tmp_path):
    d = tmp_path / "run"
    old = os.umask(0o022)
    try:
        rd = rundir.claim(d, "evaluate")
    finally:
        os.umask(old)
    assert stat.S_IMODE((d / rundir.LOCK).stat().st_mode) == 0o644
    assert (d / rundir.LOCK).read_text() == f"pid {os.getpid()} on {os.uname().nodename}: {rundir.command_line()}\n"
    with pytest.raises(rundir.RunDirError) as e:
        rundir.claim(d, "evaluate", force=True)
    assert str(e.value) == (f"{d} is in use by another robofish command (pid {os.getpid()} on {os.uname().nodename}: "
                            f"{rundir.command_line()}); wait for it to finish, or choose another --out")
    rd.release()
    assert not (d / rundir.LOCK).exists()
    rundir.claim(d, "evaluate").release()  # free again


def test_a_refusal_under_the_lock_leaves_a_new_folder_as_it_was(tmp_path, monkeypatch):
    d = tmp_path / "new"
    real = rundir.inspect
    calls = []

    def inspect(path):  # the second look (under the lock) sees a foreign file appear
        calls.append(path)
        if len(calls) == 2:
            (d / "appeared.txt").write_text("x")
        return real(path)
    monkeypatch.setattr(rundir, "inspect", inspect)
    with pytest.raises(rundir.RunDirError, match="appeared.txt"):
        rundir.claim(d, "evaluate")
    assert sorted(p.name for p in d.iterdir()) == ["appeared.txt"]  # no lock, no manifest left


def test_a_holder_that_has_not_written_its_name_yet_is_not_named(tmp_path):
    """Between a holder's flock and its write the lock file is empty: the refusal then names no one."""
    import fcntl

    d = tmp_path / "run"
    d.mkdir()
    fd = os.open(d / rundir.LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(rundir.RunDirError) as e:
            rundir.claim(d, "evaluate")
        assert str(e.value) == f"{d} is in use by another robofish command; wait for it to finish, or choose another --out"
    finally:
        os.close(fd)


def test_the_command_line_is_the_program_name_and_its_arguments(monkeypatch):
    monkeypatch.setattr(rundir.sys, "argv", ["/opt/venv/bin/robofish", "train", "--out", "runs/a b"])
    assert rundir.command_line() == "robofish train --out runs/a b"


def test_a_garbled_lock_file_still_gives_the_refusal(tmp_path):
    import fcntl

    d = tmp_path / "run"
    d.mkdir()
    fd = os.open(d / rundir.LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        os.write(fd, b"pid \xff\xfe 7")
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert _message(rundir.claim, d, "evaluate").startswith(f"{d} is in use by another robofish command (pid \ufffd\ufffd 7)")
    finally:
        os.close(fd)


def test_a_run_gone_under_the_lock_is_not_resumed(tmp_path, monkeypatch):
    """--resume decides again under the lock: a training run removed in between is not resumed."""
    d = tmp_path / "run"
    with rundir.claim(d, "train"):
        (d / "train.csv").write_text("x")
    real = rundir.inspect
    calls = []

    def inspect(path):
        calls.append(path)
        if len(calls) == 2:
            (d / "train.csv").unlink()
            (d / rundir.MANIFEST).unlink()
        return real(path)
    monkeypatch.setattr(rundir, "inspect", inspect)
    assert _message(rundir.claim, d, "train", resume=True) == f"--resume: {d} holds no training run"
