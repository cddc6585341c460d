"""The episode manager's schedule, with no ROS in it: waves, acknowledgements, ticks, deadlines and
the end of each episode, as a state machine driven by what arrives and by the wall clock.

:class:`Schedule` holds the run (its episodes, the fish's :class:`Lane` s, the phase) and decides;
what it decides goes out through an :class:`Outputs` (the node publishes, a test records). Every
input is a method: :meth:`Schedule.on_ack`, :meth:`Schedule.on_state` (a ``fish/state`` or
``cpg/state`` row), :meth:`Schedule.on_goal`, and :meth:`Schedule.poll` with the wall time, which
runs the deadlines (a real-time tick due, an acknowledgement or a state overdue). The wall clock is
handed in (``now``), so a test runs a whole protocol in microseconds.

Phases: ``discover`` (the node waits for the graph; :meth:`Schedule.start` ends it) -> ``ack`` (the
wave's start events are out; every stepping node of every fish must acknowledge) -> ``run`` (period
by period: with a fish's state of t_k in hand, end the episode by the tasks' own pure function
``core.observation.episode_end``, or tick period k) -> the next wave ... -> ``finished``.

Several fish swim in waves: fish j of wave w runs episode w·N + j; a wave starts when every fish of
the last one has ended, so all fish share one time offset and one ``/clock``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..core import layout
from ..core import observation as observation_functions
from ..core.scenarios import Scenario, obstacle_slots, scenario_json
from . import wire
from .wire import ns_of

#: the state topics a period's check needs (their names relative to the fish: common.TOPIC_*_STATE)
FISH_STATE, CPG_STATE = "fish/state", "cpg/state"
#: wall seconds between re-sends of the start events while a wave waits for acknowledgements (a start
#: sent before discovery completed can be lost)
RESEND_STARTS_S = 1.0
#: a real-time tick later than its deadline by more than this counts as late (wall seconds)
LATE_S = 1e-3


@dataclass(frozen=True)
class Episode:
    """One episode of the run, in order."""
    index: int
    task: str
    scenario: Scenario
    group: str
    noise_seed: int
    protocol: str
    time_limit: float | None  # None: the task's own limit (and the idle episode has none)


class Lane:
    """One fish: its episode of the current wave and where that episode stands."""

    def __init__(self, name: str, namespace: str, node_names: list[str], peers: dict[str, str] | None = None):
        self.name, self.namespace = name, namespace  # name: relative to the manager ('' = the manager's own)
        self.node_names = list(node_names)  # its stepping nodes' full names, in the order of Schedule.nodes
        # the full name of every role its nodes' links name (their nodes, its plant, the manager, the
        # recorder): in the start event, so a node waits for those readers and writers by name
        self.peers = dict(peers or {})
        self.clear(None)

    def clear(self, episode: Episode | None) -> None:
        self.episode = episode
        self.running = False
        self.outcome = None if episode is not None else "none"
        self.k = 0
        self.t_k = 0.0
        self.t_prev = 0.0
        self.acks: set[str] = set()
        self.rows: dict[str, dict[int, list]] = {FISH_STATE: {}, CPG_STATE: {}}  # state rows by ns of their t
        self.seen: dict[str, int] = {}  # per topic, the ns of the latest period heard
        self.tick_due = None  # wall time a real-time tick is due
        self.tick_wall = None  # wall time of the last tick (for the period's round trip)
        self.ep_ticks = 0
        self.waiting_since = 0.0
        self.last_pose = None
        self.max_steps = None
        self.scenario: dict = {}
        self.target = np.zeros((1, 2))
        self.obstacles = None
        self.start_ev: dict = {}
        self.held_goal = None  # the goal held since before the episode, which it starts with

    @property
    def index(self) -> int:
        return self.episode.index

    @property
    def ended(self) -> bool:
        return self.outcome is not None


class Outputs(Protocol):
    """What the schedule has done: the node publishes it."""

    def announce(self, lane: Lane) -> None: ...  # the goal and the obstacles of the lane's new episode

    def send_start(self, lane: Lane) -> None: ...  # its start event (again, until acknowledged)

    def tick(self, lane: Lane, t: float) -> None: ...  # period k may run: episode/tick = t_k

    def event(self, ev: dict, lane: Lane | None) -> None: ...  # an episode event (None: to every fish)

    def clock(self, ns: int, t: float) -> None: ...  # /clock moved on (ns with the wave's offset)

    def display(self, lane: Lane) -> None: ...  # markers and path of the lane's fish

    def fail(self, text: str) -> None: ...  # the run cannot go on: log it, stop

    def stalled(self, lane: Lane) -> str: ...  # which node holds the fish's loop up (graph health)


def done_event(s: "Schedule") -> dict:
    """The run's last event: its counts and the periods' round-trip latency."""
    lat = np.asarray(s.latencies) * 1e3
    return {"event": "done", "run": s.run_id, "episodes": len(s.episodes), "fish": len(s.lanes),
            "late_periods": s.late, "periods": s.ticks, "simulated_s": s.sim_total, "episode_wall_s": s.run_wall,
            "period_latency_ms_p50": float(np.percentile(lat, 50)) if len(lat) else None,
            "period_latency_ms_p99": float(np.percentile(lat, 99)) if len(lat) else None}


def ack_stall_text(s: "Schedule") -> str:
    """The failure of a wave whose start some nodes never acknowledged, naming them."""
    missing = [n for lane in s.lanes if not lane.ended
               for n, short in zip(lane.node_names, s.nodes) if short not in lane.acks]
    return (f"episode {s.episode_list()}: {' and '.join(missing)} stalled (no acknowledgement of the episode's start "
            f"within {s.stall_timeout:g} s)")


def start_event(s: "Schedule", lane: Lane) -> dict:
    """The lane's episode start: everything a node needs to reset to it (its scenario, noise seed, offset)."""
    ep = lane.episode
    return {"event": "start", "run": s.run_id, "episode": ep.index, "run_episodes": len(s.episodes),
            "protocol": ep.protocol, "seed": s.start_fields.get("seed"), "task": ep.task, "group": ep.group,
            "noise_seed": ep.noise_seed,
            "direct": s.direct, "policy": s.start_fields.get("policy"), "control_period": s.period,
            "real_time_factor": s.rtf, "max_steps": lane.max_steps, "time_offset_ns": s.offset_ns,
            "fish": lane.namespace, "nodes": lane.peers, "scenario": lane.scenario}


