"""Every command block of the README and docs/ runs as written.

A command block is a fenced block tagged ``bash`` (or ``sh``). Each one runs with bash, exactly as
a person pastes it, in a scratch folder that holds links to the checkout's ``.venv``, ``scripts``
and ``config`` (so what a block writes — bags, run folders — lands there), on a ROS domain of its
own with localhost discovery; it must exit 0 within its time. A block that cannot run in a test
says why in its first line, ``# not run by the tests: REASON``. The README's quick start is the
exception: its two commands are what CI and the fresh-clone trial run (the second is this suite).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
from pathlib import Path

import pytest

from graph_domains import fresh_domain

ROOT = Path(__file__).resolve().parents[1]
SKIP = "# not run by the tests:"
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def command_blocks():
    """(page, line, section, text) of every bash block."""
    out = []
    for page in PAGES:
        text = page.read_text()
        for m in re.finditer(r"^```(?:bash|sh)\n(.*?)^```", text, re.S | re.M):
            line = text[:m.start()].count("\n") + 1
            heads = re.findall(r"^#+ (.+)$", text[:m.start()], re.M)
            out.append((page.relative_to(ROOT), line, heads[-1] if heads else "", m.group(1)))
    return out


BLOCKS = command_blocks()


def _runnable(block) -> bool:
    page, _, section, text = block
    return not text.startswith(SKIP) and not (page.name == "README.md" and section == "Quick start")


def test_every_block_runs_or_says_why_not():
    assert any(_runnable(b) for b in BLOCKS)
    for page, line, _, text in BLOCKS:
        if text.startswith(SKIP):
            reason = text.splitlines()[0][len(SKIP):].strip()
            assert len(reason) > 10, f"{page}:{line}: say why the block cannot run in a test"


def test_quick_start_is_the_two_commands_ci_runs():
    quick = [b for b in BLOCKS if b[0].name == "README.md" and b[2] == "Quick start"]
    assert [b[3] for b in quick] == ["bash scripts/quickstart.sh\nbash scripts/test.sh\n"]
    assert "bash scripts/test.sh" in (ROOT / ".ci" / "run").read_text()


# blocks run only with the slow checks (page, section): each is minutes of the default suite's worker, and
# what it runs has a cheaper test of its own (evaluate, compare, run_stack and bag-eval of a protocol)
SLOW_BLOCKS = {("currents.md", "The protocol `target-current`")}


def _param(block):
    slow = (block[0].name, block[2]) in SLOW_BLOCKS
    return pytest.param(block, id=f"{block[0]}:{block[1]}", marks=[pytest.mark.slow] if slow else [])


def test_every_slow_block_is_a_block():
    assert SLOW_BLOCKS <= {(b[0].name, b[2]) for b in BLOCKS if _runnable(b)}


@pytest.mark.timeout(200)
@pytest.mark.parametrize("block", [_param(b) for b in BLOCKS if _runnable(b)])
def test_block_runs_as_written(block, tmp_path):
    page, line, _, text = block
    for name in (".venv", "scripts", "config"):
        (tmp_path / name).symlink_to(ROOT / name)
    env = dict(os.environ, ROS_DOMAIN_ID=fresh_domain(),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(["bash", "-e", "-c", text], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        out = "(timed out after 180 s)"
    finally:
        try:  # whatever the block left running in the background
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    assert proc.returncode == 0, f"{page}:{line} exited {proc.returncode}:\n{out[-3000:]}"
