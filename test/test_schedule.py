"""The episode manager's schedule without a graph (nodes/schedule.py, nodes/graph_health.stalled_node):
the in-process task plays the graph's part, and a recorder stands for the node's publishers. No
rclpy is imported; the wall clock is handed in."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from robofish_ros.control import load_policy
from robofish_ros.core import config, protocols
from robofish_ros.core.sim import FishModel
from robofish_ros.core.tasks import BatchTask, control_timing
from robofish_ros.nodes import STEPPING_NODES, common, wire
from robofish_ros.nodes.graph_health import stalled_node
from robofish_ros.nodes.schedule import CPG_STATE, FISH_STATE, Episode, Lane, Schedule

CFG = config.default()
MODEL = FishModel.from_config(CFG)
N_SUB, PERIOD, _ = control_timing(CFG, MODEL.dt)


class Recorder:
    """schedule.Outputs: what the node would publish, in order."""

    def __init__(self):
        self.calls, self.failures = [], []
        self.on_tick = None  # the graph's reply to a tick: (lane, t) -> None

    def announce(self, lane):
        self.calls.append(("announce", lane.name, lane.index))

    def send_start(self, lane):
        self.calls.append(("start", lane.name, dict(lane.start_ev)))

    def tick(self, lane, t):
        self.calls.append(("tick", lane.name, t))
        if self.on_tick is not None:
            self.on_tick(lane, t)

    def event(self, ev, lane):
        self.calls.append(("event", None if lane is None else lane.name, ev))

    def clock(self, ns, t):
        self.calls.append(("clock", ns, t))

    def display(self, lane):
        self.calls.append(("display", lane.name, lane.k))

    def fail(self, text):
        self.failures.append(text)

    def stalled(self, lane):
        return "policy stalled (test)"

    def events(self, kind):
        return [c[2] for c in self.calls if c[0] == "event" and c[2]["event"] == kind]


def episodes_of(name: str, n: int) -> list[Episode]:
    p = protocols.build(name, 0, CFG).head(n)
    return [Episode(i, p.task, sc, g, int(s), name, p.time_limit)
            for i, (sc, g, s) in enumerate(zip(p.scenarios, p.groups, p.noise_seeds))]


def make(episodes, fish=1, rtf=0.0, stall=10.0, display_every=0, out=None):
    out = out or Recorder()
    lanes = [Lane(f"fish{j}" if fish > 1 else "", f"/fish{j}", [f"/fish{j}/{n}" for n in STEPPING_NODES])
             for j in range(fish)]
    s = Schedule("run1", episodes, lanes, STEPPING_NODES, out, model=MODEL, n_sub=N_SUB, period=PERIOD,
                 max_steps_of=lambda limit: control_timing(CFG, MODEL.dt, limit)[2], direct=False,
                 real_time_factor=rtf, stall_timeout=stall, display_every=display_every,
                 goal_radius=CFG.num("tasks.success.goal_radius"),
                 collision_clearance=CFG.num("tasks.reward_obstacle.collision_clearance"),
                 half_width=CFG.num("fish.geometry.body_half_width"), start_fields={"seed": 0, "policy": ""})
    return s, out, lanes


def ack_all(s, lanes, now):
    for lane in lanes:
        if lane.episode is not None:
            for n in STEPPING_NODES:
                s.on_ack(lane, {"run": "run1", "episode": lane.index, "node": n}, now)


class Plant:
    """The graph's part, in process: each lane's episode in a BatchTask of its own, stepped at each tick."""

    def __init__(self, s, policy):
        self.s, self.policy, self.tasks, self.obs, self.done_at = s, policy, {}, {}, {}

    def reply(self, lane, t):
        ep = lane.episode
        if ep.index not in self.tasks:  # the tick of t_0: reset, as the nodes do at the start event
            task = BatchTask(ep.task, 1, cfg=CFG, episode_time=ep.time_limit)
            task.reset_one(0, seed=ep.noise_seed, scenario=ep.scenario)
            self.obs[ep.index], self.info = task.reset_obs(np.arange(1))
            self.tasks[ep.index] = task
        task = self.tasks[ep.index]
        self.policy.reset(1)
        obs, _, term, trunc, self.info = task.step(self.policy.act(self.obs[ep.index], self.info))
        self.obs[ep.index] = obs
        if (term | trunc)[0] and ep.index not in self.done_at:
            outcome = "success" if self.info["success"][0] else "collision" if self.info["collision"][0] else "timeout"
            self.done_at[ep.index] = (task.steps[0], outcome)
        t1 = MODEL.period_end_time(t, N_SUB)
        S, INP = task.S[0], task.INP[0]
        self.pending.append((lane, [t1, *wire.fish_row(S, MODEL.joint_kinematics(S, INP))], [t1, *wire.cpg_row(S, INP)]))

    def run_for(self, periods: int, now=0.0):
        """An open-ended (idle) episode: its first ``periods`` periods."""
        self.run(now, periods)

    def run(self, now=0.0, periods=None):
        """Feed every state the ticks asked for until the run ends (or for ``periods`` states)."""
        self.pending = []
        self.s.out.on_tick = self.reply
        self.s.start(now)
        ack_all(self.s, self.s.lanes, now)
        while self.pending and (periods is None or periods > 0):
            periods = None if periods is None else periods - 1
            lane, fish, cpg = self.pending.pop(0)
            wave = self.s.wave
            self.s.on_state(lane, FISH_STATE, fish, now)
            self.s.on_state(lane, CPG_STATE, cpg, now)
            if self.s.wave != wave and self.s.phase == "ack":  # the next wave's start events are out
                ack_all(self.s, self.s.lanes, now)


def test_the_schedule_imports_no_ros():
    import subprocess
    code = "import sys, robofish_ros.nodes.schedule; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"


@pytest.mark.parametrize("protocol,fish", [("target", 1), ("target", 2), ("circle", 2)])
def test_episodes_end_where_the_task_ends_them(protocol, fish):
    """Three episodes through the schedule, the in-process task as the graph: each ends at the period and with
    the outcome the task gives; fish j of wave w runs episode w*N + j; every wave starts a period after the last
    one ended (the offset), and /clock never runs backwards."""
    s, out, lanes = make(episodes_of(protocol, 3), fish=fish)
    plant = Plant(s, load_policy(f"builtin:td3-{protocols.build(protocol, 0, CFG).task}", cfg=CFG))
    plant.run()
    assert s.phase == "finished" and not out.failures
    ends = {e["episode"]: e for e in out.events("end")}
    assert sorted(ends) == [0, 1, 2]
    for i, (steps, outcome) in plant.done_at.items():
        assert (ends[i]["steps"], ends[i]["outcome"]) == (steps, outcome), i
        assert ends[i]["t"] == pytest.approx(steps * PERIOD, abs=1e-9)
    starts = [c for c in out.calls if c[0] == "start"]
    assert [(c[1], c[2]["episode"]) for c in starts] == [(lanes[i % fish].name, i) for i in range(3)]
    offsets = [c[2]["time_offset_ns"] for c in starts]
    waves = [offsets[w * fish] for w in range((3 + fish - 1) // fish)]
    assert waves == sorted(waves) and len(set(waves)) == len(waves)
    for w in range(1, len(waves)):  # a period after the slowest fish of the last wave ended
        last = max(ends[i]["t"] for i in range((w - 1) * fish, min(w * fish, 3)))
        assert waves[w] - waves[w - 1] == wire.ns_of(last) + wire.ns_of(PERIOD)
    clocks = [c[1] for c in out.calls if c[0] == "clock"]
    assert clocks == sorted(clocks) and len(set(clocks)) == len(clocks)
    assert clocks[0] == 0 and len(clocks) >= max(e["steps"] for e in ends.values())  # a /clock every period
    done = out.events("done")[0]
    assert done["periods"] == sum(1 for c in out.calls if c[0] == "tick") == sum(e["steps"] for e in ends.values())
    assert done["simulated_s"] == pytest.approx(sum(e["t"] for e in ends.values()))


def test_no_tick_before_every_node_of_every_fish_acknowledged_and_starts_are_resent():
    s, out, lanes = make(episodes_of("target", 2), fish=2)
    s.start(0.0)
    for n in STEPPING_NODES[:-1]:
        s.on_ack(lanes[0], {"run": "run1", "episode": 0, "node": n}, 0.1)
    for n in STEPPING_NODES:
        s.on_ack(lanes[1], {"run": "run1", "episode": 1, "node": n}, 0.1)
    s.on_ack(lanes[0], {"run": "other", "episode": 0, "node": STEPPING_NODES[-1]}, 0.1)  # another run's: ignored
    s.on_ack(lanes[0], {"run": "run1", "episode": 5, "node": STEPPING_NODES[-1]}, 0.1)  # another episode's
    assert s.phase == "ack" and not [c for c in out.calls if c[0] == "tick"]
    starts = len([c for c in out.calls if c[0] == "start"])
    s.poll(0.5)
    assert len([c for c in out.calls if c[0] == "start"]) == starts  # not yet
    s.poll(1.2)  # a start sent before discovery completed can be lost: sent again, to the lane not acknowledged
    assert [c[1] for c in out.calls if c[0] == "start"][starts:] == [lanes[0].name]
    s.on_ack(lanes[0], {"run": "run1", "episode": 0, "node": STEPPING_NODES[-1]}, 1.3)
    assert s.phase == "run" and [c[1:] for c in out.calls if c[0] == "tick"] == [(lanes[0].name, 0.0),
                                                                                (lanes[1].name, 0.0)]


def test_a_missing_acknowledgement_fails_the_run_naming_the_node():
    s, out, lanes = make(episodes_of("target", 1), stall=2.0)
    s.start(0.0)
    for n in STEPPING_NODES:
        if n != "cpg":
            s.on_ack(lanes[0], {"run": "run1", "episode": 0, "node": n}, 0.5)
    s.poll(1.9)
    assert not out.failures
    s.poll(2.1)
    assert out.failures == ["episode 0: /fish0/cpg stalled (no acknowledgement of the episode's start within 2 s)"]


def test_a_state_overdue_fails_the_run_with_graph_healths_diagnosis():
    s, out, lanes = make(episodes_of("target", 1), stall=3.0)
    s.start(0.0)
    ack_all(s, lanes, 0.0)
    assert s.poll(2.9) is None and not out.failures
    s.poll(3.1)
    assert out.failures == ["episode 0: no progress for 3 s waiting for the state of t = 0.10 s: policy stalled (test)"]


def test_a_diverged_acknowledgement_ends_the_episode():
    s, out, lanes = make(episodes_of("target", 1))
    s.start(0.0)
    ack_all(s, lanes, 0.0)
    s.on_ack(lanes[0], {"run": "run1", "episode": 0, "node": "fish_dynamics", "diverged": 0.1}, 0.2)
    assert out.events("end")[0]["outcome"] == "diverged" and s.phase == "finished"


def test_real_time_pacing_ticks_at_t_over_f_and_counts_late_periods():
    """At a real-time factor F, period k ticks at wall0 + k * period / F; a state that comes after that
    deadline (by more than a millisecond) makes the period late and the tick goes at once."""
    s, out, lanes = make(episodes_of("target", 1), rtf=2.0)
    lane = lanes[0]
    s.start(0.0)
    ack_all(s, lanes, 10.0)  # wall0 = 10
    due = PERIOD / 2.0

    def state(t, now):
        row_s = MODEL.initial_state(1)[0]
        inp = MODEL.inputs(1)[0]
        s.on_state(lane, FISH_STATE, [t, *wire.fish_row(row_s, MODEL.joint_kinematics(row_s, inp))], now)
        s.on_state(lane, CPG_STATE, [t, *wire.cpg_row(row_s, inp)], now)

    t1 = MODEL.period_end_time(0.0, N_SUB)
    state(t1, 10.01)  # in time: the tick waits for its deadline
    assert lane.tick_due == pytest.approx(10.0 + due) and s.late == 0
    assert s.poll(10.02) == pytest.approx(10.0 + due - 10.02)
    s.poll(10.0 + due)
    assert [c[2] for c in out.calls if c[0] == "tick"] == [0.0, t1]
    state(MODEL.period_end_time(t1, N_SUB), 10.0 + 2 * due + 0.01)  # 10 ms after its deadline: late
    assert s.late == 1 and lane.tick_due == pytest.approx(10.0 + 2 * due + 0.01)


def test_the_idle_episode_follows_goals_and_a_protocol_episode_does_not():
    """A goal before the idle episode is held and the episode starts there (never lost at start-up); during
    it the target follows (also while the start waits for acknowledgements); the same goal again is not a
    move; a protocol's episode refuses every goal but its own."""
    from robofish_ros.core.scenarios import Scenario
    idle, out, lanes = make([Episode(0, "target", Scenario(start=(0, 0, 0), target=(5.5, 0.0)), "idle", 0, "idle", None)])
    assert idle.on_goal(lanes[0], 2.0, 1.0) == "held" and idle.on_goal(lanes[0], 1.0, -2.5) == "held"
    idle.start(0.0)  # the latest held goal is the episode's target, in its start event
    start = next(c[2] for c in out.calls if c[0] == "start")
    assert start["scenario"]["target"] == [1.0, -2.5] and lanes[0].target.tolist() == [[1.0, -2.5]]
    assert idle.on_goal(lanes[0], 2.0, 1.0) == "moved" and lanes[0].scenario["target"] == [2.0, 1.0]
    idle.send_starts(1.5)  # a start sent again (unacknowledged) carries the moved target
    assert [c[2] for c in out.calls if c[0] == "start"][-1]["scenario"]["target"] == [2.0, 1.0]
    assert idle.on_goal(lanes[0], 2.0, 1.0) == "same"
    assert idle.goal_event(lanes[0]) == {"event": "goal", "run": "run1", "episode": 0, "target": [2.0, 1.0],
                                         "fish": lanes[0].namespace}
    s, _, lanes = make(episodes_of("target", 1))
    assert s.on_goal(lanes[0], 2.0, 1.0) == "refused"  # before the protocol's first episode, too
    s.start(0.0)
    target = lanes[0].target.copy()
    assert s.on_goal(lanes[0], 2.0, 1.0) == "refused" and np.array_equal(lanes[0].target, target)
    assert s.on_goal(lanes[0], *target[0]) == "same"  # the protocol's own goal, coming back


