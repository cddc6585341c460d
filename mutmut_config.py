"""mutmut 2.x hooks: a fast test subset per mutated module, and the scope inside the agents.

``mutmut run`` (configured in setup.cfg ``[mutmut]``) imports this file from the repository root.
Each mutant runs only the tests that exercise its module (``RUNNERS``); in ``learning/td3.py`` and
``learning/ppo.py`` only the replay storage, the TD target and the rollout / bootstrapping code
are mutated (``SCOPE``), the rest of those files (networks, persistence) is skipped. The numbers
and the command are in docs/dev-notes-issue8.md.
"""

from __future__ import annotations

import ast
import os
import sys

# pytest-timeout loaded explicitly (scripts/mutation.sh turns plugin autoloading off): a mutant that makes a
# test loop for ever fails in 120 s instead of costing mutmut's 10x-baseline time-out
PYTEST = f"{sys.executable} -m pytest -x -q -p no:cacheprovider --no-header -p pytest_timeout --timeout=120"

# mutated file (prefix) -> the tests that run against each of its mutants
RUNNERS = {
    "robofish_ros/core/tasks.py": "test/test_rewards.py test/test_tasks.py test/test_vector_env.py",
    "robofish_ros/core/rewards.py": "test/test_rewards.py test/test_tasks.py",
    "robofish_ros/core/observation.py": "test/test_observation.py test/test_rewards.py test/test_tasks.py",
    "robofish_ros/core/modulation.py": "test/test_observation.py test/test_tasks.py",
    "robofish_ros/core/sensor.py": "test/test_sensor.py test/test_observation.py",
    "robofish_ros/envs/": "test/test_tasks.py test/test_vector_env.py test/test_multi_seed.py -k groups",
    "robofish_ros/learning/td3.py": "test/test_agent_mechanics.py test/test_multi_seed.py -k 'td3 or seed'",
    "robofish_ros/learning/ppo.py": "test/test_agent_mechanics.py -k ppo",
    "robofish_ros/evaluation/stats.py": "test/test_stats.py",
    "robofish_ros/evaluation/seeds.py": "test/test_seeds.py test/test_report_text.py -k 'summary or command or beyond'",
    "robofish_ros/control/policy.py": "test/test_control.py",
}

# file -> the functions (``Class.method`` or ``function``) whose lines are mutated; files not
# listed are mutated whole
SCOPE = {
    "robofish_ros/learning/td3.py": ("ReplayBuffer.", "NStep.", "Stack.", "TD3.update", "TD3.learn", "TD3.sample",
                                     "TD3.keep", "TD3._critics", "TD3.predict"),
    "robofish_ros/learning/ppo.py": ("PPO.learn",),
}

# a narrower run for one piece of a file (its functions and its tests), e.g. the n-step returns:
#   MUTMUT_SCOPE=NStep. MUTMUT_TESTS="test/test_agent_mechanics.py -k n_step" bash scripts/mutation.sh --paths ...
if os.environ.get("MUTMUT_SCOPE"):
    SCOPE = {f: tuple(os.environ["MUTMUT_SCOPE"].split(",")) for f in SCOPE}
if os.environ.get("MUTMUT_TESTS"):
    RUNNERS = {f: os.environ["MUTMUT_TESTS"] for f in RUNNERS}

_spans: dict[str, list[tuple[int, int, str]]] = {}


def _functions(path: str) -> list[tuple[int, int, str]]:
    """(first line, last line, qualified name) of every function in the file, 0-based lines."""
    if path not in _spans:
        tree = ast.parse(open(path).read())
        out = []

        def walk(node, prefix):
            for ch in ast.iter_child_nodes(node):
                if isinstance(ch, ast.ClassDef):
                    walk(ch, prefix + ch.name + ".")
                elif isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    first = min([ch.lineno] + [d.lineno for d in ch.decorator_list])
                    out.append((first - 1, ch.end_lineno - 1, prefix + ch.name))
                    walk(ch, prefix + ch.name + ".")
        walk(tree, "")
        _spans[path] = out
    return _spans[path]


def runner_for(path: str) -> str | None:
    for prefix, tests in RUNNERS.items():
        if path.startswith(prefix):
            return f"{PYTEST} {tests}"
    return None


def baseline_runner() -> str:
    """Every module's tests in one run (mutmut's baseline, which also sets its time-out)."""
    files = sorted({w for tests in RUNNERS.values() for w in tests.split(" -k")[0].split()})
    return f"{PYTEST} {' '.join(files)}"


def in_scope(path: str, line: int) -> bool:
    wanted = SCOPE.get(path)
    if wanted is None:
        return True
    return any(lo <= line <= hi and any(name == w or (w.endswith(".") and name.startswith(w)) for w in wanted)
               for lo, hi, name in _functions(path))


def pre_mutation(context):
    path = os.path.relpath(context.filename)
    if not in_scope(path, context.current_line_index):
        context.skip = True
        return
    cmd = runner_for(path)
    if cmd is not None:
        context.config.test_command = cmd
