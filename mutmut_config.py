"""mutmut 2.x hooks: a fast test subset per mutated module, and the scope inside the agents.

``mutmut run`` (configured in setup.cfg ``[mutmut]``) imports this file from the repository root.
Each mutant runs only the tests that exercise its module (``RUNNERS``); in ``learning/td3.py`` and
``learning/ppo.py`` only the replay storage, the TD target and the rollout / bootstrapping code
are mutated (``SCOPE``), the rest of those files (networks, persistence) is skipped. The numbers
and the command are in docs/testing.md.
"""

from __future__ import annotations

import ast
import os
import sys
import zlib

# pytest-timeout loaded explicitly (scripts/mutation.sh turns plugin autoloading off): a mutant that makes a
# test loop for ever fails in 120 s instead of costing mutmut's 10x-baseline time-out
# pytest run through pytest.main so that every failing exit status reads as 1: mutmut 2.x kills a mutant
# only on exit status 1, and counted a mutant that breaks the import of a test module (a collection
# error, status 2) as a survivor
PYTEST = (f"{sys.executable} -c 'import sys, pytest; sys.exit(1 if pytest.main() else 0)'"
          " -x -q -p no:cacheprovider --no-header -p pytest_timeout --timeout=120")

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
    # the config schema, the run folders, the training settings. These tests need no
    # conftest fixture, and --noconftest skips the session's numba warm-up (seconds per mutant on 2 cores)
    "robofish_ros/core/config_schema.py": "--noconftest test/test_config_schema.py test/test_config_cli.py::test_a_typo_in_a_config_file_is_refused"
                                          " test/test_config_cli.py::test_override_runs_the_schema_and_its_cross_checks"
                                          " test/test_reliability.py::test_every_config_key_has_a_rule_and_the_shipped_values_pass"
                                          " test/test_reliability.py::test_every_config_key_refuses_a_value_outside_its_range"
                                          " test/test_reliability.py::test_a_negative_episode_count_in_protocols_yaml_is_refused"
                                          " test/test_reliability.py::test_sector_counts_must_add_up_to_the_target_episodes",
    "robofish_ros/core/config.py": "--noconftest test/test_config_schema.py test/test_config_cli.py::test_every_config_entry_has_unit_and_why"
                                   " test/test_config_cli.py::test_bad_config_names_the_key"
                                   " test/test_config_cli.py::test_a_typo_in_a_config_file_is_refused"
                                   " test/test_config_cli.py::test_every_shipped_config_loads"
                                   " test/test_config_cli.py::test_override_runs_the_schema_and_its_cross_checks"
                                   " test/test_config_cli.py::test_missing_key_and_bad_yaml",
    # the cross-process lock tests of test_reliability.py import torch (through cli): seconds per mutant
    "robofish_ros/files/": "--noconftest test/test_files.py",
    "robofish_ros/learning/config.py": "--noconftest test/test_setting_ranges.py test/test_flag_ranges.py"
                                       " test/test_train_settings.py",
    # the training loop's settings check, selection rule, stop-at-score and the refusals (test_selection's
    # trainer runs a few seconds of TD3 per mutant; the resume round trip is left to the suite)
    "robofish_ros/learning/train.py": "--noconftest test/test_train_settings.py test/test_selection.py test/test_flag_ranges.py"
                                      " test/test_train_currents.py::test_bad_training_currents_are_refused_in_one_line"
                                      " test/test_training.py::test_resume_without_checkpoint_is_refused"
                                      " test/test_training.py::test_train_refuses_bad_arguments",
    # the command line's flag types (each range declared once, learning/config.RANGES), its parser and its errors
    "robofish_ros/cli.py": "--noconftest test/test_flag_ranges.py test/test_cli_flags.py"
                           " test/test_reliability.py::test_errors_under_json_are_one_object"
                           " test/test_reliability.py::test_flags_out_of_range_are_refused_with_the_range"
                           " test/test_reliability.py::test_unclear_messages_are_clear",
    # the episode manager's pure scheduler (no graph: the tests drive it with hand-made states and acknowledgements),
    # the plant interface's state estimator, and the commands sampled from the CPG's periods
    "robofish_ros/nodes/schedule.py": "--noconftest test/test_schedule.py",
    "robofish_ros/core/estimator.py": "--noconftest test/test_plant.py -k 'not graph and not flags'",
    # which node a stalled loop waits on (pure), and the typed results file's checks
    "robofish_ros/nodes/graph_health.py": "--noconftest test/test_schedule.py -k 'stall or absolute'",
    "robofish_ros/evaluation/results_schema.py": "--noconftest test/test_results_schema.py -k 'not render_only and not report_writes'",
    # the Agent protocol's one dispatch, and the policies of an agent (validation, shipping, loading)
    "robofish_ros/learning/agent.py": "--noconftest test/test_agent_protocol.py test/test_training.py::test_train_refuses_bad_arguments",
    # the CDR the loop's messages are written as and read from (against rclpy's own (de)serialiser), and the
    # obstacle slots a cast leaves out (against each fish alone)
    "robofish_ros/nodes/wire.py": "--noconftest test/test_wire.py",
    "robofish_ros/core/obstacles.py": "--noconftest test/test_sensor.py",
    "robofish_ros/apps/graph_runs.py": "--noconftest test/test_cpu_window.py",
    "robofish_ros/learning/policies.py": "--noconftest test/test_agent_protocol.py test/test_td3.py::test_the_deployed_actor_is_validated_and_shipped"
                                         " test/test_training.py::test_ppo_save_load_round_trip_and_refusals"
                                         " test/test_training.py::test_policy_file_errors test/test_training.py::test_numpy_actor_matches_torch",
}