def test_display_every_n_periods():
    s, out, lanes = make(episodes_of("target", 1), display_every=3)
    plant = Plant(s, load_policy("builtin:td3-target", cfg=CFG))
    plant.run()
    ks = [c[2] for c in out.calls if c[0] == "display"]
    assert ks and all(k % 3 == 0 and k > 0 for k in ks) and ks == list(range(3, 3 * len(ks) + 1, 3))


FS, CS, MOD, CMD, FC, SCAN = (common.TOPIC_FISH_STATE, common.TOPIC_CPG_STATE, common.TOPIC_MODULATION,
                              common.TOPIC_JOINT_COMMANDS, common.TOPIC_FORECAST, common.TOPIC_SCAN)
T1, T11 = 10**9, 11 * 10**8  # ns of t_prev = 1.0 s and of t_k = 1.1 s


@pytest.mark.parametrize("seen,task,gone,want", [
    ({}, "target", ["/a/cpg"], "node(s) gone from the graph: /a/cpg"),
    ({}, "target", [], "current_source stalled (no current forecast for the period from t = 1.00 s)"),
    ({FC: T1}, "target", [], "fish_dynamics stalled (no fish state of t = 1.00 s)"),
    ({FS: T1}, "target", [], "cpg stalled (no joint state of t = 1.00 s)"),
    ({FS: T1, CS: T1}, "obstacle", [], "range_sensor stalled (no scan of t = 1.00 s)"),
    ({FS: T1, CS: T1, SCAN: T1}, "obstacle", [], "policy stalled (it has the state of t = 1.00 s but sent no command)"),
    ({FS: T1, CS: T1}, "target", [], "policy stalled (it has the state of t = 1.00 s but sent no command)"),
    ({FS: T1, CS: T1, MOD: T1}, "target", [],
     "cpg stalled (it has the command for t = 1.00 s but sent no joint kinematics)"),
    ({FS: T1, CS: T11, CMD: T1}, "target", [],
     "current_source stalled (no current forecast for the period from t = 1.00 s)"),
    ({FS: T1, CS: T11, MOD: T1, FC: T1}, "target", [],
     "fish_dynamics stalled (it has the kinematics and the current from t = 1.00 s but sent no state)"),
])
def test_the_stalled_node_is_named_from_the_periods_its_messages_reached(seen, task, gone, want):
    assert stalled_node(seen, 1.0, 1.1, task, gone) == want


