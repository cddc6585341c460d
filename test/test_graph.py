"""The node graph end to end: every node in its own process on an isolated domain.

* equivalence: on the same protocol and seed, the states recorded in the bag equal the in-process
  task's at every control step to 1e-9, and bag-eval's metrics equal evaluate's (target, circle,
  rect, constant, gust, and the no-CPG baseline through the servo mode of the CPG node);
* namespaces and many fish: four stacks in one ROS domain under four namespaces, one of them
  two fish in one world, hear nothing of each other and each gives the in-process numbers;
* composed: the fourth stack runs every node in one process (--composed): equal to in-process on
  every protocol, and the same messages on every topic of the loop as the first stack's; the
  second runs composed with the recorder in a process of its own (--apart recorder);
* supervision: a node killed with SIGKILL makes run_stack exit non-zero within 5 s naming it, and
  the bag stays readable;
* the README's by-hand recipe from config/graph.yaml; run_stack's refusals before any node starts.
  (A params file changed at run time, `ros2 topic echo` of /odom and Ctrl-C of an idle stack:
  test_interop.py, on its idle stack.)
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from graph_domains import fresh_domain

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def graph_env() -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = fresh_domain()
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def inprocess(protocol: str, policy: str | None, n: int):
    """States (reset + every step) and the evaluate summary of the first n episodes, in-process."""
    from robofish_ros.control import default_policy_spec, load_policy
    from robofish_ros.core.protocols import build
    from robofish_ros.core.tasks import BatchTask
    from robofish_ros.evaluation.runner import run, summarize

    proto = build(protocol, 0).head(n)
    spec = policy or default_policy_spec(proto.task)
    pol = load_policy(spec, task=proto.task)
    task = BatchTask(proto.task, n, direct=pol.direct, episode_time=proto.time_limit, frequency=pol.frequency)
    for i, (sc, seed) in enumerate(zip(proto.scenarios, proto.noise_seeds)):
        task.reset_one(i, seed=seed, scenario=sc)
    obs, info = task.reset_obs(np.arange(n))
    pol.reset(n)
    states = [[task.S[i].copy()] for i in range(n)]
    alive = np.ones(n, bool)
    for _ in range(task.max_steps):
        obs, _, term, trunc, info = task.step(pol.act(obs, info))
        for i in np.flatnonzero(alive):
            states[i].append(task.S[i].copy())
        alive &= ~(term | trunc)
        if not alive.any():
            break
    summary = summarize(run(load_policy(spec, task=proto.task), proto))
    return [np.array(s) for s in states], summary


def assert_same(got, want, key):
    """Recursive equality of a JSON value (NaN arrives as null) with a summary value, floats to 1e-9."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) >= set(want), key
        for k in want:
            assert_same(got[k], want[k], f"{key}.{k}")
    elif isinstance(want, (list, tuple)):
        assert len(got) == len(want), key
        for i, (g, w) in enumerate(zip(got, want)):
            assert_same(g, w, f"{key}[{i}]")
    elif isinstance(want, float) and not math.isfinite(want):
        assert got is None, key
    elif isinstance(want, (int, float)) and not isinstance(want, bool):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12), key
    else:
        assert got == want, key


KAPPA_POLICY = str(ROOT / "reports" / "seed-policies" / "still-water" / "td3-kappa-s0.safetensors")
# Four stacks at once in ONE domain, each in a namespace of its own: the first runs the first
# episode(s) of every protocol after one another; the second the no-CPG baseline (the CPG node as
# the servo), composed with the recorder in a process of its own; the third the same target episodes as the first, as two fish in one world; the fourth
# the first's episodes with every node in one process (--composed).
MULTI = {"target": 2, "circle": 2, "rect": 2, "constant": 2, "gust": 2, "target-hard": 2,
         "target-current": 2}  # target-hard: its own 22 s limit; target-current: the current source follows each episode
STACKS = {"multi": ["--namespace", "multi", "--protocol", ",".join(MULTI), "--episodes", "2"],
          "nocpg": ["--namespace", "nocpg", "--episodes", "1", "--policy", "builtin:td3nocpg-target",
                    "--composed", "--apart", "recorder"],
          "school": ["--namespace", "school", "--fish", "2", "--episodes", "2"],
          "composed": ["--namespace", "composed", "--composed", "--protocol", ",".join(MULTI), "--episodes", "2"]}