# file -> the functions (``Class.method`` or ``function``) whose lines are mutated; files not
# listed are mutated whole
SCOPE = {
    "robofish_ros/learning/td3.py": ("ReplayBuffer.", "NStep.", "Stack.", "TD3.update", "TD3.learn", "TD3.sample",
                                     "TD3.keep", "TD3._critics", "TD3.predict", "_kept_adam"),
    "robofish_ros/learning/ppo.py": ("PPO.learn",),
    # the rule kinds and the functions that apply them; the RULES table itself (≈ 500 mutants of bounds,
    # each caught only by a test that restates the bound) is not mutated
    "robofish_ros/core/config_schema.py": ("_fmt", "_number", "Num.", "Int.", "Pair.", "Vec.", "Row.", "Rows.", "leaves",
                                           "rule_for", "_children", "unknown", "problems"),
    # the Range class and DDPG's derivation; the defaults and the RANGES table are settings, not logic
    "robofish_ros/learning/config.py": ("_g", "Range.", "TD3Config.ddpg", "setting", "_declared"),
    # the pure diagnosis of a stall and the names it compares; the GraphHealth class asks a live graph
    "robofish_ros/nodes/graph_health.py": ("stalled_node", "absolute"),
    # the settings check, the selection rule, the stop step, the agent's settings
    # the flag types, the parser's marks of given flags, the error path; each command's add_argument lines are
    # declarations (their help texts and defaults), checked where a test reads them
    "robofish_ros/cli.py": ("_Parser.", "_mark", "_Store.", "_StoreTrue.", "_flag", "_number", "_seed", "_seed_list",
                            "_count", "_floats", "_out_dir", "_out_file", "_error"),
    "robofish_ros/nodes/wire.py": ("CdrWriter.", "timed_array_cdr", "odometry_cdr", "joint_state_cdr", "laser_scan_cdr",
                                   "marker_cdr", "odometry_fields", "float64_multi_array", "clock_cdr",
                                   "diagnostic_array_cdr", "twist_stamped_cdr"),
    # bench graph's CPU window (the runs themselves start a graph)
    "robofish_ros/apps/graph_runs.py": ("CpuWindow.",),
    "robofish_ros/core/obstacles.py": ("used_slots", "raycast"),
    "robofish_ros/learning/train.py": ("validate", "check_device", "td3_config", "Selection.", "_StopAtScore.",
                                       "_max_transitions"),
}

