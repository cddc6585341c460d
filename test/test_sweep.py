"""``robofish sweep``: the grid, the per-run folders, the table, the refusals, and the Ray backend."""

from __future__ import annotations

import csv
import json

import pytest

from robofish_ros.cli import main

# (runs this small validate in their own process: a second one each would cost more than it saves)
TINY = ["--episodes", "4", "--num-fish", "2", "--eval-every", "2", "--foreground-validation"]


def _run(capsys, *argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:  # argparse refuses a malformed flag itself
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def test_a_local_sweep_runs_the_grid_in_its_own_folders_and_writes_one_table(tmp_path, capsys):
    out = tmp_path / "sw"
    code, stdout, _ = _run(capsys, "sweep", "--out", out, "--algos", "td3,ppo", "--seeds", "3,5",
                           "--set", "tasks.modulation.lambda_max_target=3,4.5", "--n-step", "2", "--lr", "0.002",
                           *TINY, "--json")
    assert code == 0, stdout
    res = json.loads(stdout.strip().splitlines()[-1])
    runs = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert runs == sorted(f"run-target-{a}-lambda_max_target={v}-s{s}" for a in ("td3", "ppo") for v in (3, 4.5)
                          for s in (3, 5))
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert len(rows) == 8 and {(r["algo"], r["tag"], r["seed"]) for r in rows} == {
        (a, f"lambda_max_target={v}", str(s)) for a in ("td3", "ppo") for v in (3, 4.5) for s in (3, 5)}
    for r in rows:  # every row is that run's own summary
        summ = json.loads((out / f"run-target-{r['algo']}-{r['tag']}-s{r['seed']}" / "summary.json").read_text())
        assert int(r["episodes"]) == summ["episodes"] >= 4 and float(r["best_score"]) == summ["best_validation_score"]
        assert r["algo"] == "ppo" or summ["validation"] == "in the training process"  # --foreground-validation reached it
    # the override reached the run: its policy's sidecar records the config it was trained on
    from robofish_ros.core import config
    from robofish_ros.learning.train import cfg_hash
    side = json.loads((out / "run-target-td3-lambda_max_target=3-s3" / "policy.safetensors.json").read_text())
    assert side["config_hash"] == cfg_hash(config.default().override("tasks.modulation.lambda_max_target", 3))
    assert side["config_hash"] != cfg_hash(config.default())
    assert (side["config"]["n_step"], side["config"]["actor_lr"]) == (2, 0.002)  # TD3's flags reached TD3 (PPO ran too)
    assert {(g["algo"], g["tag"], g["runs"]) for g in res["groups"]} == {
        (a, f"lambda_max_target={v}", 2) for a in ("td3", "ppo") for v in (3, 4.5)}
    assert json.loads((out / ".robofish-run.json").read_text())["status"] == "finished"
    # the folder is owned by that sweep: a second one is refused, nothing is overwritten
    before = (out / "sweep.csv").read_bytes()
    code, stdout, err = _run(capsys, "sweep", "--out", out, "--seeds", "1", *TINY)
    assert code == 2 and "--force" in err and (out / "sweep.csv").read_bytes() == before


def test_batched_seeds_give_one_k_seed_run_and_a_row_per_seed(tmp_path, capsys):
    out = tmp_path / "sw"
    code, stdout, _ = _run(capsys, "sweep", "--out", out, "--seeds", "0-2", "--batch-seeds", *TINY)
    assert code == 0, stdout
    assert sorted(p.name for p in (out / "run-target-td3-seeds").iterdir() if p.is_dir()) == \
        ["seed-0", "seed-1", "seed-2"]
    assert [r["seed"] for r in csv.DictReader((out / "sweep.csv").open())] == ["0", "1", "2"]


@pytest.mark.parametrize("argv, message", [
    (["--set", "tasks.control.no_such_key=1"], "no such config key"),
    (["--set", "tasks.control=1"], "a group of keys"),
    (["--set", "tasks.modulation.lambda_max_target"], "KEY=VALUE"),
    (["--set", "tasks.modulation.lambda_max_target=-5"], "lambda_max_target"),
    (["--algos", "td4"], "td4"),
    (["--seeds", "2-x"], "0,1,2 or 0-4"),
])
def test_bad_sweeps_are_refused_before_anything_runs(tmp_path, capsys, argv, message):
    out = tmp_path / "sw"
    code, _, err = _run(capsys, "sweep", "--out", out, *TINY, *argv)
    assert code == 2 and message in err and not out.exists()


@pytest.mark.slow  # ray starts a cluster (~30 s on 2 cores); the local backend runs the same jobs in the default suite
def test_the_ray_backend_runs_the_same_jobs(tmp_path, capsys):
    pytest.importorskip("ray")  # installed by scripts/setup_venv.sh ('.[ray]'), so this runs in CI
    out = tmp_path / "sw"
    code, stdout, _ = _run(capsys, "sweep", "--out", out, "--seeds", "0,1", "--backend", "ray", *TINY, "--json")
    assert code == 0, stdout
    res = json.loads(stdout.strip().splitlines()[-1])
    assert res["backend"] == "ray" and sorted(r["seed"] for r in res["runs"]) == [0, 1]
    for s in (0, 1):
        assert (out / f"run-target-td3-s{s}" / "policy.safetensors").is_file()


def test_ctrl_c_in_a_run_stops_the_sweep_and_keeps_the_table(tmp_path, capsys, monkeypatch):
    from robofish_ros.apps import training as train_app
    calls = []

    def interrupted(a, cfg=None):
        calls.append(a.seed)
        return {"seed": a.seed, "best_validation_score": 0.5, "first_time_to_score_s": {}, "episodes": 3,
                "updates": 10, "wall_s": 1.0, "stop_reason": "interrupted (SIGINT)", "policy": None,
                "interrupted": "SIGINT"}
    monkeypatch.setattr(train_app, "train", interrupted)
    out = tmp_path / "sw"
    code, stdout, _ = _run(capsys, "sweep", "--out", out, "--seeds", "0-3", *TINY, "--json")
    assert code == 130 and calls == [0]  # the other three never started
    res = json.loads(stdout.strip().splitlines()[-1])
    assert res["interrupted"] == "SIGINT" and not res["complete"] and len(res["runs"]) == 1
    assert json.loads((out / "sweep.json").read_text())["complete"] is False
    assert json.loads((out / ".robofish-run.json").read_text())["status"] == "interrupted"


def test_train_currents_reaches_every_run(tmp_path, capsys):
    """`--train-currents cross` is each run's `robofish train --train-currents cross`: its sidecar records it,
    and its validation ran on target-current too."""
    import json

    code, _, _ = _run(capsys, "sweep", "--tasks", "target", "--algos", "ddpg", "--seeds", "3", *TINY,
                      "--train-currents", "cross", "--out", tmp_path / "sw")
    assert code == 0
    side = json.loads((tmp_path / "sw" / "run-target-ddpg-s3" / "policy.safetensors.json").read_text())
    assert side["train_args"]["train_currents"] == "cross"
    assert "target-current_success_rate" in (tmp_path / "sw" / "run-target-ddpg-s3" / "eval.csv").read_text()


@pytest.mark.slow  # two raylets and two training runs side by side: heavy on 2 cores
@pytest.mark.timeout(600)
def test_ray_runs_on_two_raylets_overlap_and_each_row_names_its_node(tmp_path, capsys):
    """A two-raylet local cluster (one CPU each): the sweep's two runs go one to each node, at the same time,
    and each row of the table names the Ray node and the host that ran it."""
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    try:
        out = str(tmp_path / "two")
        code, stdout, _ = _run(capsys, "sweep", "--out", out, "--seeds", "0,1", "--backend", "ray", "--ray-address",
                               cluster.address, *TINY, "--json")
        assert code == 0, stdout[-2000:]
        runs = json.loads(stdout.strip().splitlines()[-1])["runs"]
        assert len(runs) == 2 and all(r["host"] and r["ray_node_id"] for r in runs), runs
        assert runs[0]["ray_node_id"] != runs[1]["ray_node_id"]
        assert max(r["started_unix_s"] for r in runs) < min(r["ended_unix_s"] for r in runs)  # they overlapped
        table = list(csv.DictReader((tmp_path / "two" / "sweep.csv").open()))
        assert {r["ray_node_id"] for r in table} == {r["ray_node_id"] for r in runs}
    finally:
        ray.shutdown()
        cluster.shutdown()


def test_each_row_says_where_and_when_it_ran(tmp_path, capsys):
    import socket

    out = tmp_path / "where"
    code, stdout, _ = _run(capsys, "sweep", "--out", str(out), "--seeds", "0", *TINY, "--json")
    assert code == 0
    (row,) = json.loads(stdout.strip().splitlines()[-1])["runs"]
    assert row["host"] == socket.gethostname() and row["ray_node_id"] is None
    assert 0 < row["ended_unix_s"] - row["started_unix_s"] < 600