def test_a_stall_in_the_first_period_counts_a_message_never_heard_as_none_of_period_0():
    """At t = 0 a topic never heard is not one heard for period 0 (its period is -1); several nodes gone
    are listed apart."""
    assert stalled_node({}, 0.0, 0.1, "target", []) == \
        "current_source stalled (no current forecast for the period from t = 0.00 s)"
    assert stalled_node({FC: 0}, 0.0, 0.1, "target", []) == "fish_dynamics stalled (no fish state of t = 0.00 s)"
    assert stalled_node({FC: 0, FS: 0}, 0.0, 0.1, "target", []) == "cpg stalled (no joint state of t = 0.00 s)"
    assert stalled_node({FC: 0, FS: 0, CS: 0}, 0.0, 0.1, "obstacle", []) == \
        "range_sensor stalled (no scan of t = 0.00 s)"
    assert stalled_node({}, 0.0, 0.1, "target", ["/a/cpg", "/a/policy"]) == \
        "node(s) gone from the graph: /a/cpg, /a/policy"


def test_a_name_relative_to_a_node_is_made_absolute_and_an_absolute_one_is_kept():
    from robofish_ros.nodes.graph_health import absolute

    class Node:
        def get_namespace(self):
            return "/fleet"

    assert absolute(Node(), "recorder") == "/fleet/recorder"
    assert absolute(Node(), "/recorder") == "/recorder"
    assert absolute(Node(), "/fleet2/recorder") == "/fleet2/recorder"