# a narrower run for one piece of a file (its functions and its tests), e.g. the n-step returns:
#   MUTMUT_SCOPE=NStep. MUTMUT_TESTS="test/test_agent_mechanics.py -k n_step" bash scripts/mutation.sh --paths ...
if os.environ.get("MUTMUT_SCOPE"):
    SCOPE = {f: tuple(os.environ["MUTMUT_SCOPE"].split(",")) for f in SCOPE}
if os.environ.get("MUTMUT_TESTS"):
    RUNNERS = {f: os.environ["MUTMUT_TESTS"] for f in RUNNERS}

# file -> {(source line, stripped; mutmut's index of the mutation in that line): why no test can tell the
# mutant from the code}; scripts/mutation.sh counts such survivors as equivalent, apart from the others
_NUMBER_TEXT = "_number's message is never shown: each caller catches its _Bad and raises its own 'must be ...'"
_NO_GPU = ("reached only with a CUDA device present: this machine and CI have none (not equivalent: untestable "
           "here; test_train_settings.test_devices checks it on a machine with GPUs)")

_FLUSH = ("flush=False: the command returns and the process exits next, which flushes both streams; the order of "
          "lines across stdout and stderr (two pipes) is not defined either way")

_SET_AT_BEGIN = "Lane.clear's starting value, overwritten when the lane's episode begins before anything reads it"
EQUIVALENT: dict[str, dict[tuple[str, int], str]] = {
    "robofish_ros/nodes/wire.py": {
        ("head = _TIMED_HEADS.get(key)", 0): "the cache of a layout's head: without it each call writes the same "
                                             "head again (only slower)",
        ("return head + struct.pack(\"<I\", len(data)) + bytes(-len(head) % 8) + data.tobytes()", 3):
            "a head is a whole number of 4-byte words (the encapsulation, u32s and 4-aligned strings' ends padded by "
            "the u32 after them), so len(head) % 8 is 0 or 4 and -len % 8 equals +len % 8",
        ("self.b += bytes(-(len(self.b) - 4) % n)", 3): "len - 4 and len + 4 differ by 8: the same padding for every "
                                                       "alignment CDR asks for (4 and 8)",
        ("if n_dim > max(0, len(b) - 12) // 16:", 1): "max(1, x) // 16 and max(0, x) // 16 are both 0 wherever the two "
                                                      "maxima differ (x <= 0)",
        ("if n_dim > max(0, len(b) - 12) // 16:", 4): "a whole number n exceeds x // 16 exactly when it exceeds x / 16",
    },
    "robofish_ros/core/obstacles.py": {
        ("if not (circles.shape[1] or rects.shape[1]):  # open water: every ray reads the range", 1):
            "a shape's size (3 or 5) is never 0: the cast goes on through the empty slot arrays to the same ranges "
            "(the test is a shortcut only)",
        ("if not (circles.shape[1] or rects.shape[1]):  # open water: every ray reads the range", 2):
            "a shape's size (3 or 5) is never 0: the cast goes on through the empty slot arrays to the same ranges "
            "(the test is a shortcut only)",
        ("hi_x = np.where(par_x, np.where(inx, np.inf, -np.inf), np.maximum(t1, t2))", 0):
            "a parallel ray outside the slab has lo_x = inf already, so no hit whatever hi_x is",
        ("hi_y = np.where(par_y, np.where(iny, np.inf, -np.inf), np.maximum(t3, t4))", 0):
            "a parallel ray outside the slab has lo_y = inf already, so no hit whatever hi_y is",
    },
    "robofish_ros/nodes/graph_health.py": {
        ("seen = {tp: seen.get(tp, -1) for tp in (common.TOPIC_FISH_STATE, common.TOPIC_CPG_STATE, common.TOPIC_SCAN,", 1):
            "-1 or -2 for a topic never heard: every period's key is >= 0, so any negative one reads as none",
    },
    "robofish_ros/nodes/schedule.py": {
        ("@dataclass(frozen=True)", 0): "nothing assigns to an Episode's fields: frozen only says so",
        ("self.scenario: dict = {}", 0): _SET_AT_BEGIN,
        ("self.held_goal = None  # the goal held since before the episode, which it starts with", 0): _SET_AT_BEGIN,
        ("self.wall0 = None", 0): "set by go() before any deadline or wall time reads it",
        ('lane.acks.add(ack.get("node", ""))', 1): "an acknowledgement without a node name adds a name no node "
                                                   "has, whatever the placeholder",
        ("lane.waiting_since = now", 0): "go() then ticks the lane, and tick() sets the same time",
        ("lane.tick_wall = None", 0): "cleared after its round trip is counted; the next tick sets it again "
                                      "before the next state can read it",
    },
    "robofish_ros/learning/agent.py": {
        ('StepCallback = Callable[..., "bool | None"]', 0): "a type alias for readers and type checkers: nothing "
                                                           "at run time reads it",
        ('StepCallback = Callable[..., "bool | None"]', 1): "a type alias for readers and type checkers: nothing "
                                                           "at run time reads it",
    },
    "robofish_ros/cli.py": {
        ('print(f"robofish {cmd}: error: {message}", file=sys.stderr, flush=True)', 1): _FLUSH,
        ('print(json.dumps({"error": message, "command": cmd, "exit_code": code, **(extra or {})}), flush=True)', 5):
            _FLUSH,
        ("break", 0): "_out_dir/_out_file stop at the first existing folder on the path; continue -> every parent "
                      "of an existing folder is a folder too, so checking them finds nothing more",
        ('self.register("action", "store", _Store)', 0): "no flag declares action='store' explicitly: every store flag "
                                                         "takes the default action, which the line above registers",
        ('self.register("action", "store", _Store)', 1): "no flag declares action='store' explicitly: every store flag "
                                                         "takes the default action, which the line above registers",
        ('print(json.dumps({"error": f"{self.prog}: {message}", "exit_code": 2}), flush=True)', 4):
            "argparse's error() exits the process right after this line (sys.exit flushes stdout); flush only orders "
            "it before the usage text on stderr, which no test can see through one capture",
    },
    "robofish_ros/learning/train.py": {
        ('idx = int(device.split(":")[1]) if ":" in device else 0', 4): _NO_GPU,
        ('idx = int(device.split(":")[1]) if ":" in device else 0', 5): _NO_GPU,
        ("if idx >= torch.cuda.device_count():", 0): _NO_GPU,
        ('f"(cuda:0 to cuda:{torch.cuda.device_count() - 1})")', 0): _NO_GPU,
        ('f"(cuda:0 to cuda:{torch.cuda.device_count() - 1})")', 1): _NO_GPU,
        ('f"(cuda:0 to cuda:{torch.cuda.device_count() - 1})")', 2): _NO_GPU,
    },
    "robofish_ros/core/config_schema.py": {
        ('raise _Bad("a number")', 0): _NUMBER_TEXT,
        ('raise _Bad("a finite number")', 0): _NUMBER_TEXT,
        ("near = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.5)", 0):
            "n=1 -> n=2: only near[0], the best match, is used, and it is the same whatever n",
        ('if ctl["period"] < dt or abs(round(ctl["period"] / dt) * dt - ctl["period"]) > 1e-9:', 8):
            "the tolerance 1e-9 -> 2e-9: it only absorbs the float rounding of period / dt (~1e-17); both refuse "
            "any period a person writes off the grid (0.1 + 1e-7 refused, 0.1 + 1e-12 accepted, tested)",
    },
    "robofish_ros/files/atomic.py": {
        ("m = os.umask(0)", 0): "the umask set for a moment to read the old one: any value reads the same old umask",
    },
    "robofish_ros/files/rundir.py": {
        ("data = json.dumps(json_safe(m), indent=2, allow_nan=False).encode()", 1):
            "json_safe has already turned every NaN and infinity into null, so allow_nan never sees one",
        ('self.status = "running"', 1): "claim() writes the 'running' manifest (write_manifest sets the status) "
                                        "before it returns the RunDir, so the initial value is never read",
        ("os.ftruncate(fd, 0)", 0): "truncating to 1 byte instead of 0 changes nothing: the holder line written "
                                    "next from offset 0 is longer than 1 byte",
        ('holder = ""', 0): "the initial text is always replaced by what pread read (empty or not); it would show only "
                            "if reading the held lock file failed",
    },
}

