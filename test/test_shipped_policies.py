"""The shipped policies: they load by name, match their tasks, and meet the issue's figures.

These are behaviour tests of files in the package: a policy that regresses (retrained badly,
wrong file copied) fails here. Each protocol runs batched, so the whole module takes seconds.
"""

import json

import pytest

from robofish_ros.evaluation import protocols, runner
from robofish_ros import control as policies

NETS = {"td3-target": ("target", 12, 1), "td3-obstacle": ("obstacle", 27, 1), "td3-station": ("station", 12, 2),
        "ddpg-target": ("target", 12, 1), "ppo-target": ("target", 12, 1), "td3nocpg-target": ("target", 12, 2)}


@pytest.mark.parametrize("name", list(NETS))
def test_builtin_loads_with_its_task_and_dims(name):
    task, obs_dim, act_dim = NETS[name]
    pol = policies.load_policy(f"builtin:{name}")
    assert (pol.task, pol.obs_dim, pol.act_dim) == (task, obs_dim, act_dim)
    assert pol.direct == (name == "td3nocpg-target")
    side = json.loads((policies.POLICY_DIR / f"{name}.safetensors.json").read_text())
    assert side["command"].startswith("robofish train") and side["code_version"] and side["config_hash"]


def _score(spec, protocol, seed, key="success_rate"):
    pr = protocols.build(protocol, seed)
    return runner.summarize(runner.run(policies.load_policy(spec, task=pr.task), pr))[key]


@pytest.mark.parametrize("seed,floor", [(0, 0.99), (1, 0.97)])
def test_td3_target_benchmark(seed, floor):
    assert _score("builtin:td3-target", "target", seed) >= floor


def test_td3_obstacle_circles():
    pr = protocols.build("circle", 0)
    s = runner.summarize(runner.run(policies.load_policy("builtin:td3-obstacle"), pr))
    assert s["success_rate"] >= 0.95 and s["collision_rate"] <= 0.02


def test_td3_obstacle_rectangles():
    assert _score("builtin:td3-obstacle", "rect", 0) >= 0.92


@pytest.mark.parametrize("protocol,floor", [("constant", 0.90), ("gust", 0.97)])
def test_td3_station_stay_ratio(protocol, floor):
    assert _score("builtin:td3-station", protocol, 0, "stay_ratio_mean") >= floor


def test_pid_builtin_is_the_papers_gains():
    pol = policies.load_policy("builtin:pid")
    assert (pol.pid_cfg.kp, pol.pid_cfg.ki, pol.pid_cfg.kd) == (1.65, 0.07, 0.25)


def test_train_all_reproduces_each_sidecar_command():
    """scripts/train_all.sh must run exactly the training arguments recorded in every shipped sidecar."""
    import re
    from pathlib import Path
    script = (Path(__file__).resolve().parents[1] / "scripts" / "train_all.sh").read_text()
    cmds = dict(re.findall(r'\[([\w-]+)\]="([^"]+)"', script))
    assert set(cmds) == set(NETS)
    for name, args in cmds.items():
        side = json.loads((policies.POLICY_DIR / f"{name}.safetensors.json").read_text())
        recorded = side["command"].split()
        drop = {"--no-progress", "--force"}
        rec = [t for i, t in enumerate(recorded[2:]) if t not in drop and recorded[2:][i - 1] != "--out" and t != "--out"]
        assert sorted(rec) == sorted(args.split()), name
