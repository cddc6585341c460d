"""``robofish bench train --task obstacle|station``: it runs the task's shipped training command (the one
scripts/train_all.sh trains with) and states what it measured."""

import json
import math
import re
from pathlib import Path

import pytest

from robofish_ros.apps.bench_train import TASK_RUNS
from robofish_ros.core import protocols
from robofish_ros.cli import main

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "train_all.sh"


@pytest.mark.slow  # ~25 s of CPU: two obstacle validations (the draw and the selection rule's second one)
def test_bench_train_obstacle_runs_and_states_what_it_measured(tmp_path):
    """A tiny budget (3 s, before the first periodic validation): the bar is not reached, and the run
    still reports its wall and CPU time, the load, its episodes and the final validation's score."""
    out = tmp_path / "bench.json"
    assert main(["bench", "train", "--task", "obstacle", "--minutes", "0.05", "--seeds", "0", "--no-progress", "--no-ring-probe",
                 "--save", str(out)]) == 0
    r = json.loads(out.read_text())
    assert (r["task"], r["bar"], r["seeds"], r["minutes_budget"]) == ("obstacle", TASK_RUNS["obstacle"]["bar"], [0], 0.05)
    assert r["settings"]["num_fish"] == 32 and r["settings"]["n_step"] == 1 and r["settings"]["eval_seed"] == 100
    (run,) = r["ours"]
    assert run["reached"] is False and run["time_to_target_s"] is None and run["stop_reason"] == "time budget 0.05 min"
    assert run["wall_s"] >= 3.0 and run["cpu_s"] > 0 and run["episodes"] > 0 and len(run["load_1min"]) == 2
    assert 0.0 <= run["best_score"] <= 1.0 and math.isfinite(run["best_score"])  # the final validation ran
    assert r["median_s"] == r["slowest_s"] == 3.0 and r["all_reached"] is False
    # the chosen policy on the report's protocols of its task (seed 0, never validated on), against the aims
    assert set(run["protocols"]) == {"circle", "rect"} and r["protocol_seed"] == 0
    for name, figures in run["protocols"].items():
        assert figures["episodes"] == len(protocols.build(name, 0)) and 0.0 <= figures["success_rate"] <= 1.0
    assert r["lowest"] == {p: run["protocols"][p]["success_rate"] for p in ("circle", "rect")}
    assert r["aims"] == {"circle": 0.98, "rect": 0.92}  # the shipped policy's bars (config/protocols.yaml)
    assert r["all_met_aims"] is all(r["lowest"][p] >= r["aims"][p] for p in ("circle", "rect"))


def test_a_chosen_policy_is_judged_on_the_report_protocol():
    """The figure a task bench gives a seed's chosen policy is that file's on the report's protocol: the
    shipped station policy's stay ratio in the constant current is the report's (reports/results.json)."""
    from robofish_ros.apps.bench_train import _protocol_figures
    from robofish_ros.control import POLICY_DIR

    report = json.loads((SCRIPT.parents[1] / "reports" / "results.json").read_text())
    got = _protocol_figures("constant", str(POLICY_DIR / "td3-station.safetensors"))
    assert got["stay_ratio_mean"] == pytest.approx(report["constant"]["stay_ratio_mean"], abs=1e-12)
    assert got["episodes"] == report["constant"]["episodes"]
    assert _protocol_figures("constant", "/nonexistent/policy.safetensors") == {"policy": None}


def test_each_task_bench_runs_the_command_train_all_ships():
    """The bench's recipe and bar per task are train_all.sh's flags for that policy (--stop-score the bar, and
    --stop-aims where the line has aims)."""
    script = SCRIPT.read_text()
    cmds = {k: v.split() for k, v in re.findall(r'\[([\w-]+)\]="([^"]+)"', script)}
    flag = {"num_fish": "--num-fish", "utd": "--utd", "lr": "--lr", "deploy": "--deploy", "n_step": "--n-step"}
    for task, run in TASK_RUNS.items():
        c = cmds[f"td3-{task}"]
        value = lambda f: c[c.index(f) + 1]  # noqa: E731
        assert float(value("--stop-score")) == run["bar"], task
        if run.get("stop_aims") is None:
            assert "--stop-aims" not in c, task
        else:  # station: its gust aim, the margin in config/protocols.yaml
            assert value("--stop-aims") == run["stop_aims"] == "gust=0.99", task
        assert int(value("--eval-every")) == run["eval_every"], task
        assert int(value("--threads")) == run["threads"], task  # one torch thread: the other core validates
        # the line changes exactly the recipe's settings (the others are robofish train's defaults, as in the bench)
        assert {k for k, f in flag.items() if f in c} == set(run["recipe"]), task
        for key, v in run["recipe"].items():
            assert type(v)(value(flag[key])) == v, (task, key)