UNRECORDED = ".mutmut-unrecorded"  # one JSON line per mutant whose status mutmut's cache cannot hold


def _tolerate_unregistered_lines() -> None:
    """mutmut 2.x stores a mutant under its line's text; for a few lines (an f-string with a format spec,
    ``{hi:g}``, in cli.py; one line of learning/policies.py) the text it mutates is not the text it registered,
    and recording that one mutant's status raised ``ValueError: Attribute Mutant.line is required`` and ended
    the whole run, leaving every later mutant untested. Such a mutant's status goes to :data:`UNRECORDED`
    instead (scripts/mutation.sh counts it with the others)."""
    from mutmut import cache  # run_mutation_tests imports update_mutant_status from here when it starts

    if getattr(cache, "_robofish_tolerant", False):
        return
    record = cache.update_mutant_status

    def update(file_to_mutate, mutation_id, status, tests_hash):
        try:
            record(file_to_mutate=file_to_mutate, mutation_id=mutation_id, status=status, tests_hash=tests_hash)
        except ValueError:
            import json
            with open(UNRECORDED, "a") as out:
                out.write(json.dumps({"file": file_to_mutate, "line_number": mutation_id.line_number,
                                      "line": mutation_id.line, "index": mutation_id.index, "status": status}) + "\n")
    cache.update_mutant_status = update
    cache._robofish_tolerant = True