def test_the_state_keys_are_the_topics():
    assert (FISH_STATE, CPG_STATE) == (common.TOPIC_FISH_STATE, common.TOPIC_CPG_STATE)


def test_the_event_table_of_docs_graph_md_is_what_the_schedule_sends():
    """docs/graph.md lists each episode event's fields; the schedule's events have exactly those."""
    import re
    from pathlib import Path

    from robofish_ros.core.scenarios import Scenario
    text = (Path(__file__).resolve().parents[1] / "docs" / "graph.md").read_text()
    text = text[text.index("## Episode event"):text.index("## Arrays of the loop")]
    table = {m.group(1): set(re.findall(r"`(\w+)`", m.group(2)))
             for m in re.finditer(r"^\| `(\w+)` \| (.*?) \| [^|]* \|$", text, flags=re.M)}
    s, out, lanes = make(episodes_of("target", 1))
    Plant(s, load_policy("builtin:td3-target", cfg=CFG)).run()
    sent = {"start": next(c[2] for c in out.calls if c[0] == "start"), "end": out.events("end")[0],
            "done": out.events("done")[0], "error": s.error_event("a failure")}
    idle, iout, ilanes = make([Episode(0, "target", Scenario(start=(0, 0, 0), target=(0.3, 0.0)), "idle", 0, "idle",
                                       None)])
    Plant(idle, load_policy("builtin:td3-target", cfg=CFG)).run_for(30)
    sent["goal_reached"] = iout.events("goal_reached")[0]
    assert idle.on_goal(ilanes[0], 2.0, 1.0) == "moved"
    sent["goal"] = idle.goal_event(ilanes[0])
    assert {k: set(v) for k, v in sent.items()} == table