def period_outcome(s: "Schedule", lane: Lane, S, INP) -> str | None:
    """The lane's episode end at the state of t_k (None: it goes on), by the tasks' own pure function; keeps the
    pose for the display."""
    x, y, psi = S[:, layout.X], S[:, layout.Y], S[:, layout.PSI]
    lane.last_pose = (x, y, psi, s.model.joint_angles(S, INP))
    d, _ = observation_functions.target_geometry(x, y, psi, lane.target)
    clear = np.full(1, np.inf)
    if lane.episode.task == "obstacle":
        clear = observation_functions.hull_clearance(x, y, psi, lane.last_pose[3], *lane.obstacles, s.model.P,
                                                     s.half_width)
    ends = observation_functions.episode_end(lane.episode.task, lane.k, lane.max_steps, d, clear, s.goal_radius,
                                             s.coll)
    return observation_functions.outcome_of(*ends)


class Schedule:
    """The run's episodes through the fish's lanes. ``model`` (core.sim.FishModel) gives the period's end
    time and the joint angles of a state; ``limits`` the episode ends' thresholds."""

    def __init__(self, run_id: str, episodes: list[Episode], lanes: list[Lane], nodes, out: Outputs, *, model,
                 n_sub: int, period: float, max_steps_of, direct: bool, real_time_factor: float,
                 stall_timeout: float, display_every: int, goal_radius: float, collision_clearance: float,
                 half_width: float, start_fields: dict):
        self.run_id, self.episodes, self.lanes, self.nodes, self.out = run_id, episodes, lanes, tuple(nodes), out
        self.model, self.n_sub, self.period, self.max_steps_of = model, n_sub, period, max_steps_of
        self.direct, self.rtf, self.stall_timeout, self.display_every = direct, real_time_factor, stall_timeout, display_every
        self.goal_radius, self.coll, self.half_width = goal_radius, collision_clearance, half_width
        self.start_fields = dict(start_fields)  # the start event's run-wide fields (seed, policy, ...)
        self.idle = len(episodes) == 1 and episodes[0].protocol == "idle"
        self.phase = "discover"
        self.wave = -1
        self.offset_ns = 0
        self.waiting_since = self.last_start_pub = 0.0  # wall times: the wave's start, the last start sent
        self.wall0 = None
        self.clock_ns = -1
        self.late = self.ticks = 0  # periods late, periods ticked
        self.latencies: list[float] = []
        # simulated seconds of the ended episodes; wall time inside waves (acks to end), for the real-time factor
        self.sim_total = self.run_wall = 0.0
        #: an idle fish's goal that came before its episode (by lane name): its episode starts there
        self.held_goals: dict[str, tuple[float, float]] = {}

    # ------------------------------------------------------------------ queries
    def running(self) -> list[Lane]:
        return [lane for lane in self.lanes if not lane.ended]

    def episode_list(self) -> str:
        return ", ".join(str(lane.index) for lane in self.running()) or "-"

    # ------------------------------------------------------------------- waves
    def start(self, now: float) -> None:
        """The graph is up: the first wave."""
        self.next_wave(now)

    def next_wave(self, now: float) -> None:
        if self.wave >= 0:  # /clock never runs backwards: the next wave starts a period after this one ended
            self.offset_ns += max(ns_of(lane.t_k) for lane in self.lanes if lane.episode) + ns_of(self.period)
        self.wave += 1
        first = self.wave * len(self.lanes)
        if first >= len(self.episodes):
            self.finish()
            return
        for j, lane in enumerate(self.lanes):
            i = first + j
            lane.clear(self.episodes[i] if i < len(self.episodes) else None)
            if lane.episode is not None:
                self._prepare(lane)
                self.out.announce(lane)
        self.phase = "ack"
        self.waiting_since = now
        self.send_starts(now)

    def _prepare(self, lane: Lane) -> None:
        ep = lane.episode
        lane.max_steps = None if self.idle else self.max_steps_of(ep.time_limit)
        lane.scenario = scenario_json(ep.scenario)
        held = self.held_goals.pop(lane.name, None) if self.idle else None
        if held is not None:
            lane.scenario["target"] = [float(held[0]), float(held[1])]
        lane.held_goal = held
        lane.target = np.asarray(lane.scenario["target"], float).reshape(1, 2)
        lane.obstacles = obstacle_slots(lane.scenario)
        lane.start_ev = start_event(self, lane)

    def send_starts(self, now: float) -> None:
        self.last_start_pub = now
        for lane in self.running():
            if not set(self.nodes) <= lane.acks:
                self.out.send_start(lane)

    def finish(self) -> None:
        self.phase = "finished"
        self.out.event(done_event(self), None)

    def end(self, lane: Lane, outcome: str, now: float) -> None:
        ev = {"event": "end", "run": self.run_id, "episode": lane.index, "outcome": outcome, "t": lane.t_k,
              "steps": lane.k, "time_offset_ns": self.offset_ns, "wall_s": now - self.wall0, "fish": lane.namespace}
        self.out.event(ev, lane)
        lane.outcome = outcome
        lane.tick_due = None
        lane.tick_wall = None
        self.sim_total += lane.t_k
        if not self.running():
            self.run_wall += now - self.wall0
            self.next_wave(now)
        else:
            self.publish_clock()

    # ------------------------------------------------------------------ inputs
    def on_ack(self, lane: Lane, ack: dict, now: float) -> None:
        """An acknowledgement (episode/ack, parsed): every node of every fish has reset -> the first ticks."""
        if lane.episode is None or ack.get("run") != self.run_id or ack.get("episode") != lane.index or lane.ended:
            return
        if ack.get("diverged") is not None and lane.running:
            self.end(lane, "diverged", now)
            return
        lane.acks.add(ack.get("node", ""))
        if self.phase == "ack" and all(set(self.nodes) <= ln.acks for ln in self.running()):
            self.go(now)

    def go(self, now: float) -> None:
        """The first ticks go out (a state sent before a node had reset would be lost to it)."""
        self.phase = "run"
        self.wall0 = now  # real-time pacing restarts with every wave
        for lane in self.running():
            lane.running = True
            lane.waiting_since = now
            self.tick(lane, now)

    def on_state(self, lane: Lane, topic: str, row, now: float) -> None:
        """A ``fish/state`` or ``cpg/state`` row of the fish's episode (kept by the ns of its t), then maybe the
        period's check."""
        if lane.episode is not None and not lane.ended:
            key = ns_of(row[0])
            lane.seen[topic] = max(lane.seen.get(topic, -1), key)
            lane.rows[topic][key] = list(row)
            self.check(lane, now)

    def on_goal(self, lane: Lane, x: float, y: float) -> str:
        """A goal from goal_pose (its frame and numbers already checked). What became of it:

        * ``moved``: the idle episode's target follows it (also while its start waits for acknowledgements);
        * ``held``: the idle episode has not started yet: it starts with this target (never lost at start-up);
        * ``same``: already the target (a copy passed on, or the protocol's own goal coming back);
        * ``refused``: a protocol's run: the protocol owns the goal.
        """
        if not self.idle:
            same = lane.episode is not None and np.allclose(lane.target[0], (x, y))
            return "same" if same else "refused"
        if lane.episode is None:
            self.held_goals[lane.name] = (float(x), float(y))
            return "held"
        if np.allclose(lane.target[0], (x, y)):
            return "same"
        lane.target = np.array([[x, y]])
        lane.scenario["target"] = lane.target[0].tolist()  # the start event, if sent again, carries it too
        return "moved"

    def goal_event(self, lane: Lane) -> dict:
        """The event that moves an idle fish's target (to its nodes, after :meth:`on_goal` said ``moved``)."""
        return {"event": "goal", "run": self.run_id, "episode": lane.index, "target": lane.target[0].tolist(),
                "fish": lane.namespace}

    def error_event(self, text: str) -> dict:
        """The event of a failed run (to every fish)."""
        one = self.lanes[0] if len(self.lanes) == 1 and self.lanes[0].episode is not None else None
        return {"event": "error", "run": self.run_id, "episode": one and one.index, "message": text}

    # -------------------------------------------------------------------- step
    def check(self, lane: Lane, now: float) -> None:
        """With the state of t_k in hand: end the episode or schedule the tick of period k. In lockstep
        the loop does not wait for the manager, so states of later periods may already be in hand."""
        while self.phase == "run" and lane.running and not lane.ended and lane.tick_due is None \
                and self._check_one(lane, now):
            pass

    def _check_one(self, lane: Lane, now: float) -> bool:
        """One period; True when it ticked and the next state may already be waiting."""
        key = ns_of(lane.t_k)
        fish_rows, cpg_rows = lane.rows[FISH_STATE], lane.rows[CPG_STATE]
        if key not in fish_rows or key not in cpg_rows:
            return False
        fish, cpg = fish_rows.pop(key), cpg_rows.pop(key)
        if lane.tick_wall is not None:  # tick of period k-1 -> state of t_k: one period's round trip
            self.latencies.append(now - lane.tick_wall)
            lane.tick_wall = None
        for rows in (fish_rows, cpg_rows):
            for old in [k for k in rows if k < key]:
                del rows[old]
        S, INP = wire.states_from_rows(np.asarray([fish]), np.asarray([cpg]), self.direct)
        outcome = period_outcome(self, lane, S, INP)
        if outcome == "success" and self.idle:
            self.out.event({"event": "goal_reached", "run": self.run_id, "episode": lane.index, "t": lane.t_k,
                            "fish": lane.namespace}, lane)
        elif outcome is not None:
            self.end(lane, outcome, now)
            return False
        if self.rtf > 0:
            due = self.wall0 + lane.ep_ticks * self.period / self.rtf
            if now > due + LATE_S:
                self.late += 1
            lane.tick_due = max(due, now)
            return False
        self.tick(lane, now)
        return True

    def tick(self, lane: Lane, now: float) -> None:
        lane.tick_due = None
        self.out.tick(lane, lane.t_k)
        lane.tick_wall = now
        self.ticks += 1
        lane.ep_ticks += 1
        if self.display_every and lane.k % self.display_every == 0 and lane.k > 0:
            self.out.display(lane)
        lane.k += 1
        lane.t_prev = lane.t_k
        lane.t_k = self.model.period_end_time(lane.t_k, self.n_sub)
        lane.waiting_since = now
        self.publish_clock()

    def publish_clock(self) -> None:
        """/clock: the start of the period the slowest fish still swimming is in."""
        running = self.running()
        if not running:
            return
        t = min(lane.t_prev for lane in running)
        n = self.offset_ns + ns_of(t)
        if n > self.clock_ns or self.clock_ns < 0:
            self.clock_ns = n
            self.out.clock(n, t)

    # --------------------------------------------------------------- deadlines
    def poll(self, now: float) -> float | None:
        """The deadlines of the ack and run phases at wall time ``now``; the seconds until the next one
        (None: nothing due but inputs)."""
        if self.phase == "ack":
            if now - self.waiting_since > self.stall_timeout:
                self.out.fail(ack_stall_text(self))
            elif now - self.last_start_pub > RESEND_STARTS_S:
                self.send_starts(now)
            return 0.1
        if self.phase == "run":
            waits = []
            for lane in self.lanes:
                if lane.ended:
                    continue
                if lane.tick_due is not None:
                    wait = lane.tick_due - now
                    if wait <= 0:
                        self.tick(lane, now)
                        self.check(lane, now)
                        if self.phase != "run":
                            return None
                        continue
                    waits.append(wait)
                elif now - lane.waiting_since > self.stall_timeout:
                    where = f" of {lane.namespace}" if len(self.lanes) > 1 else ""
                    self.out.fail(f"episode {lane.index}{where}: no progress for {self.stall_timeout:g} s waiting for "
                                  f"the state of t = {lane.t_k:.2f} s: {self.out.stalled(lane)}")
                    return None
            return min(waits) if waits else None
        return None