@pytest.mark.slow  # two processes, each starting torch and a station validation
def test_bench_train_task_runs_seeds_side_by_side(tmp_path):
    """--jobs 2: both seeds run (each in its own process, one thread each), reported in seed order."""
    out = tmp_path / "bench.json"
    assert main(["bench", "train", "--task", "station", "--minutes", "0.05", "--seeds", "3,1", "--jobs", "2", "--no-ring-probe",
                 "--no-progress", "--save", str(out)]) == 0
    r = json.loads(out.read_text())
    assert [run["seed"] for run in r["ours"]] == [3, 1] and r["settings"]["jobs"] == 2
    assert all(run["episodes"] > 0 and run["stop_reason"] == "time budget 0.05 min" for run in r["ours"])


def test_bench_train_jobs_outside_the_cores_are_refused(capsys):
    import os

    for bad in ("0", str((os.cpu_count() or 1) + 1)):
        with pytest.raises(SystemExit):
            main(["bench", "train", "--task", "station", "--jobs", bad])
        assert "--jobs must be" in capsys.readouterr().err


@pytest.mark.slow  # two torch processes training side by side for some seconds
@pytest.mark.timeout(150)
@pytest.mark.skipif(len(__import__("os").sched_getaffinity(0)) < 2, reason="--jobs 2 needs two cores")
def test_a_killed_bench_takes_its_seed_processes_with_it():
    """``bench train --jobs 2`` runs seeds in worker processes; a bench killed outright (SIGKILL: no
    handler runs) must not leave them training on, holding the cores (seen: two orphans ran a whole
    budget beside a test suite)."""
    import signal
    import subprocess
    import sys
    import time

    import psutil

    bench = subprocess.Popen([sys.executable, "-m", "robofish_ros.cli", "bench", "train", "--task", "station",
                              "--seeds", "0,1", "--jobs", "2", "--minutes", "1", "--no-progress"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = []
    try:
        parent = psutil.Process(bench.pid)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.5)
            workers = [p for p in parent.children(recursive=True) if "spawn_main" in " ".join(p.cmdline())]
        assert len(workers) == 2, "the two seed processes never started"
        # into training (past torch's import and the env's kernels): its SIGTERM handler would let a run
        # finish its step and then wait on the dead pool's queue
        while time.monotonic() < deadline + 60 and min(sum(p.cpu_times()[:2]) for p in workers) < 8.0:
            time.sleep(0.5)
        bench.send_signal(signal.SIGKILL)
        bench.wait()
        gone, alive = psutil.wait_procs(workers, timeout=20)
        assert not alive, [p.pid for p in alive]
    finally:
        if bench.poll() is None:
            bench.kill()
        for p in workers:  # orphans are no longer this process's children: by pid
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass


@pytest.mark.parametrize("sb3", [False, True])
def test_the_target_bench_validates_as_robofish_train_does(tmp_path, monkeypatch, sb3):
    """Alone, ours validates in a second process, as ``robofish train`` does by default, with one torch thread
    as train_all.sh's lines; beside the SB3 reference, which validates in its training process, in its own with
    the reference's threads. The runs are stubbed: this is the wiring from the flags to the run."""
    import os

    from robofish_ros.apps import bench_train
    from robofish_ros.apps.training import THREADS

    seen = []

    def fake_ours(minutes, target, seed, **kw):
        seen.append(kw)
        return {"impl": "ours", "seed": seed, "reached": True, "time_to_target_s": 1.0, "best_score": 1.0}

    monkeypatch.setattr(bench_train, "ours", fake_ours)
    monkeypatch.setattr(bench_train, "sb3", lambda minutes, target, seed: {"impl": "sb3", "reached": True,
                                                                            "time_to_target_s": 2.0, "best_score": 1.0})
    out = tmp_path / "bench.json"
    assert main(["bench", "train", "--minutes", "0.05", "--seeds", "0", "--no-progress", "--save", str(out)]
                + (["--sb3"] if sb3 else [])) == 0
    r = json.loads(out.read_text())
    background = not sb3 and (os.cpu_count() or 1) >= 2
    assert (seen[0]["background"], seen[0]["threads"]) == (background, 1 if background else THREADS)
    assert (r["settings"]["validation"], r["settings"]["threads"]) == (
        "background" if background else "in the training process", 1 if background else THREADS)


def test_a_task_bench_with_stop_aims_times_the_stop_rule_not_the_score(monkeypatch):
    """A seed that reached the score bar at 5 s and the whole rule (bar and aims) at 9 s reached at 9 s."""
    from robofish_ros.apps import bench_train

    def fake_train(a):
        assert (a.stop_score, a.stop_aims) == (0.975, "gust=0.99")
        return {"first_time_to_score_s": {"0.975": 5.0}, "first_time_to_stop_s": {"score 0.975, gust 0.99": 9.0},
                "best_validation_score": 0.99, "episodes": 10, "wall_s": 9.5, "updates": 1, "stop_reason": "x"}
    monkeypatch.setattr(bench_train, "train", fake_train)
    r = bench_train.ours(0.1, 0.975, 0, task="station", stop_aims="gust=0.99")
    assert (r["reached"], r["time_to_target_s"]) == (True, 9.0)
    monkeypatch.setattr(bench_train, "train", lambda a: {**fake_train(a), "first_time_to_stop_s": {}})
    assert bench_train.ours(0.1, 0.975, 0, task="station", stop_aims="gust=0.99")["reached"] is False