class _Straight:
    """A policy that never steers (lambda 0): the fish swims straight ahead from its start."""

    def reset(self, n):
        pass

    def act(self, obs, info):
        return np.zeros((obs.shape[0], 1), np.float32)


def test_an_obstacle_episode_ends_in_collision_where_the_task_says():
    """A fish that swims straight at the circle benchmark's obstacle: the schedule ends the episode as a collision
    at the period the task does (the hull's clearance, which only the obstacle task checks)."""
    s, out, _ = make(episodes_of("circle", 4))
    plant = Plant(s, _Straight())
    plant.run()
    ends = {e["episode"]: e for e in out.events("end")}
    assert any(outcome == "collision" for _, outcome in plant.done_at.values()), plant.done_at
    for i, (steps, outcome) in plant.done_at.items():
        assert (ends[i]["steps"], ends[i]["outcome"]) == (steps, outcome), i


def test_the_done_event_gives_the_median_and_99th_percentile_of_the_round_trips():
    from robofish_ros.nodes.schedule import done_event

    s, _, _ = make(episodes_of("target", 1))
    s.latencies = [0.001 * i for i in range(1, 101)]  # 1, 2, ..., 100 ms
    d = done_event(s)
    # linear interpolation between order statistics: the median of 1..100 is 50.5, the 99th percentile 99.01
    assert d["period_latency_ms_p50"] == pytest.approx(50.5) and d["period_latency_ms_p99"] == pytest.approx(99.01)
    s.latencies = []
    assert done_event(s)["period_latency_ms_p50"] is None


