"""bench graph's CPU per period (apps/graph_runs.CpuWindow), fed events by hand with a CPU clock the
test advances: a node that spends 2 ms of CPU a period must read 2 ms whenever its listener hears the
first start."""

import pytest

from robofish_ros.apps.graph_runs import CpuWindow


class Node:
    """A process's CPU seconds, advanced by the periods the test says ran."""

    def __init__(self, ms_per_period: float):
        self.ms, self.cpu_s = ms_per_period, 0.0

    def run(self, periods: int) -> None:
        self.cpu_s += periods * self.ms / 1e3

    def read(self) -> dict:
        return {"policy": self.cpu_s}


def test_a_start_heard_late_does_not_shrink_the_cpu_per_period():
    """Three episodes of one fish, 50, 40 and 30 periods. The listener hears episode 0's start after 20
    of its periods have run (the old window then missed their CPU but counted them): the window from
    the first wave's end holds episodes 1 and 2, 70 periods, at the node's 2 ms a period exactly."""
    node = Node(2.0)
    ticks = iter([10.0, 11.5, 12.8, 14.0])  # the wall clock at the start and each end heard
    w = CpuWindow(fish=1, total=3, cpu=node.read, clock=lambda: next(ticks))
    node.run(20)
    w.on_event({"event": "start", "episode": 0})
    node.run(30)
    w.on_event({"event": "end", "episode": 0, "steps": 50})
    for episode, steps in ((1, 40), (2, 30)):
        w.on_event({"event": "start", "episode": episode})
        node.run(steps)
        w.on_event({"event": "end", "episode": episode, "steps": steps})
        if episode == 1:  # heard twice (a listener that matched the manager's writer anew): the window goes on
            w.on_event({"event": "end", "episode": episode, "steps": steps})
    per_period, periods, wall = w.ms_per_period(periods=120)
    assert periods == 70 and wall == 2.5
    assert per_period["policy"] == pytest.approx(2.0)


def test_waves_of_several_fish_are_measured_from_the_first_wave_s_end():
    """Two fish, two waves (a wave's lanes tick side by side; the CPU goes with the ticks): the window
    is the second wave, its periods the steps of its two episodes, the start heard after 6 ticks."""
    node = Node(3.0)
    w = CpuWindow(fish=2, total=4, cpu=node.read)
    node.run(6)
    w.on_event({"event": "start", "episode": 0})
    node.run(14)  # both lanes to episode 0's end at 10 ticks each
    w.on_event({"event": "end", "episode": 0, "steps": 10})
    node.run(5)
    w.on_event({"event": "end", "episode": 1, "steps": 15})
    node.run(24)  # both lanes to episode 2's end at 12 ticks each
    w.on_event({"event": "end", "episode": 2, "steps": 12})
    node.run(8)
    w.on_event({"event": "end", "episode": 3, "steps": 20})
    per_period, periods = w.ms_per_period(periods=57)[:2]
    assert periods == 32
    assert per_period["policy"] == pytest.approx(3.0)


def test_one_wave_is_measured_from_the_first_start_over_every_period():
    node = Node(1.5)
    ticks = iter([3.0, 3.9, 4.25])
    w = CpuWindow(fish=2, total=2, cpu=node.read, clock=lambda: next(ticks))
    assert w.ms_per_period(periods=0) == ({}, 0, None)  # nothing heard: nothing measured
    w.on_event({"event": "start", "episode": 0})
    node.run(70)
    w.on_event({"event": "end", "episode": 0, "steps": 40})
    assert w.ms_per_period(periods=70) == ({}, 70, None)  # the last end not heard (a run that failed)
    w.on_event({"event": "end", "episode": 1, "steps": 30})
    assert w.ms_per_period(periods=70) == ({"policy": pytest.approx(1.5)}, 70, 1.25)
    # a start resent (the manager resends one it misses acknowledgements for) does not move the window
    w.on_event({"event": "start", "episode": 0})
    assert w.start == {"policy": 0.0}


def test_a_window_of_no_period_measures_nothing_and_one_period_is_measured():
    node = Node(4.0)
    w = CpuWindow(fish=1, total=1, cpu=node.read)
    w.on_event({"event": "start", "episode": 0})
    w.on_event({"event": "end", "episode": 0, "steps": 0})  # ended before its first tick
    assert w.ms_per_period(periods=0)[:2] == ({}, 0)
    node.run(1)
    w.last = node.read()
    assert w.ms_per_period(periods=1)[:2] == ({"policy": pytest.approx(4.0)}, 1)


def test_an_end_heard_twice_in_the_first_wave_and_a_last_wave_short_of_fish():
    """Three fish, five episodes: waves of 3 and 2. Episode 0's end is heard twice before the first wave
    is over; the window (the second wave) still starts when all three of the first have ended, and its
    periods are episodes 3 and 4's."""
    node = Node(2.5)
    w = CpuWindow(fish=3, total=5, cpu=node.read)
    w.on_event({"event": "start", "episode": 0})
    node.run(30)
    w.on_event({"event": "end", "episode": 0, "steps": 10})
    w.on_event({"event": "end", "episode": 0, "steps": 10})
    w.on_event({"event": "end", "episode": 1, "steps": 10})
    assert w.first_wave is None
    w.on_event({"event": "end", "episode": 2, "steps": 10})
    node.run(36)
    w.on_event({"event": "end", "episode": 3, "steps": 18})
    w.on_event({"event": "end", "episode": 4, "steps": 18})
    per_period, periods, _ = w.ms_per_period(periods=66)
    assert periods == 36 and per_period["policy"] == pytest.approx(2.5)


def test_ends_heard_as_a_backlog_start_the_window_anew():
    """One fish, six episodes of 100 periods and 0.2 s each at 2 ms a period. The listener matches late,
    during episode 3: episodes 0 to 2 end unheard and come at once from the writer's history after 340
    periods; 3 to 5 are heard as they end. The window opens at episode 3's end (episode 3 began before
    the backlog's reading) and holds episodes 4 and 5 (the old one counted 1 to 5, 500 periods, against
    the CPU of 260)."""
    node = Node(2.0)
    now = [0.0]
    w = CpuWindow(fish=1, total=6, cpu=node.read, clock=lambda: now[0])
    node.run(340)
    now[0] = 0.68
    w.on_event({"event": "start", "episode": 0})
    for episode in range(3):  # the backlog, within a millisecond
        now[0] += 0.0003
        w.on_event({"event": "end", "episode": episode, "steps": 100, "wall_s": 0.2, "fish": "/"})
    assert w.ms_per_period(periods=300) == ({}, 0, None)  # closed: nothing measured until an end is heard live
    node.run(60)
    now[0] += 0.12
    w.on_event({"event": "end", "episode": 3, "steps": 100, "wall_s": 0.2, "fish": "/"})
    for episode in (4, 5):
        node.run(100)
        now[0] += 0.2
        w.on_event({"event": "end", "episode": episode, "steps": 100, "wall_s": 0.2, "fish": "/"})
    per_period, periods, wall = w.ms_per_period(periods=600)
    assert periods == 200 and wall == pytest.approx(0.4)
    assert per_period["policy"] == pytest.approx(2.0)
