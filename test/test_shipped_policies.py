"""The shipped policies: they load by name, match their tasks, and meet the issue's figures.

These are behaviour tests of files in the package: a policy that regresses (retrained badly,
wrong file copied) fails here. Each protocol runs batched, so the whole module takes seconds.
"""

import json

import pytest

from robofish_ros.core import config, protocols
from robofish_ros.evaluation import runner
from robofish_ros import control as policies


def bar(name: str) -> float:
    """A shipped policy's bar (config/protocols.yaml, bars)."""
    return config.default().num(f"protocols.bars.{name}")

NETS = {"td3-target": ("target", 12, 1), "td3-obstacle": ("obstacle", 27, 1), "td3-station": ("station", 12, 2),
        "ddpg-target": ("target", 12, 1), "ppo-target": ("target", 12, 1), "td3nocpg-target": ("target", 12, 2),
        "td3-target-current": ("target", 12, 1), "ddpg-target-current": ("target", 12, 1),
        "ppo-target-current": ("target", 12, 1), "td3nocpg-target-current": ("target", 12, 2)}


@pytest.mark.parametrize("name", list(NETS))
def test_builtin_loads_with_its_task_and_dims(name):
    task, obs_dim, act_dim = NETS[name]
    pol = policies.load_policy(f"builtin:{name}")
    assert (pol.task, pol.obs_dim, pol.act_dim) == (task, obs_dim, act_dim)
    assert pol.direct == name.startswith("td3nocpg-")
    side = json.loads((policies.POLICY_DIR / f"{name}.safetensors.json").read_text())
    assert side["command"].startswith("robofish train") and side["code_version"] and side["config_hash"]


def _score(spec, protocol, seed, key="success_rate"):
    pr = protocols.build(protocol, seed)
    return runner.summarize(runner.run(policies.load_policy(spec, task=pr.task), pr))[key]


@pytest.mark.parametrize("seed,floor", [(0, "target_success"), (1, "target_success_fresh")])
def test_td3_target_benchmark(seed, floor):
    assert _score("builtin:td3-target", "target", seed) >= bar(floor)


@pytest.mark.parametrize("seed", [0, 1])
def test_td3_target_reproduces_table_2(seed):
    """The shipped bars on the report's seed and a fresh one: arrival, stretch and energy within their
    tolerances of the paper's Table 2 (14.76 s, 1.139, 1.325 m^2/s)."""
    from robofish_ros.evaluation import paper

    p = paper.TABLE2["TD3-CPG"]
    pr = protocols.build("target", seed)
    s = runner.summarize(runner.run(policies.load_policy("builtin:td3-target"), pr))
    assert s["arrival_time_mean_s"] == pytest.approx(p[2][0], rel=bar("arrival_tolerance"))
    assert s["path_stretch_mean"] == pytest.approx(p[3][0], rel=bar("stretch_tolerance"))
    assert s["energy_proxy_mean"] == pytest.approx(p[4][0], rel=bar("energy_tolerance"))
    assert s["max_abs_theta_deg"] < config.default().num("fish.joints.angle_limit")


@pytest.mark.parametrize("seed", [0, 1])
def test_td3_target_current_holds_up_in_currents_and_in_still_water(seed):
    """The TD3-CPG trained in currents meets target-current's bar, and in still water keeps the
    Table-2 bars: the benchmark's success, arrival within its tolerance of the paper's 14.76 s."""
    from robofish_ros.evaluation import paper

    pol = "builtin:td3-target-current"
    assert _score(pol, "target-current", seed) >= bar("target_current_success")
    s = runner.summarize(runner.run(policies.load_policy(pol), protocols.build("target", seed)))
    assert s["success_rate"] >= bar("target_success")
    assert s["arrival_time_mean_s"] == pytest.approx(paper.TABLE2["TD3-CPG"][2][0], rel=bar("arrival_tolerance"))


@pytest.mark.parametrize("seed", [0, 1])
def test_td3_obstacle_circles(seed):
    """The circle's bars: success, collisions, mean minimum clearance from the centre of mass (the
    hull, which decides collisions, is closer by at least the half width)."""
    pr = protocols.build("circle", seed)
    s = runner.summarize(runner.run(policies.load_policy("builtin:td3-obstacle"), pr))
    assert s["success_rate"] >= bar("circle_success") and s["collision_rate"] <= bar("circle_collisions")
    assert s["min_com_clearance_mean_m"] >= bar("circle_com_clearance")
    assert s["min_clearance_mean_m"] < s["min_com_clearance_mean_m"]


def test_td3_obstacle_rectangles():
    assert _score("builtin:td3-obstacle", "rect", 0) >= bar("rect_success")


@pytest.mark.parametrize("protocol", ["constant", "gust"])
def test_td3_station_stay_ratio(protocol):
    assert _score("builtin:td3-station", protocol, 0, "stay_ratio_mean") >= bar(f"stay_ratio_{protocol}")


def test_pid_builtin_is_the_papers_gains():
    pol = policies.load_policy("builtin:pid")
    assert (pol.pid_cfg.kp, pol.pid_cfg.ki, pol.pid_cfg.kd) == (1.65, 0.07, 0.25)


def test_train_all_reproduces_each_sidecar_command(tmp_path):
    """scripts/train_all.sh must train each shipped policy as its sidecar records: the same flags, and
    under today's defaults the same effective settings (so a moved default cannot silently change
    what the script trains)."""
    import re
    from dataclasses import asdict
    from pathlib import Path

    from robofish_ros.apps.train import args_from_cli
    from robofish_ros.cli import build_parser
    from robofish_ros.learning.train import td3_config

    script = (Path(__file__).resolve().parents[1] / "scripts" / "train_all.sh").read_text()
    cmds = dict(re.findall(r'\[([\w-]+)\]="([^"]+)"', script))
    assert set(cmds) == set(NETS)
    for name, args in cmds.items():
        side = json.loads((policies.POLICY_DIR / f"{name}.safetensors.json").read_text())
        recorded = side["command"].split()
        drop = {"--no-progress", "--force"}
        rec = [t for i, t in enumerate(recorded[2:]) if t not in drop and recorded[2:][i - 1] != "--out" and t != "--out"]
        assert set(" ".join(rec).split(" --")) <= set(args.split(" --")), name  # the recorded flags, and more
        a = args_from_cli(build_parser().parse_args(["train", *args.split(), "--out", str(tmp_path / name)]))
        now = asdict(a)
        # ddpg-target ran with --episodes 1500 and was stopped after episode 1000 (its sidecar's note)
        skip = {"out", "device", "resume", "minutes"} | ({"episodes"} if "command_run" in side else set())
        for key, value in side["train_args"].items():
            if key not in skip:
                assert now[key] == value, (name, key, now[key], value)
        if side["algo"] in ("td3", "ddpg"):
            cfg, recorded_cfg = asdict(td3_config(a)), dict(side["config"])
            assert cfg.pop("deploy") == recorded_cfg.pop("deploy", "online"), name  # sidecars before --deploy: online
            assert cfg.pop("n_step") == recorded_cfg.pop("n_step", 1), name  # and before --n-step: one-step
            assert cfg == recorded_cfg, name
