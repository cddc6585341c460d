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
    with open(pkg / "apps" / "swim.py", "a") as f:  # a command that imports another command
        f.write("\n\ndef _planted():\n    from . import train\n    return train\n")
    r = _lint_imports(tmp_path, env_path=tmp_path)
    out = r.stdout + r.stderr
    assert r.returncode != 0, out[-4000:]
    assert "robofish_ros.control.planted -> robofish_ros.apps.output" in out, out[-4000:]
    assert "robofish_ros.learning.planted -> robofish_ros.evaluation.stats" in out, out[-4000:]
    assert "robofish_ros.core.planted -> torch" in out, out[-4000:]
    for line in ("robofish_ros.files.planted -> robofish_ros.core.config",  # files is the lowest layer
                 "robofish_ros.bag.planted -> robofish_ros.core.config",  # bag and ros2cli stand alone
                 "robofish_ros.ros2cli.planted -> robofish_ros.files.atomic",
                 "robofish_ros.apps.swim -> robofish_ros.apps.train"):  # commands apart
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


def _importlinter_layers() -> list[set[str]]:
    """The layer contract of .importlinter, lowest layer first, each a set of sibling packages."""
    import configparser

    cp = configparser.ConfigParser()
    cp.read(ROOT / ".importlinter")
    rows = [r.strip() for r in cp["importlinter:contract:layers"]["layers"].splitlines() if r.strip()]
    return [{p.strip(" ()").removeprefix("robofish_ros.") for p in r.split("|")} for r in reversed(rows)]


def test_docs_layout_states_the_layer_order_of_the_contract_and_every_package():
    import re

    text = (ROOT / "docs" / "layout.md").read_text()
    order = text.split("\n\n", 2)[1].split(", enforced")[0]  # the paragraph under the title, up to its clause
    stated = [set(re.findall(r"`(\w+)`", part)) for part in order.split("→")]
    assert stated == _importlinter_layers(), (stated, _importlinter_layers())
    packages = {p.name for p in (ROOT / "robofish_ros").iterdir() if (p / "__init__.py").is_file()} - {"policies"}
    tree = text.split("```", 2)[1]
    assert all(f"  {p}/" in tree for p in packages), sorted(p for p in packages if f"  {p}/" not in tree)


def test_the_code_and_docs_speak_of_the_project_not_of_issues():
    """No module, config file, script, page or test names a tracker's issue number: say what the thing is."""
    import re

    cite = re.compile(r"\b[Ii]ssues? ?#?\d+|\b[Ii]ssue-\d+")
    here = Path(__file__).resolve()
    files = [*ROOT.glob("robofish_ros/**/*.py"), *ROOT.glob("config/*.yaml"), *ROOT.glob("scripts/*"),
             *ROOT.glob("docs/*.md"), ROOT / "README.md", ROOT / "mutmut_config.py", *ROOT.glob("reports/*.md"), *ROOT.glob("reports/*.json"), *ROOT.glob("test/*.py")]
    found = [f"{p.relative_to(ROOT)}:{i}" for p in files if p.is_file() and p.resolve() != here
             for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1) if cite.search(line)]
    assert not found, found[:20]