def init() -> None:
    """mutmut's hook, called once before the run (mutmut itself is imported by then)."""
    _tolerate_unregistered_lines()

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


def baseline_runner(paths: str = "") -> str:
    """Every mutated module's tests in one run (mutmut's baseline, which also sets its time-out).

    ``paths`` (scripts/mutation.sh --paths, comma separated) narrows it to those modules' runners; a
    ``--noconftest`` runner keeps it only if every runner chosen has it."""
    wanted = [p for p in paths.split(",") if p]
    chosen = [tests for prefix, tests in RUNNERS.items()
              if not wanted or any(w.startswith(prefix) or prefix.startswith(w) for w in wanted)] or list(RUNNERS.values())
    words = [w for tests in chosen for w in tests.split(" -k")[0].split()]
    flags = ["--noconftest"] if all("--noconftest" in tests for tests in chosen) else []
    files = sorted({w for w in words if not w.startswith("-")})
    return f"{PYTEST} {' '.join(flags + files)}"


def in_scope(path: str, line: int) -> bool:
    wanted = SCOPE.get(path)
    if wanted is None:
        return True
    return any(lo <= line <= hi and any(name == w or (w.endswith(".") and name.startswith(w)) for w in wanted)
               for lo, hi, name in _functions(path))


# MUTMUT_SAMPLE=N tests about one in-scope mutant in N, chosen by its place (line, index in the line), the
# rest skipped: a score within a time budget on 2 shared cores (docs/testing.md says which rows are sampled)
SAMPLE = int(os.environ.get("MUTMUT_SAMPLE", "1"))


def pre_mutation(context):
    path = os.path.relpath(context.filename)
    if not in_scope(path, context.current_line_index):
        context.skip = True
        return
    place = f"{context.mutation_id.line_number}:{context.mutation_id.index}".encode()
    if SAMPLE > 1 and zlib.crc32(place) % SAMPLE:
        context.skip = True
        return
    cmd = runner_for(path)
    if cmd is not None:
        context.config.test_command = cmd