@pytest.fixture(scope="module")
def stacks(tmp_path_factory):
    """The four runs at once, on one domain: {name: (exit code, stderr, json)}."""
    tmp = tmp_path_factory.mktemp("graph")
    env = graph_env()
    procs = {name: subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--out", str(tmp / name),
                                     "--json", *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True)
             for name, args in STACKS.items()}
    out = {}
    try:
        for name, p in procs.items():
            o, e = p.communicate(timeout=400)
            out[name] = (p.returncode, e, json.loads(o.strip().splitlines()[-1]) if o.strip() else {})
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    return out


def _check_equivalence(bag, protocol, policy, n, summary):
    from robofish_ros.apps.bag_eval import read_bag, states_of

    ref_states, ref = inprocess(protocol, policy, n)
    eps = [e for e in read_bag(bag)["episodes"] if e["start"]["protocol"] == protocol]
    assert len(eps) == n
    for i, ep in enumerate(eps):
        S = states_of(ep)["S"]
        assert S.shape == ref_states[i].shape, (S.shape, ref_states[i].shape)
        err = np.abs(S - ref_states[i]).max()
        assert err <= 1e-9, f"{protocol} episode {i}: max |graph - in-process| = {err:g}"
    # every metric of bag-eval equals evaluate's (same keys, same numbers)
    for k, v in ref.items():
        if k not in ("policy", "protocol"):
            assert k in summary, k
            assert_same(summary[k], v, f"{protocol}.{k}")


@pytest.mark.timeout(500)
@pytest.mark.parametrize("protocol", list(MULTI))
def test_graph_equals_inprocess(stacks, protocol):
    rc, err, s = stacks["multi"]
    assert rc == 0, err[-3000:]
    _check_equivalence(s["bag"], protocol, None, MULTI[protocol], s["protocols"][protocol])
    assert Path(s["run_folder"], f"trajectories-{protocol}.png").stat().st_size > 10_000


@pytest.mark.timeout(500)
@pytest.mark.parametrize("protocol", list(MULTI))
def test_composed_graph_equals_inprocess(stacks, protocol):
    rc, err, s = stacks["composed"]
    assert rc == 0, err[-3000:]
    _check_equivalence(s["bag"], protocol, None, MULTI[protocol], s["protocols"][protocol])


def _events(reprs: list[str]) -> list[tuple]:
    """(event, protocol, episode, outcome) of each episode event, once (from the messages' reprs)."""
    import re

    out = []
    for text in reprs:
        ev = json.loads(re.search(r"data='(.*)', __msgtype__", text).group(1))
        key = (ev["event"], ev.get("protocol"), ev.get("episode"), ev.get("outcome"))
        if key not in out:
            out.append(key)
    return out


LOOP_TOPICS = ("odom", "fish/state", "joint_states", "cpg/state", "cpg/stage_commands", "cpg/modulation", "scan",
               "current", "current/forecast", "episode/tick", "episode/event", "goal_pose", "obstacles", "path")


@pytest.mark.timeout(500)
def test_composed_graph_sends_what_separate_processes_send(stacks):
    """The same topics with the same types, the same messages on every topic of the loop, and each node's
    log in a file of its own as a node in a process of its own writes it."""
    from robofish_ros.bag import open_bag

    got = {}
    for name in ("multi", "composed"):
        rc, err, s = stacks[name]
        assert rc == 0, err[-3000:]
        with open_bag(s["bag"]) as b:
            types = {t.removeprefix(f"/{name}/"): info.type for t, info in b.info.topics.items()}
            # every field of every message; the frames carry the stack's namespace (composed/base_link)
            data = {t: [repr(m).replace(f"'{name}/", "'NS/") for _, _, m in b.messages([f"/{name}/{t}"])]
                    for t in LOOP_TOPICS}
        got[name] = (types, data, Path(s["run_folder"]) / "logs")
    (t_sep, d_sep, logs_sep), (t_com, d_com, logs_com) = got["multi"], got["composed"]
    assert t_com == t_sep
    for topic in LOOP_TOPICS:
        if topic == "episode/event":  # they carry the run's id and wall times; a start is repeated when its
            # acknowledgements are late (a loaded machine): the same events, once each, in the same order
            assert _events(d_com[topic]) == _events(d_sep[topic])
        elif topic == "goal_pose":  # stamped with each episode's start
            assert len(d_com[topic]) == len(d_sep[topic]), topic
        else:
            assert d_com[topic] == d_sep[topic], topic
    assert {p.name for p in logs_com.glob("*.log")} == {p.name for p in logs_sep.glob("*.log")} | {"composed.log"}
    assert "closed bag" in (logs_com / "recorder.log").read_text()
    assert "episode(s) done" in (logs_com / "episode_manager.log").read_text()