def test_round_trips_and_wall_times_are_measured_from_the_ticks():
    """Each state comes 5 ms of wall time after the tick that asked for it: every period's round trip is 5 ms,
    an episode's wall time is 5 ms a period from its go, and the run's episode wall time is their sum."""
    s, out, lanes = make(episodes_of("target", 2))
    plant = Plant(s, load_policy("builtin:td3-target", cfg=CFG))
    plant.pending = []
    s.out.on_tick = plant.reply
    assert s.episode_list() == "-"  # nothing running yet
    s.start(0.0)
    now = 1.0
    ack_all(s, s.lanes, now)
    while plant.pending:
        lane, fish, cpg = plant.pending.pop(0)
        now += 0.005
        wave = s.wave
        s.on_state(lane, FISH_STATE, fish, now)
        s.on_state(lane, CPG_STATE, cpg, now)
        if s.wave != wave and s.phase == "ack":
            ack_all(s, s.lanes, now)
    ends = out.events("end")
    assert len(ends) == 2
    for e in ends:
        assert e["wall_s"] == pytest.approx(0.005 * e["steps"], abs=1e-9)
    done = out.events("done")[0]
    assert done["period_latency_ms_p50"] == pytest.approx(5.0) and done["period_latency_ms_p99"] == pytest.approx(5.0)
    assert done["episode_wall_s"] == pytest.approx(sum(e["wall_s"] for e in ends))


def test_the_error_event_names_the_episode_of_a_lone_fish_only():
    s, _, lanes = make(episodes_of("target", 2))
    assert s.error_event("x")["episode"] is None  # no episode yet
    s.start(0.0)
    assert s.error_event("x") == {"event": "error", "run": "run1", "episode": 0, "message": "x"}
    s2, _, _ = make(episodes_of("target", 2), fish=2)
    s2.start(0.0)
    assert s2.error_event("x")["episode"] is None  # two fish: no one episode is the run's


def test_one_poll_ticks_every_fish_whose_deadline_has_come():
    """Two fish paced at F = 2, both states in time: at the deadline one poll sends both fish's ticks."""
    s, out, lanes = make(episodes_of("target", 2), fish=2, rtf=2.0)
    s.start(0.0)
    ack_all(s, lanes, 10.0)
    t1 = MODEL.period_end_time(0.0, N_SUB)
    row_s, inp = MODEL.initial_state(1)[0], MODEL.inputs(1)[0]
    for lane in lanes:
        s.on_state(lane, FISH_STATE, [t1, *wire.fish_row(row_s, MODEL.joint_kinematics(row_s, inp))], 10.01)
        s.on_state(lane, CPG_STATE, [t1, *wire.cpg_row(row_s, inp)], 10.01)
    s.poll(10.0 + PERIOD / 2.0)
    ticks = [(c[1], c[2]) for c in out.calls if c[0] == "tick"]
    assert sorted(ticks) == sorted([(lane.name, 0.0) for lane in lanes] + [(lane.name, t1) for lane in lanes])


def test_a_fish_whose_episode_ended_does_not_hold_up_the_others_ticks():
    s, out, lanes = make(episodes_of("target", 2), fish=2, rtf=2.0)
    s.start(0.0)
    ack_all(s, lanes, 10.0)
    s.on_ack(lanes[0], {"run": "run1", "episode": 0, "node": "fish_dynamics", "diverged": 0.0}, 10.001)
    t1 = MODEL.period_end_time(0.0, N_SUB)
    row_s, inp = MODEL.initial_state(1)[0], MODEL.inputs(1)[0]
    s.on_state(lanes[1], FISH_STATE, [t1, *wire.fish_row(row_s, MODEL.joint_kinematics(row_s, inp))], 10.01)
    s.on_state(lanes[1], CPG_STATE, [t1, *wire.cpg_row(row_s, inp)], 10.01)
    assert lanes[0].ended and not lanes[1].ended
    s.poll(10.0 + PERIOD / 2.0)
    assert (lanes[1].name, t1) in [(c[1], c[2]) for c in out.calls if c[0] == "tick"]
