"""The layer order is enforced: import-linter's contracts hold, a planted violation is caught
(function-local imports included), the control layer imports no torch, and ruff finds nothing."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _tool(name):
    exe = BIN / name
    if not exe.is_file():
        pytest.fail(f"{exe} is missing: install the dev extra (bash scripts/setup_venv.sh)")
    return str(exe)


def _lint_imports(cwd: Path, env_path: Path | None = None):
    env = None
    if env_path is not None:
        import os
        env = {**os.environ, "PYTHONPATH": str(env_path)}
    return subprocess.run([_tool("lint-imports"), "--no-cache"], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env=env)


def test_import_contracts_hold():
    r = _lint_imports(ROOT)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert "broken" not in r.stdout.lower().replace("0 broken", "")


def test_a_planted_function_local_violation_is_caught(tmp_path):
    """A copy of the package with imports hidden inside functions: each contract must break."""
    pkg = tmp_path / "robofish_ros"
    shutil.copytree(ROOT / "robofish_ros", pkg, ignore=shutil.ignore_patterns("__pycache__", "policies"))
    shutil.copy(ROOT / ".importlinter", tmp_path / ".importlinter")
    plants = {"control/planted.py": "from ..apps import output", "learning/planted.py": "from ..evaluation import stats",
              "core/planted.py": "import torch", "files/planted.py": "from ..core import config",
              "bag/planted.py": "from ..core import config", "ros2cli/planted.py": "from ..files import atomic"}
    for rel, line in plants.items():
        (pkg / rel).write_text(f"def f():\n    {line}\n    return None\n")
    r = _lint_imports(tmp_path, env_path=tmp_path)
    out = r.stdout + r.stderr
    assert r.returncode != 0, out[-4000:]
    assert "robofish_ros.control.planted -> robofish_ros.apps.output" in out, out[-4000:]
    assert "robofish_ros.learning.planted -> robofish_ros.evaluation.stats" in out, out[-4000:]
    assert "robofish_ros.core.planted -> torch" in out, out[-4000:]
    for line in ("robofish_ros.files.planted -> robofish_ros.core.config",  # files is the lowest layer
                 "robofish_ros.bag.planted -> robofish_ros.core.config",  # bag and ros2cli stand alone
                 "robofish_ros.ros2cli.planted -> robofish_ros.files.atomic"):
        assert line in out, out[-4000:]


def test_control_imports_neither_torch_nor_rclpy_nor_gymnasium():
    code = ("import sys, numpy as np; from robofish_ros.control import load_policy, default_policy_spec; "
            "pol = load_policy(default_policy_spec('target')); pol.reset(2); "
            "a = pol.act(np.zeros((2, pol.obs_dim), np.float32), {}); assert a.shape == (2, 1); "
            "bad = [m for m in ('torch', 'rclpy', 'gymnasium') if m in sys.modules]; assert not bad, bad")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]


def test_ruff_finds_nothing():
    r = subprocess.run([_tool("ruff"), "check", "robofish_ros", "test", "scripts"], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