@pytest.mark.timeout(500)
def test_no_cpg_baseline_through_the_servo_equals_inprocess(stacks):
    rc, err, s = stacks["nocpg"]
    assert rc == 0, err[-3000:]
    _check_equivalence(s["bag"], "target", "builtin:td3nocpg-target", 1, s)
    # composed but the recorder: the recorder's log is its own process's, the composed one holds the rest
    logs = Path(s["run_folder"]) / "logs"
    composed = (logs / "composed.log").read_text()
    assert "episode(s) done" in composed and "recorder]" not in composed and "closed bag" not in composed
    assert "closed bag" in (logs / "recorder.log").read_text()


@pytest.mark.slow  # ~15 s; every protocol's equality: the stacks above
@pytest.mark.timeout(300)
def test_a_policy_that_sets_kappa_on_the_target_task_equals_inprocess(tmp_path):
    """td3-kappa's policy also sets kappa on the target task: the policy node modulates as the task does.
    A stack of its own, after the four (a fifth at once overloads two cores)."""
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--out", str(tmp_path / "kappa"),
                        "--json", "--episodes", "1", "--policy", KAPPA_POLICY], env=graph_env(), capture_output=True,
                       text=True, timeout=280)
    assert p.returncode == 0, p.stderr[-3000:]
    s = json.loads(p.stdout.strip().splitlines()[-1])
    _check_equivalence(s["bag"], "target", KAPPA_POLICY, 1, s)


@pytest.mark.timeout(500)
def test_two_fish_in_one_world_equal_the_episodes_run_one_by_one(stacks):
    """--fish 2: episodes 0 and 1 at once, one per fish; each equals the in-process episode and the
    first stack's (one fish) metrics exactly; the bag holds /tf of both fish in the shared world."""
    from robofish_ros.bag import open_bag

    rc, err, s = stacks["school"]
    assert rc == 0, err[-3000:]
    _check_equivalence(s["bag"], "target", None, 2, s)
    alone = stacks["multi"][2]["protocols"]["target"]["episode_metrics"]
    assert [m["fish"] for m in s["episode_metrics"]] == ["/school/fish1", "/school/fish2"]
    for got, want in zip(s["episode_metrics"], alone):
        for k, v in want.items():
            if k != "fish":
                assert_same(got[k], v, f"episode {want['episode']}.{k}")
    with open_bag(s["bag"]) as b:
        frames = {(t.header.frame_id, t.child_frame_id) for _, _, m in b.messages(["/tf"]) for t in m.transforms}
        odom_frames = {m.child_frame_id for _, _, m in b.messages(["/school/fish1/odom", "/school/fish2/odom"])}
    assert frames == {("world", "school/fish1/base_link"), ("world", "school/fish2/base_link")}
    assert odom_frames == {"school/fish1/base_link", "school/fish2/base_link"}


@pytest.mark.timeout(500)
def test_stacks_in_one_domain_do_not_hear_each_other(stacks):
    """Each bag holds only its own namespace's topics (and the global ones), its own run's episodes,
    and exactly one odometry message per state of its own episodes."""
    from robofish_ros.apps.bag_eval import fish_namespaces
    from robofish_ros.bag import open_bag

    runs = []
    for name, (rc, err, s) in stacks.items():
        assert rc == 0, err[-2000:]
        with open_bag(s["bag"]) as b:
            topics = set(b.info.topics)
            spaces = fish_namespaces(topics)
            ids = {json.loads(m.data).get("run") for _, _, m in b.messages([ns + "episode/event" for ns in spaces])}
            n_odom = sum(1 for _ in b.raw_messages([ns + "odom" for ns in spaces]))
        assert spaces == ([f"/{name}/fish1/", f"/{name}/fish2/"] if name == "school" else [f"/{name}/"])
        strangers = {t for t in topics if not t.startswith(f"/{name}/")} - {"/clock", "/tf", "/diagnostics"}
        assert not strangers, strangers
        assert len(ids) == 1, ids
        runs.append((ids.pop(), n_odom, s))
    assert len({r[0] for r in runs}) == len(runs)
    # every odometry message in a bag belongs to its own episodes: one per state of each of its episodes
    for _, n_odom, s in runs:
        summaries = s["protocols"].values() if "protocols" in s else [s]
        states = sum(m["end_time_s"] / 0.1 + 1 for sm in summaries for m in sm["episode_metrics"])
        assert n_odom == round(states)


def _children(pid: int) -> dict[str, int]:
    import psutil

    out = {}
    try:
        kids = psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return out
    for c in kids:
        try:
            cmd = " ".join(c.cmdline())
        except psutil.Error:
            continue
        for name in ("fish_dynamics", "cpg", "current_source", "range_sensor", "policy", "episode_manager",
                     "recorder"):
            if f"robofish_ros.nodes.{name} " in cmd + " ":
                out[name] = c.pid
    return out


