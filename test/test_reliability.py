"""Nothing a user runs may lose data, hang, or accept nonsense.

Run folders are owned by one run (lock, refusals, --force clears only robofish's files);
interrupted commands exit non-zero, keep what they finished and name only files that exist;
--resume refuses conflicting flags and says what it resumes; every printed and written JSON
object is strict; every flag and config key is range-checked before any work, with one message;
unclear messages got clear; evaluate's default policy follows the protocol's task.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from robofish_ros import cli
from robofish_ros.apps.train import TrainArgs, train
from robofish_ros.files import rundir
from robofish_ros.core import config, config_schema

ROOT = Path(__file__).resolve().parents[1]
SMALL = dict(num_fish=4, learning_starts=100, eval_every=4, progress=False)


def strict(text):
    """json.loads that refuses NaN / Infinity (Python's json accepts them by default)."""
    def bad(c):
        raise ValueError(f"non-strict JSON constant {c}")
    return json.loads(text, parse_constant=bad)


def last_json(out: str):
    return strict(out.strip().splitlines()[-1])


def main_code(*args):
    """cli.main's exit status, argparse's SystemExit included."""
    try:
        return cli.main([str(a) for a in args])
    except SystemExit as e:
        return e.code


def run_cli(capsys, *args):
    code = main_code(*args)
    out, err = capsys.readouterr()
    return code, out, err


def json_files(folder: Path):
    return [p for p in folder.rglob("*.json")]


# ------------------------------------------------------------------------------------------ run folders
def test_a_folder_is_locked_while_a_run_holds_it(tmp_path):
    d = tmp_path / "run"
    rd = rundir.claim(d, "train")
    assert (d / rundir.LOCK).is_file() and json.loads((d / rundir.MANIFEST).read_text())["status"] == "running"
    with pytest.raises(rundir.RunDirError, match="in use by another robofish command"):
        rundir.claim(d, "train")
    with pytest.raises(rundir.RunDirError, match="in use"):
        rundir.claim(d, "evaluate", force=True)  # --force never breaks a live lock
    # another process is refused too, and told who holds the folder
    code = ("import sys; from robofish_ros.files import rundir\n"
            "try:\n    rundir.claim(sys.argv[1], 'train')\nexcept rundir.RunDirError as e:\n    print(e); sys.exit(3)")
    r = subprocess.run([sys.executable, "-c", code, str(d)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 3 and f"pid {os.getpid()}" in r.stdout
    (d / "train.csv").write_text("x\n")
    rd.release("finished")
    assert not (d / rundir.LOCK).exists() and json.loads((d / rundir.MANIFEST).read_text())["status"] == "finished"


def test_a_killed_holder_leaves_no_stale_lock(tmp_path):
    d = tmp_path / "run"
    code = ("import sys, time; from robofish_ros.files import rundir\n"
            "rd = rundir.claim(sys.argv[1], 'evaluate'); open(sys.argv[1] + '/episodes.csv', 'w').write('x');"
            "print('held', flush=True); time.sleep(60)")
    p = subprocess.Popen([sys.executable, "-c", code, str(d)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    with pytest.raises(rundir.RunDirError, match="in use"):
        rundir.claim(d, "evaluate", force=True)
    p.kill()
    p.wait(timeout=30)
    rd = rundir.claim(d, "evaluate", force=True)  # the kernel dropped the flock with the process
    assert "removed 1 file(s) of an evaluation" in rd.notes[0]
    rd.release()


def test_another_run_an_evaluation_or_foreign_files_are_refused(tmp_path):
    ev = tmp_path / "ev"
    ev.mkdir()
    (ev / "summary.json").write_text(json.dumps({"protocol": "target", "wilson_ci": [0, 1], "success_rate": 1}))
    (ev / "episodes.csv").write_text("episode\n0\n")
    with pytest.raises(rundir.RunDirError, match=r"already holds an evaluation.*--force"):
        rundir.claim(ev, "train")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("my notes")
    with pytest.raises(rundir.RunDirError, match=r"1 file\(s\) robofish did not write \(notes.txt\)"):
        rundir.claim(mine, "evaluate")
    with pytest.raises(rundir.RunDirError, match="is a file, not a folder"):
        rundir.claim(mine / "notes.txt", "train")
    with pytest.raises(rundir.RunDirError, match="contradict"):
        rundir.claim(ev, "train", force=True, resume=True)
    with pytest.raises(rundir.RunDirError, match="nothing to resume"):
        rundir.claim(ev, "train", resume=True)


def test_force_clears_only_what_robofish_wrote_replay_buffer_included(tmp_path):
    d = tmp_path / "run"
    d.mkdir()
    side = {"algo": "td3", "obs_dim": 12, "act_dim": 1, "train_state": {"episodes": 5}, "replay": True}
    (d / "checkpoint.pt.json").write_text(json.dumps(side))  # a run from before manifests
    for f in ("checkpoint.pt", "checkpoint.pt.replay.npz", "train.csv", "policy.safetensors", "summary.json",
              "last.safetensors.abc123.tmp"):
        (d / f).write_bytes(b"x")
    (d / "tb").mkdir()
    (d / "tb" / "events").write_bytes(b"x")
    (d / "notes.txt").write_text("keep me")
    (d / "data").mkdir()
    (d / "data" / "raw.bin").write_bytes(b"keep")
    with pytest.raises(rundir.RunDirError, match="already holds a training run"):
        rundir.claim(d, "train")
    rd = rundir.claim(d, "train", force=True)
    assert sorted(p.name for p in d.iterdir() if not p.name.startswith(".")) == ["data", "notes.txt"]
    assert (d / "data" / "raw.bin").read_bytes() == b"keep"
    assert any("kept 2 file(s) robofish did not write" in n for n in rd.notes)
    rd.release()


def test_an_unused_new_folder_is_removed_again(tmp_path):
    d = tmp_path / "a" / "b"
    rundir.claim(d, "evaluate").release("interrupted")
    assert not d.exists()
    d.mkdir(parents=True)
    rundir.claim(d, "evaluate").release("failed")  # an existing empty folder is left as it was found
    assert d.is_dir() and not list(d.iterdir())


def test_train_into_an_evaluation_folder_keeps_its_summary(tmp_path, capsys):
    ev = tmp_path / "ev"
    code, out, _ = run_cli(capsys, "evaluate", "--episodes", "2", "--out", ev, "--no-progress", "--json")
    assert code == 0 and (ev / "summary.json").is_file()
    before = (ev / "summary.json").read_text()
    code, out, err = run_cli(capsys, "train", "--out", ev, "--episodes", "4", "--no-progress", "--json")
    assert code == 2 and "already holds an evaluation" in err and "error" in last_json(out)
    assert (ev / "summary.json").read_text() == before
    code, out, err = run_cli(capsys, "evaluate", "--episodes", "2", "--out", ev, "--no-progress")
    assert code == 2 and "already holds an evaluation" in err  # a second evaluation does not replace it silently


# --------------------------------------------------------------------------------------- resume
@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("small") / "run"
    r = train(TrainArgs(out=str(out), episodes=4, **SMALL))
    return out, r


def test_resume_refuses_conflicting_flags_and_says_what_it_resumes(small_run, tmp_path, capsys):
    out, first = small_run
    with pytest.raises(ValueError, match=r"--seed 3 \(the run has 0\); --num-fish 2 \(the run has 4\)"):
        train(TrainArgs(out=str(out), resume=True, seed=3, num_fish=2, episodes=8, progress=False,
                        given=("seed", "num_fish", "episodes")))
    with pytest.raises(ValueError, match=r"--episodes 3 leaves nothing to do; pass --episodes N with N > 4"):
        train(TrainArgs(out=str(out), resume=True, episodes=3, progress=False, given=("episodes",)))
    with pytest.raises(ValueError, match=r"is complete \(4 episodes done, it asked for 4"):
        train(TrainArgs(out=str(out), resume=True, progress=False, given=()))
    with pytest.raises(ValueError, match="--resume and --force contradict"):
        train(TrainArgs(out=str(out), resume=True, force=True, progress=False, given=()))
    missing = tmp_path / "nothing"
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        train(TrainArgs(out=str(missing), resume=True, progress=False, given=()))
    assert not missing.exists()  # no empty folder left behind
    capsys.readouterr()
    # the saved settings apply (num_fish 4, learning_starts 100 ...), only --episodes given
    r = train(TrainArgs(out=str(out), resume=True, episodes=8, progress=False, given=("episodes",)))
    said = capsys.readouterr().out
    assert f"resuming {out}: td3 on target, seed 0, 4 fish; 4 of 8 episodes done" in said
    assert r["episodes"] >= 8 and r["updates"] > first["updates"] and r["interrupted"] is None
    side = json.loads((out / "checkpoint.pt.json").read_text())
    assert side["train_state"]["resumes"] == 1 and side["train_args"]["num_fish"] == 4


def test_resume_from_the_command_line_compares_only_given_flags(small_run, capsys):
    out, _ = small_run
    code, _, err = run_cli(capsys, "train", "--out", out, "--resume", "--seed", "0", "--utd", "2", "--no-progress")
    assert code == 2 and "--utd 2.0 (the run has 0.125)" in err and "--seed" not in err.split("settings:")[1]


def test_a_run_without_updates_says_so(tmp_path, capsys):
    r = train(TrainArgs(out=str(tmp_path / "r"), episodes=4, num_fish=4, eval_every=4, progress=False))
    said = capsys.readouterr().out
    assert "this run will make no gradient updates" in said  # said before the work
    assert r["updates"] == 0 and any("no gradient updates" in n for n in r["notes"])


# ---------------------------------------------------------------------------------- interruptions
def test_sigterm_before_the_first_validation(tmp_path):
    """Exit 143, JSON summary names only files that exist (no policy yet), a live run's folder is locked."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "robofish_ros.cli", "train", "--out", str(out), "--episodes", "100000",
           "--num-fish", "4", "--learning-starts", "100", "--eval-every", "100000", "--no-progress", "--json"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    deadline = time.time() + 180
    while not (out / "train.csv").is_file():
        assert time.time() < deadline and p.poll() is None, p.stderr.read() if p.poll() is not None else "no progress"
        time.sleep(0.3)
    with pytest.raises(rundir.RunDirError, match="in use by another robofish command"):
        train(TrainArgs(out=str(out), episodes=4, force=True, **SMALL))
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 143, stderr
    assert "Traceback" not in stderr
    r = last_json(stdout)
    assert r["interrupted"] == "SIGTERM" and "error" in r and r["policy"] is None
    assert r["best_validation_score"] is None  # not -Infinity
    for key in ("last", "checkpoint"):
        assert Path(r[key]).is_file()
    assert "policy " not in stdout.replace("policy.safetensors", "")  # no policy path is printed
    assert "no validation ran yet" in stdout
    assert json.loads((out / rundir.MANIFEST).read_text())["status"] == "interrupted"
    for f in json_files(out):
        strict(f.read_text())


def test_ctrl_c_in_evaluate_during_the_plot_keeps_the_files(tmp_path, capsys, monkeypatch):
    from robofish_ros.evaluation import figures

    def interrupted(res, path, title):
        Path(path).write_bytes(b"half a png")
        raise KeyboardInterrupt
    monkeypatch.setattr(figures, "target_trajectories", interrupted)
    out, png = tmp_path / "ev", tmp_path / "fig.png"
    code, stdout, stderr = run_cli(capsys, "evaluate", "--episodes", "3", "--out", out, "--plot", png,
                                   "--no-progress", "--json")
    assert code == 130 and "Traceback" not in stderr
    r = last_json(stdout)
    assert r["interrupted"] == "SIGINT" and "while drawing" in r["error"]
    assert (out / "episodes.csv").is_file() and strict((out / "summary.json").read_text())["episodes"] == 3
    assert not png.exists() and not list(tmp_path.glob(".fig*"))  # no half-written figure
    assert json.loads((out / rundir.MANIFEST).read_text())["status"] == "interrupted"


def test_ctrl_c_in_evaluate_during_the_episodes_writes_nothing(tmp_path, capsys, monkeypatch):
    from robofish_ros.evaluation import runner

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(runner, "run", interrupted)
    out = tmp_path / "ev"
    code, stdout, stderr = run_cli(capsys, "evaluate", "--episodes", "3", "--out", out, "--no-progress", "--json")
    assert code == 130 and "Traceback" not in stderr
    assert "nothing written" in last_json(stdout)["error"] and not out.exists()


def test_ctrl_c_swallowed_by_a_c_callback_still_interrupts(tmp_path, capsys, monkeypatch):
    """CPython drops an exception raised in a ctypes callback (numba's compiler has them): the CI run
    that found this saw "Exception ignored ... KeyboardInterrupt" and exit 0. The command line re-sends it."""
    import ctypes

    from robofish_ros.evaluation import runner

    def swallowed():
        raise KeyboardInterrupt
    callback = ctypes.CFUNCTYPE(ctypes.c_int)(swallowed)

    def run(*a, **k):
        callback()  # the interrupt lands in C and is dropped there
        deadline = time.time() + 5
        while time.time() < deadline:  # the episodes go on: only a re-sent signal stops them
            pass
        raise AssertionError("the swallowed Ctrl-C was never delivered again")
    monkeypatch.setattr(runner, "run", run)
    out, hook = tmp_path / "ev", sys.unraisablehook
    code, stdout, stderr = run_cli(capsys, "evaluate", "--episodes", "3", "--out", out, "--no-progress", "--json")
    assert code == 130 and "Traceback" not in stderr and "Exception ignored" not in stderr
    assert last_json(stdout)["interrupted"] == "SIGINT" and not out.exists()
    assert sys.unraisablehook is hook  # the command line put the hook back


def test_a_re_sent_interrupt_waits_until_the_main_thread_has_left_the_hook():
    """The re-sent signal must not land while the main thread is still in the hook: CPython drops an
    exception raised there as well. CI run 39 lost its Ctrl-C so (exit 1 after the 5 s above) on a
    loaded host, where the main thread spent more than the old fixed 10 ms in the hook. Here a stand-in
    hook lingers 0.3 s after it starts the re-sender; the interrupt must arrive after it returns."""
    import threading

    from robofish_ros import cli

    done = []

    def lingering_hook():
        threading.Thread(target=cli._redeliver, daemon=True,
                         args=(signal.SIGINT, threading.get_ident(), lingering_hook.__code__)).start()
        end = time.monotonic() + 0.3
        while time.monotonic() < end:  # a signal handled here raises here
            pass
        done.append(time.monotonic())

    with pytest.raises(KeyboardInterrupt):
        try:
            lingering_hook()
        except KeyboardInterrupt:
            raise AssertionError("the interrupt landed inside the hook") from None
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            pass
        raise AssertionError("the interrupt never came")
    assert done


def test_the_hook_re_sends_the_signal_it_swallowed_from_a_thread_watching_itself(monkeypatch):
    """The hook hands _redeliver the signal of the exception (SIGTERM for Terminated), this thread's id and its
    own code: the frame the re-sender waits for this thread to leave. (_redeliver is a recorder here: nothing
    is interrupted.)"""
    import threading
    import types

    from robofish_ros import cli
    from robofish_ros.apps.output import Terminated

    got = []

    def record(*args):
        got.append(args)
    monkeypatch.setattr(cli, "_redeliver", record)
    for exc, sig in ((KeyboardInterrupt(), signal.SIGINT), (Terminated(), signal.SIGTERM)):
        cli._rearm_swallowed_interrupt(types.SimpleNamespace(exc_value=exc))
        for t in threading.enumerate():
            if t.name == "redeliver-interrupt":
                t.join(5)
        assert got.pop() == (sig, threading.get_ident(), cli._rearm_swallowed_interrupt.__code__)


def test_ctrl_c_in_a_real_evaluate_exits_130_without_a_traceback(tmp_path):
    """Ctrl-C while the episodes run. The whole evaluation takes about a second once the run folder is
    claimed: a test descheduled that long sends its SIGINT after the work is done. Such a try measured
    nothing and is repeated; one of three must land while the episodes run.

    Exit 130, or death by SIGINT itself, which a shell reports as the same 130 (128 + 2): run 40 saw the
    second once after the command had handled the interrupt (its JSON said so, nothing was written, no
    traceback); the second delivery was not found."""
    for attempt in range(3):
        out = tmp_path / f"ev{attempt}"
        p = subprocess.Popen([sys.executable, "-m", "robofish_ros.cli", "evaluate", "--out", str(out),
                              "--no-progress", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             cwd=ROOT)
        deadline = time.time() + 120
        while not (out / rundir.LOCK).exists():  # claimed: the policy is loaded, the episodes start
            assert time.time() < deadline and p.poll() is None
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=120)
        finished = (out / "summary.json").exists() and "interrupted" not in stdout
        if p.returncode in (0, -signal.SIGINT) and finished:
            continue  # too late: the evaluation had finished
        assert p.returncode in (130, -signal.SIGINT) and "Traceback" not in stderr, stderr
        assert last_json(stdout)["interrupted"] == "SIGINT"
        return
    pytest.fail("three evaluations finished before their SIGINT landed")


# ------------------------------------------------------------------------------------- strict JSON
def test_every_json_output_is_strict(tmp_path, capsys):
    code, out, _ = run_cli(capsys, "swim", "--duration", "1", "--json")  # too short: no tail beat, no lag
    r = last_json(out)
    assert code == 0 and r["phase_lag_deg"] is None and r["tail_beat_hz"] is None and "note" in r
    code, out, _ = run_cli(capsys, "bench", "sim", "--envs", "8", "--seconds", "0.2", "--json")
    assert code == 0 and last_json(out)["fish_steps_per_s"] > 0
    code, out, _ = run_cli(capsys, "tune-pid", "--kp", "0", "--ki", "0", "--kd", "0", "--episodes", "2",
                           "--out", tmp_path / "tp", "--no-progress", "--json")
    assert code == 0 and last_json(out)["best"]["arrival_time_mean_s"] is None  # no success: null, not NaN
    code, out, _ = run_cli(capsys, "evaluate", "--protocol", "target", "--policy", "pid", "--episodes", "2",
                           "--out", tmp_path / "ev", "--no-progress", "--json")
    assert code == 0 and last_json(out)["min_clearance_mean_m"] is None  # no obstacles: null, not NaN
    for f in json_files(tmp_path):
        strict(f.read_text())


def test_training_files_are_strict_json(small_run):
    out, r = small_run
    for f in json_files(out):
        strict(f.read_text())
    side = strict((out / "policy.safetensors.json").read_text())
    assert "validation" in side  # its tiebreak (no arrival yet: inf) is null, not Infinity


@pytest.mark.parametrize("args,needle", [
    (("swim", "--bias", "100"), "--bias 100 is outside [-6, 6]"),
    (("swim", "--duration", "-1"), "--duration must be in [0.1, 600] s"),  # an argparse error, as JSON too
    (("evaluate", "--policy", "td3-target", "--episodes", "1"), "did you mean builtin:td3-target?"),
    (("convert-policy", "nothere.pt"), "not found"),
])
def test_errors_under_json_are_one_object(capsys, args, needle):
    code = main_code(*args, "--json")
    out, err = capsys.readouterr()
    assert code == 2 and needle in err
    obj = last_json(out)
    assert needle in obj["error"] and obj["exit_code"] == 2


# --------------------------------------------------------------------------- flags and config ranges
@pytest.mark.parametrize("args,needle", [
    (("swim", "--freq-gain", "5"), "--freq-gain 5 is outside [0.581, 1.419]"),
    (("swim", "--bias", "-6.5"), "--bias -6.5 is outside [-6, 6]"),
    (("train", "--out", "x", "--num-fish", "5000"), "--num-fish must be in [1, 4096]"),
    (("train", "--out", "x", "--seed", "-1"), "--seed must be in [0, 2147483647]"),
    (("train", "--out", "x", "--utd", "100"), "--utd must be in (0, 64]"),
    (("train", "--out", "x", "--episodes", "0"), "--episodes must be in [1, 10000000]"),
    (("train", "--out", "x", "--stop-score", "1.5"), "--stop-score must be in [0, 1]"),
    (("train", "--out", "x", "--lr", "0"), "--lr must be in (0, 1]"),
    (("train", "--out", "x", "--algo", "ppo", "--lr", "0.001"), "--lr sets TD3/DDPG's learning rate; PPO's is"),
    (("train", "--out", "x", "--deploy", "best"), "argument --deploy: invalid choice: 'best'"),
    (("train", "--out", "x", "--n-step", "0"), "--n-step must be in [1, 64]"),
    (("train", "--out", "x", "--algo", "ppo", "--n-step", "3"), "--n-step sets TD3/DDPG's return horizon; PPO uses GAE"),
    (("bench", "train", "--n-step", "65"), "--n-step must be in [1, 64]"),
    (("bench", "train", "--lr", "2"), "--lr must be in (0, 1]"),
    (("bench", "train", "--sb3-minutes", "0"), "--sb3-minutes must be in (0, 10080]"),
    (("evaluate", "--episodes", "101"), "--episodes 101: protocol target has 100 episodes"),
    (("evaluate", "--plot", "fig.txt"), "--plot fig.txt: the file name must end in .png or .pdf or .svg"),
    (("tune-pid", "--kp", "1000"), "--kp values must be in [0, 100]"),
    (("tune-pid", "--episodes", "500"), "--episodes 500: the target distribution has 100 episodes"),
    (("bench", "sim", "--seconds", "0"), "--seconds must be in (0, 600] s"),
    (("bench", "train", "--target", "0"), "--target must be in (0, 1]"),
    (("bench", "pendulum", "--save", "out.txt"), "--save out.txt: the file name must end in .json"),
])
def test_flags_out_of_range_are_refused_with_the_range(capsys, tmp_path, monkeypatch, args, needle):
    monkeypatch.chdir(tmp_path)
    code = main_code(*args)
    _, err = capsys.readouterr()
    assert code == 2 and needle in err, err
    assert not list(tmp_path.iterdir())  # refused before any work: nothing made


def test_swim_allowed_ranges_come_from_the_config():
    from robofish_ros.apps.swim import allowed_ranges
    cfg = config.default()
    r = allowed_ranges(cfg)
    assert r["bias"] == (6.0, "tasks.modulation.lambda_max_station")
    assert r["freq_gain"] == (0.581, 1.419)
    r2 = allowed_ranges(cfg.override("tasks.modulation.k_f", 0.2).override("tasks.modulation.lambda_max_target", 8.0))
    assert r2["bias"][0] == 8.0 and r2["freq_gain"] == (0.847, 1.153)


def _copy_config(tmp_path, edit=None):
    d = tmp_path / "cfg"
    d.mkdir()
    for f in (ROOT / "config").glob("*.yaml"):
        (d / f.name).write_text(f.read_text())
    if edit:
        edit(d)
    return d


def test_robofish_config_must_exist(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("ROBOFISH_CONFIG", str(tmp_path / "missing"))
    monkeypatch.setattr(config, "_DEFAULT", None)  # not the cached default of this test session
    with pytest.raises(config.ConfigError, match="ROBOFISH_CONFIG=.*missing: no such folder"):
        config.config_dir()
    code, _, err = run_cli(capsys, "swim", "--duration", "1")
    assert code == 2 and "no such folder" in err
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "fish.yaml").write_text((ROOT / "config" / "fish.yaml").read_text())
    monkeypatch.setenv("ROBOFISH_CONFIG", str(partial))
    with pytest.raises(config.ConfigError, match="lacks cpg.yaml"):
        config.config_dir()
    monkeypatch.setenv("ROBOFISH_CONFIG", str(_copy_config(tmp_path)))
    assert config.config_dir() == tmp_path / "cfg"


def test_a_negative_episode_count_in_protocols_yaml_is_refused(tmp_path):
    def edit(d):
        y = yaml.safe_load((d / "protocols.yaml").read_text())
        y["circle"]["episodes"]["value"] = -5
        y["target"]["sectors"]["front"]["value"] = [-90.0, 90.0, -5]
        (d / "protocols.yaml").write_text(yaml.safe_dump(y))
    d = _copy_config(tmp_path, edit)
    with pytest.raises(config.ConfigError) as e:
        config.load(d)
    msg = str(e.value)
    assert f"{d / 'protocols.yaml'}: circle.episodes = -5: must be a whole number in [1, 1000000]" in msg
    assert f"{d / 'protocols.yaml'}: target.sectors.front = [-90.0, 90.0, -5]: its count -5 must be a whole " \
           "number in [0, 1000000]" in msg


def test_sector_counts_must_add_up_to_the_target_episodes(tmp_path):
    def edit(d):
        y = yaml.safe_load((d / "protocols.yaml").read_text())
        y["target"]["sectors"]["front"]["value"] = [-90.0, 90.0, 40]
        (d / "protocols.yaml").write_text(yaml.safe_dump(y))
    with pytest.raises(config.ConfigError, match=r"target.episodes = 100: must equal the sum of the target.sectors "
                                                 r"counts \(90\)"):
        config.load(_copy_config(tmp_path, edit))


def test_every_config_key_has_a_rule_and_the_shipped_values_pass():
    cfg = config.default()
    keys = [k for k, _ in config_schema.leaves(cfg.values)]
    assert not [k for k in keys if config_schema.rule_for(k) is None]
    assert config_schema.problems(cfg.values, cfg.units) == []


def test_every_config_key_refuses_a_value_outside_its_range():
    """One bad value at a time: the checker names exactly that key."""
    import copy
    base = config.default().values
    for key, v in config_schema.leaves(base):
        rule = config_schema.rule_for(key)
        bad = {config_schema.Num: 1e12, config_schema.Int: -7, config_schema.Pair: [5.0, -5.0],
               config_schema.Vec: ["x"], config_schema.Row: [0, 0, -1], config_schema.Rows: []}[type(rule)]
        vals = copy.deepcopy(base)
        node = vals
        *path, last = key.split(".")
        for p in path:
            node = node[p]
        node[last] = bad
        named = [k for k, _, _ in config_schema.problems(vals)]
        assert named == [key], (key, named)


# ------------------------------------------------------------------------------------------ messages
def test_unclear_messages_are_clear(capsys, tmp_path):
    (tmp_path / "pdir").mkdir()
    (tmp_path / "t.txt").write_text("hello\n")
    (tmp_path / "t.txt.json").write_text(json.dumps({"algo": "td3", "obs_dim": 12, "act_dim": 1}))
    (tmp_path / "afile").write_text("x")
    cases = [
        (("evaluate", "--policy", tmp_path / "pdir", "--episodes", "1"), "is a directory, not a policy file"),
        (("evaluate", "--policy", "td3-obstacle", "--protocol", "circle", "--episodes", "1"),
         "did you mean builtin:td3-obstacle?"),
        (("evaluate", "--policy", tmp_path / "t.txt", "--episodes", "1"), "is not a safetensors policy file"),
        (("convert-policy", tmp_path / "t.txt"), "is not a torch policy file"),
        (("convert-policy", tmp_path / "pdir"), "is a folder, not a policy file"),
        (("train", "--out", tmp_path / "r", "--device", "gpu"), "--device 'gpu': choose cpu, or cuda"),
        (("compare", "--policies", "builtin:td3-target", "td3-target"), "did you mean builtin:td3-target?"),
    ]
    for args, needle in cases:
        code, out, err = run_cli(capsys, *args)
        assert code == 2 and needle in err and "KeyError" not in err and "Errno" not in err, (args, err)
    for args in (("evaluate", "--out", tmp_path / "afile"), ("train", "--out", tmp_path / "afile"),
                 ("tune-pid", "--out", tmp_path / "afile"), ("train", "--out", tmp_path / "afile" / "sub")):
        code, _, err = run_cli(capsys, *args)
        assert code == 2 and "file, not a folder" in err and "Errno" not in err, err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("protocol,policy", [("circle", "builtin:td3-obstacle"), ("gust", "builtin:td3-station"),
                                             ("random-start", "builtin:td3-target")])
def test_evaluate_default_policy_follows_the_protocol(capsys, protocol, policy):
    code, out, _ = run_cli(capsys, "evaluate", "--protocol", protocol, "--episodes", "1", "--no-progress", "--json")
    assert code == 0 and last_json(out)["policy"] == policy


def test_convert_policy_never_overwrites_without_force(tmp_path, capsys):
    from robofish_ros.control import POLICY_DIR
    from robofish_ros.learning import io
    from robofish_ros.learning.td3 import TD3
    agent = TD3.load(POLICY_DIR / "td3-target.safetensors")
    src = tmp_path / "old.pt"
    io.save_torch(src, {k: v.state_dict() for k, v in agent.seed_nets(0).items() if not k.endswith("_t")},
                  json.loads((POLICY_DIR / "td3-target.safetensors.json").read_text()))
    dst = tmp_path / "old.safetensors"
    dst.write_text("someone's file")
    code, _, err = run_cli(capsys, "convert-policy", src)
    assert code == 2 and "exists" in err and "--force" in err and dst.read_text() == "someone's file"
    code, out, _ = run_cli(capsys, "convert-policy", src, "--force", "--json")
    assert code == 0 and last_json(out)["policy"] == str(dst) and dst.read_bytes()[8:9] == b"{"
    strict((tmp_path / "old.safetensors.json").read_text())


def test_ctrl_c_in_tune_pid_keeps_the_finished_gain_sets(tmp_path, capsys, monkeypatch):
    from robofish_ros.evaluation import runner
    real, calls = runner.run, []

    def run(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)
    monkeypatch.setattr(runner, "run", run)
    out = tmp_path / "tp"
    code, stdout, stderr = run_cli(capsys, "tune-pid", "--kp", "1,2", "--ki", "0", "--kd", "0,1", "--episodes", "2",
                                   "--out", out, "--no-progress", "--json")
    r = last_json(stdout)
    assert code == 130 and "Traceback" not in stderr and r["done"] == 2 and r["grid_size"] == 4
    assert "after 2 of 4 gain sets" in r["error"]
    rows = (out / "tune_pid.csv").read_text().splitlines()
    assert len(rows) == 3 and (out / "tune_pid.png").is_file()


def test_a_run_saved_before_lr_and_deploy_resumes_as_it_was_trained(small_run, tmp_path):
    """A checkpoint whose sidecar predates --lr/--deploy/--n-step goes on with the paper's learning rate,
    the online actor and one-step targets (what that code used), not with today's defaults."""
    import shutil

    from robofish_ros.learning.td3 import TD3
    from robofish_ros.learning.train import resume_args
    out = tmp_path / "old"
    shutil.copytree(small_run[0], out)
    side_path = out / "checkpoint.pt.json"
    side = json.loads(side_path.read_text())
    for key in ("lr", "deploy", "n_step"):
        side["train_args"].pop(key)
    side["config"].pop("deploy")
    side["config"].pop("n_step")
    side["config"]["actor_lr"] = side["config"]["critic_lr"] = 3e-4
    side_path.write_text(json.dumps(side))
    b, _, _ = resume_args(TrainArgs(out=str(out), resume=True, episodes=10**6, progress=False, given=("episodes",)), out)
    assert (b.deploy, b.lr, b.n_step) == ("online", 3e-4, 1)
    old = TD3.load(out / "checkpoint.pt", checkpoint=True).cfg
    assert (old.deploy, old.n_step) == ("online", 1)
    fresh = json.loads((small_run[0] / "checkpoint.pt.json").read_text())
    assert fresh["train_args"]["deploy"] == "target" and fresh["config"]["deploy"] == "target"
