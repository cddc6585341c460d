"""Configuration errors, the command line, and the package's shape."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from robofish_ros.core import config
from robofish_ros.core.sim import FishModel

ROOT = Path(__file__).resolve().parents[1]


def robofish(*args):
    return subprocess.run([sys.executable, "-m", "robofish_ros.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)


def copy_config(tmp_path, edit):
    for f in (ROOT / "config").glob("*.yaml"):
        (tmp_path / f.name).write_text(f.read_text())
    edit(tmp_path)
    return tmp_path


def test_every_config_entry_has_unit_and_why():
    from robofish_ros.core.config import CONFIG_FILES

    for f in sorted(ROOT / "config" / f"{n}.yaml" for n in CONFIG_FILES):  # graph.yaml is a ROS params file
        def walk(node, path):
            if isinstance(node, dict) and "value" in node:
                assert "unit" in node and str(node.get("why", "")).strip(), f"{f.name}:{path} needs unit and why"
                return
            assert isinstance(node, dict), f"{f.name}:{path}"
            for k, v in node.items():
                walk(v, f"{path}.{k}")
        walk(yaml.safe_load(f.read_text()), "")


def test_bad_config_names_the_key(tmp_path):
    def neg_mass(d):
        t = (d / "fish.yaml").read_text().replace("mass:             {value: 0.90", "mass:             {value: -1.0")
        (d / "fish.yaml").write_text(t)
    with pytest.raises(config.ConfigError, match=r"fish\.yaml: inertia\.mass = -1\.0: must be in \(0, 100\] kg"):
        config.load(copy_config(tmp_path, neg_mass))  # refused on load, before anything runs
    with pytest.raises(config.ConfigError, match=r"fish\.yaml: inertia\.mass = -1\.0: must be in \(0, 100\] kg "
                                                 r"\(after overriding fish\.inertia\.mass\)$"):
        config.default().override("fish.inertia.mass", -1.0)  # and by override(), before the model sees it


def test_a_typo_in_a_config_file_is_refused(tmp_path):
    """``beamz`` next to ``beams``: refused naming the file, the key and the nearest known key (not ignored)."""
    def typo(d):
        t = (d / "sensor.yaml").read_text()
        (d / "sensor.yaml").write_text(t + '  beamz:        {value: 3,     unit: "1",  why: "a typo"}\n')
    d = copy_config(tmp_path, typo)
    with pytest.raises(config.ConfigError) as e:
        config.load(d)
    assert yaml.safe_load((ROOT / "config" / "sensor.yaml").read_text())["range_sensor"].keys() >= {"beams"}
    assert str(e.value) == f"{d / 'sensor.yaml'}: range_sensor.beamz is not a known key (did you mean " \
                           "'range_sensor.beams'?)"

    def group_typo(d):  # a misspelt group is one problem (plus the group it should have been, now missing)
        (d / "sensor.yaml").write_text((d / "sensor.yaml").read_text().replace("range_sensor:", "range_sensr:"))
    with pytest.raises(config.ConfigError, match=r"sensor\.yaml: range_sensr is not a known key \(did you mean "
                                                 r"'range_sensor'\?\)"):
        config.load(copy_config(tmp_path, group_typo))


def test_every_shipped_config_loads():
    cfg = config.load(ROOT / "config")
    assert cfg["sensor.range_sensor.beams"] == 11 and cfg.directory == ROOT / "config"


def test_override_runs_the_schema_and_its_cross_checks():
    cfg = config.default()
    with pytest.raises(config.ConfigError, match=r"sensor\.yaml: range_sensor\.beams = 0: must be a whole number "
                                                 r"in \[2, 361\]"):
        cfg.override("sensor.range_sensor.beams", 0)
    with pytest.raises(config.ConfigError, match=r"fish\.yaml: joints\.soft_knee = 50\.0: must be below "
                                                 r"fish\.joints\.angle_limit"):
        cfg.override("fish.joints.soft_knee", 50.0)  # in its own range, but above the joint limit
    with pytest.raises(config.ConfigError, match="missing config key 'sensor.range_sensor.beamz'"):
        cfg.override("sensor.range_sensor.beamz", 3)
    with pytest.raises(config.ConfigError, match=r"sensor\.yaml: range_sensor\.max_range must be \[0\.001, 1000\], "
                                                 r"not a group of keys \(after overriding"):
        cfg.override("sensor.range_sensor.max_range", {"x": 1.0})
    # the ranges the model's constructors used to repeat (and tighten) are the schema's now
    for key, value, why in (("sensor.range_sensor.beams", 1, r"must be a whole number in \[2, 361\]"),
                            ("tasks.modulation.k_f", 1.0, r"must be in \[0, 0\.99\]"),
                            ("tasks.early_stop.window", 0.05, r"must be >= tasks\.control\.period = 0\.1 s")):
        with pytest.raises(config.ConfigError, match=why):
            cfg.override(key, value)
    # changes that are consistent only together go in one call
    both = cfg.override({"fish.joints.angle_limit": 89.0, "fish.joints.soft_knee": 88.0})
    assert (both["fish.joints.angle_limit"], both["fish.joints.soft_knee"]) == (89.0, 88.0)
    assert cfg["fish.joints.angle_limit"] != 89.0  # the original is untouched


def test_missing_key_and_bad_yaml(tmp_path):
    d = copy_config(tmp_path, lambda d: (d / "cpg.yaml").write_text("oscillator: [unclosed"))
    with pytest.raises(config.ConfigError, match="cpg.yaml"):
        config.load(d)
    with pytest.raises(config.ConfigError, match="missing config key 'fish.nothing.here'"):
        config.default()["fish.nothing.here"]
    with pytest.raises(config.ConfigError, match=r"cpg\.yaml: output\.delta = \[0\.1\]: must be 2 numbers"):
        config.default().override("cpg.output.delta", [0.1])


def test_override_changes_the_model():
    m = FishModel.from_config(config.default().override("fish.integration.dt", 0.005))
    assert m.dt == 0.005


def test_swim_json_last_line():
    r = robofish("swim", "--duration", "6", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for k in ("mean_speed_mps", "tail_beat_hz", "joint_amplitude_deg", "phase_lag_deg", "mean_yaw_rate_dps"):
        assert k in out
    assert len(out["joint_amplitude_deg"]) == 2 and out["tail_beat_hz"] > 1.0


def test_swim_plot(tmp_path):
    png = tmp_path / "s.png"
    r = robofish("swim", "--duration", "4", "--bias", "2", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_json():
    r = robofish("bench", "sim", "--envs", "64", "--seconds", "0.3", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["fish_steps_per_s"] > 0 and out["single_fish_step_us"] > 0


@pytest.mark.parametrize("args,msg", [
    (("swim", "--duration", "-1"), "--duration must be in [0.1, 600] s"),
    (("swim", "--freq-gain", "0"), "--freq-gain must be in (0, inf)"),
    (("swim", "--bias", "nan"), "--bias must be finite"),
    (("bench", "sim", "--envs", "0"), "--envs must be in [1, 65536]"),
])
def test_bad_command_line_is_explained(args, msg, capsys):
    # in this process: the parser is the command's own (commands started as processes refuse their flags
    # with exit code 2 in test_plant); four more interpreters were 10-20 s of the suite
    from robofish_ros.cli import main

    with pytest.raises(SystemExit) as e:
        main(list(args))
    assert e.value.code == 2 and msg in capsys.readouterr().err


def test_core_is_ros_free():
    pat = re.compile(r"^\s*(import rclpy|from rclpy)", re.M)
    for f in (ROOT / "robofish_ros" / "core").rglob("*.py"):
        assert not pat.search(f.read_text()), f
    code = "import sys, robofish_ros.core.tasks, robofish_ros.envs; assert 'rclpy' not in sys.modules"
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0


def test_package_manifest():
    xml = (ROOT / "package.xml").read_text()
    assert '<package format="3">' in xml and "<build_type>ament_python</build_type>" in xml
    for dep in ("rclpy", "std_msgs", "geometry_msgs", "sensor_msgs", "nav_msgs", "visualization_msgs", "rosgraph_msgs"):
        assert f"<exec_depend>{dep}</exec_depend>" in xml
    assert (ROOT / "resource" / "robofish_ros").exists()
    assert "torch==2.13.0" in (ROOT / "setup.py").read_text()


def test_ros2_python_stack_is_installed():
    """The venv carries rclpy and the message packages the node layer will use (localhost only)."""
    code = ("import rclpy, std_msgs.msg, geometry_msgs.msg, sensor_msgs.msg, nav_msgs.msg, visualization_msgs.msg, "
            "rosgraph_msgs.msg, rosbags; rclpy.init(); n = rclpy.create_node('robofish_smoke'); "
            "n.destroy_node(); rclpy.shutdown()")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_graph_params_file_is_ros_format_for_every_node():
    """config/graph.yaml: rcl's format (/**/NODE: ros__parameters: {...}, any namespace) for every node
    of the graph, and setup.py's entry points name the same nodes (one list: robofish_ros.nodes)."""
    from robofish_ros.nodes import GRAPH_NODES, STAND_IN_NODES, VIEWER_NODES

    doc = yaml.safe_load((ROOT / "config" / "graph.yaml").read_text())
    assert set(doc) == {f"/**/{n}" for n in (*GRAPH_NODES, *STAND_IN_NODES)}
    setup = (ROOT / "setup.py").read_text()
    entry = set(re.findall(r'"(\w+) = robofish_ros\.nodes\.(\w+):main"', setup))
    assert {a for a, b in entry if a == b} == set(GRAPH_NODES) | set(VIEWER_NODES) | set(STAND_IN_NODES)
    for node, body in doc.items():
        assert set(body) == {"ros__parameters"} and isinstance(body["ros__parameters"], dict), node