def _restore_sigint():  # a background job of a non-interactive shell hands its children SIGINT ignored
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _stack_past_its_first_episode(out: Path, *args: str) -> subprocess.Popen:
    """run_stack with 50 target episodes (and ``args``), once its first episode has finished (its line in the
    episode table); killed if that does not come within 60 s."""
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--out", str(out), *args,
                             "--episodes", "50"], env=graph_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_restore_sigint)
    deadline = time.monotonic() + 60
    line = ""
    while time.monotonic() < deadline and not any(w in line for w in ("success", "timeout")) and proc.poll() is None:
        line = proc.stdout.readline()
    if not ("success" in line or "timeout" in line):
        proc.kill()
        raise AssertionError(f"no first episode within 60 s: {proc.communicate()[1][-2000:]}")
    return proc


@pytest.mark.timeout(120)
def test_killed_node_stops_the_run_naming_it(tmp_path):
    from robofish_ros.apps.bag_eval import read_bag

    out = tmp_path / "run"
    proc = _stack_past_its_first_episode(out)
    try:
        time.sleep(0.5)
        pid = _children(proc.pid)["cpg"]
        os.kill(pid, signal.SIGKILL)
        t0 = time.monotonic()
        rest, err = proc.communicate(timeout=60)  # the bound asserted below: stop, bag check, bag-eval
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode not in (0, None)
    assert "node cpg was killed by signal 9" in err, err[-2000:]
    stopped = float(err.split("every node stopped ")[1].split(" s")[0])
    assert stopped < 5.0, f"the nodes took {stopped:.1f} s to stop"
    assert took < 60.0, f"run_stack took {took:.1f} s to exit (stop, bag check, bag-eval)"
    data = read_bag(out / "bag")  # readable, holds the episodes finished before the kill
    assert data["started"] >= 1 and len(data["episodes"]) >= 1
    assert not _children(proc.pid)


@pytest.mark.timeout(120)
def test_ctrl_c_leaves_a_bag_with_every_tick_the_manager_sent(tmp_path):
    """Ctrl-C mid-run of `--composed --apart recorder`: the supervisor stops the composed process before the
    recorder, and every node waits for its readers' acknowledgements after a signal as after a finished run,
    so the bag holds every tick the manager sent (its log states the count; the bag is read with the mcap
    library, not the project's reader). Stopping the recorder first loses the periods the loop runs meanwhile."""
    from mcap.reader import make_reader

    out = tmp_path / "run"
    proc = _stack_past_its_first_episode(out, "--composed", "--apart", "recorder")
    try:
        time.sleep(1.0)  # well into the next episodes
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "interrupted; nodes stopped, bag finalised" in err, err[-2000:]
    said = [ln for ln in (out / "logs" / "episode_manager.log").read_text().splitlines() if "interrupted in phase" in ln]
    # (between two episodes the manager waits for its nodes' acknowledgements: phase ack)
    found = [re.search(r"interrupted in phase (run|ack): (\d+) ticks sent; fish /: episode \d+", ln) for ln in said]
    assert len(said) == 1 and found[0], said
    ticks = int(found[0].group(2))
    (bag_file,) = (out / "bag").glob("*.mcap")
    with open(bag_file, "rb") as f:
        in_bag = sum(1 for _, channel, _ in make_reader(f).iter_messages(topics=["/episode/tick"]))
    assert ticks > 100 and in_bag == ticks, (in_bag, ticks)  # (past the first episode: 130-odd ticks)


@pytest.mark.timeout(120)
def test_nodes_do_not_outlive_a_killed_supervisor(tmp_path):
    """run_stack killed with SIGKILL (no chance to stop anything): every node it started gets SIGTERM
    from the kernel (PR_SET_PDEATHSIG) and exits; none runs on alone on the domain."""
    import psutil

    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--out", str(tmp_path / "run"),
                             "--idle"], env=graph_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids = {}
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(kids) < 7:
            kids = _children(proc.pid)
            time.sleep(0.2)
        assert len(kids) == 7, kids
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        gone_by = time.monotonic() + 20
        alive = dict(kids)
        while alive and time.monotonic() < gone_by:
            alive = {n: pid for n, pid in alive.items() if psutil.pid_exists(pid) and
                     psutil.Process(pid).status() != psutil.STATUS_ZOMBIE}
            time.sleep(0.2)
        assert not alive, f"still running after the supervisor's SIGKILL: {alive}"
    finally:
        for pid in kids.values():  # whatever the kernel did not stop (a failing run) stops here
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if proc.poll() is None:
            proc.kill()


@pytest.mark.timeout(200)
def test_nodes_by_hand_from_config_graph_yaml(tmp_path):
    """The README's by-hand recipe: every node from `ros2 run` with config/graph.yaml, one episode."""
    env = graph_env()
    ros2 = str(BIN / "ros2")
    params = ["--ros-args", "--params-file", str(ROOT / "config" / "graph.yaml")]
    logs = {n: open(tmp_path / f"{n}.log", "w") for n in ("fish_dynamics", "cpg", "current_source", "range_sensor",
                                                          "policy", "recorder")}
    procs = {n: subprocess.Popen([ros2, "run", "robofish_ros", n, *params], env=env, stdout=logs[n],
                                 stderr=subprocess.STDOUT)
             for n in ("fish_dynamics", "cpg", "current_source", "range_sensor", "policy")}
    procs["recorder"] = subprocess.Popen([ros2, "run", "robofish_ros", "recorder", *params, "-p",
                                          f"bag:={tmp_path / 'bag'}"], env=env, stdout=logs["recorder"],
                                         stderr=subprocess.STDOUT)

    def log_of(n):
        return f"{n}'s log:\n" + (tmp_path / f"{n}.log").read_text()[-3000:]

    try:
        mgr = subprocess.run([ros2, "run", "robofish_ros", "episode_manager", *params, "-p", "episodes:=1"],
                             env=env, capture_output=True, text=True, timeout=90)
        assert mgr.returncode == 0, mgr.stdout[-2000:] + mgr.stderr[-2000:]
        assert "1 episode(s) done" in mgr.stdout + mgr.stderr
        # they leave on the manager's 'done', each once its readers have acknowledged what it sent (5 s at
        # most); one deadline for all, long enough for a loaded 2-core machine (a fresh-clone run once saw the
        # policy still there 20 s after the range sensor had left, with no log to say why)
        deadline = time.monotonic() + 60
        for n in ("fish_dynamics", "cpg", "current_source", "range_sensor", "policy"):
            try:
                code = procs[n].wait(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                raise AssertionError(f"{n} still running 60 s after the manager's done; " + log_of(n)) from None
            assert code == 0, log_of(n)
        procs["recorder"].send_signal(signal.SIGINT)
        assert procs["recorder"].wait(timeout=20) == 0, log_of("recorder")
    finally:
        for f in logs.values():
            f.close()
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    from robofish_ros.bag import check_bag

    assert check_bag(tmp_path / "bag").message_count > 100


@pytest.mark.timeout(60)
def test_run_stack_refuses_before_any_node_starts(tmp_path, capfd):
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "mine.txt").write_text("a user's file")
    cases = [(["--policy", "builtin:td3-station", "--protocol", "target"], "trained for task 'station'"),
             (["--protocol", "circle,nonsense"], "unknown protocol"),
             (["--out", str(busy)], "already exists"),
             (["--episodes", "0"], "must be a whole number in [1, 100000]"),
             (["--real-time-factor", "5000"], "must be a number in (0, 1000]"),
             (["--fish", "0"], "must be a whole number in [1, 16]"),
             (["--namespace", "9lives"], "must be a ROS namespace"),
             (["--set", "cpg.lambda_limit"], "NODE.PARAM=VALUE"),
             (["--apart", "recorder"], "--apart recorder needs --composed"),
             (["--composed", "--apart", "policy"], "invalid choice: 'policy'"),
             (["--composed", "--apart", "foxglove_bridge"], "--apart foxglove_bridge needs --foxglove")]
    # the script as a person runs it, once; the other cases through its main() in this process (the same
    # code path, without paying a Python start-up per case)
    args, words = cases[0]
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--json", *args], env=graph_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (args, r.stdout, r.stderr)
    assert words in r.stdout + r.stderr, (args, r.stdout[-500:], r.stderr[-500:])
    assert "ROS_DOMAIN_ID=" not in r.stdout  # no graph was started
    from robofish_ros.apps.run_stack import main

    for args, words in cases[1:]:
        try:
            code = main(["--json", *args])
        except SystemExit as e:  # argparse's refusals
            code = e.code
        out, err = capfd.readouterr()
        assert code == 2, (args, out, err)
        assert words in out + err, (args, out[-500:], err[-500:])
        assert "ROS_DOMAIN_ID=" not in out  # no graph was started
    assert [p.name for p in busy.iterdir()] == ["mine.txt"]
