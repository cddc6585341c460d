"""Episode scenarios: where the fish starts, where it goes, what is in the water.

A :class:`Scenario` fully determines an episode together with the seed of the sensor noise and
the actions, so evaluation protocols (and ROS nodes) can hand exact scenarios to the tasks.
``sample_*`` draw the *training* distributions of ``config/tasks.yaml``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import config as _config
from . import currents

MAX_CIRCLES = 4
MAX_RECTS = 4


@dataclass
class Scenario:
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x, y (m), psi (rad)
    target: tuple[float, float] = (5.5, 0.0)  # goal, or the station centre (m)
    circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # cx, cy, r (m)
    rects: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))  # cx, cy, w, h (m), angle (rad)
    current: np.ndarray = field(default_factory=lambda: currents.make("none"))

    def validate(self) -> "Scenario":
        vals = [*self.start, *self.target]
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"scenario start/target must be finite, got start={self.start} target={self.target}")
        self.circles = np.asarray(self.circles, dtype=np.float64).reshape(-1, 3)
        self.rects = np.asarray(self.rects, dtype=np.float64).reshape(-1, 5)
        if len(self.circles) > MAX_CIRCLES or len(self.rects) > MAX_RECTS:
            raise ValueError(f"at most {MAX_CIRCLES} circles and {MAX_RECTS} rectangles per scenario")
        if np.any(self.circles[:, 2] <= 0) or np.any(self.rects[:, 2:4] <= 0):
            raise ValueError("obstacle radii and rectangle sizes must be > 0")
        self.current = np.asarray(self.current, dtype=np.float64).reshape(-1)
        return self


def scenario_json(sc: Scenario) -> dict:
    """A scenario as plain JSON lists (what the node graph's episode start event carries)."""
    return {"start": [float(v) for v in sc.start], "target": [float(v) for v in sc.target],
            "circles": np.asarray(sc.circles, float).reshape(-1, 3).tolist(),
            "rects": np.asarray(sc.rects, float).reshape(-1, 5).tolist(),
            "current": np.asarray(sc.current, float).reshape(-1).tolist()}


def obstacle_slots(scenario: dict):
    """Scenario JSON -> padded obstacle arrays (1, M, .) + masks, as the tasks hold them."""
    circles = np.zeros((1, MAX_CIRCLES, 3))
    rects = np.zeros((1, MAX_RECTS, 5))
    cm = np.zeros((1, MAX_CIRCLES), bool)
    rm = np.zeros((1, MAX_RECTS), bool)
    c = np.asarray(scenario.get("circles", []), float).reshape(-1, 3)
    r = np.asarray(scenario.get("rects", []), float).reshape(-1, 5)
    circles[0, :len(c)] = c
    cm[0, :len(c)] = True
    rects[0, :len(r)] = r
    rm[0, :len(r)] = True
    return circles, cm, rects, rm


def _rng_range(rng, pair):
    lo, hi = float(pair[0]), float(pair[1])
    return rng.uniform(lo, hi)


def path_frame(start_xy, target_xy):
    """Unit vector along start -> target, its left normal, and the distance."""
    d = np.asarray(target_xy, float) - np.asarray(start_xy, float)
    D = float(np.hypot(*d))
    g = d / D if D > 0 else np.array([1.0, 0.0])
    return g, np.array([-g[1], g[0]]), D


def slalom_bars(start_xy, target_xy, s1, s2, gap, w, h, opening_offset=0.0):
    """Two w x h bars across the path (Table 7), at fractions s1, s2 of the start-target distance.

    Bar 1 stands on the left of the path, bar 2 on the right, staggered, leaving a lateral opening
    of width ``gap`` between bar 1's lower end and bar 2's upper end, centred ``opening_offset``
    to the left of the straight path. w is the thickness along the path, h the length across it.
    """
    g, n, D = path_frame(start_xy, target_xy)
    ang = math.atan2(g[1], g[0])
    s = np.asarray(start_xy, float)
    c1 = s + g * (s1 * D) + n * (opening_offset + 0.5 * gap + 0.5 * h)
    c2 = s + g * (s2 * D) + n * (opening_offset - 0.5 * gap - 0.5 * h)
    return np.array([[c1[0], c1[1], w, h, ang], [c2[0], c2[1], w, h, ang]])


def sample_target(rng: np.random.Generator, cfg: _config.Config) -> Scenario:
    dist = _rng_range(rng, cfg["tasks.scenario_target.distance_range"])
    box = cfg.num("tasks.scenario_target.start_box")
    if rng.random() < 0.5:
        x0, y0 = rng.uniform(-box, box, size=2)
    else:
        x0 = y0 = 0.0
    psi0 = rng.uniform(-math.pi, math.pi)
    bearing = rng.uniform(-math.pi, math.pi)
    return Scenario(start=(float(x0), float(y0), float(psi0)),
                    target=(float(x0 + dist * math.cos(bearing)), float(y0 + dist * math.sin(bearing))))


def sample_obstacle(rng: np.random.Generator, cfg: _config.Config) -> Scenario:
    dist = rng.uniform(4.5, 6.5)
    bearing = rng.uniform(-math.pi / 2, math.pi / 2)
    start = (0.0, 0.0, float(rng.uniform(-math.pi / 6, math.pi / 6)))
    target = (dist * math.cos(bearing), dist * math.sin(bearing))
    g, n, D = path_frame(start[:2], target)
    c = "tasks.scenario_obstacle."
    if rng.random() < cfg.num(c + "rect_probability"):
        s1 = rng.uniform(0.45, 0.6)
        s2 = s1 + rng.uniform(0.1, 0.15)
        rects = slalom_bars(start[:2], target, s1, s2, gap=rng.uniform(0.6, 1.0), w=0.30, h=1.60,
                            opening_offset=rng.uniform(-0.3, 0.3))
        return Scenario(start=start, target=target, rects=rects)
    r = _rng_range(rng, cfg[c + "circle_radius_range"])
    f = _rng_range(rng, cfg[c + "path_fraction_range"])
    off = _rng_range(rng, cfg[c + "lateral_offset_range"])
    centre = np.asarray(start[:2]) + g * (f * D) + n * off
    return Scenario(start=start, target=target, circles=np.array([[centre[0], centre[1], r]]))


def sample_station(rng: np.random.Generator, cfg: _config.Config, kind: str | None = None) -> Scenario:
    if kind is None:
        kind = "gust" if rng.random() < cfg.num("tasks.scenario_station.gust_probability") else "constant"
    key = "currents.station_gust." if kind == "gust" else "currents.station_constant."
    speed = _rng_range(rng, cfg[key + "speed_range"])
    direction = math.pi + math.radians(_rng_range(rng, cfg[key + "direction_range"]))  # head-on: flows toward -x
    psi0 = math.radians(_rng_range(rng, cfg[key + "heading_range"]))
    if kind == "gust":
        cur = currents.make("gust", speed, direction, amplitude=_rng_range(rng, cfg[key + "amplitude_range"]),
                            shift=_rng_range(rng, cfg[key + "phase_shift_range"]))
    else:
        cur = currents.make("constant", speed, direction)
    return Scenario(start=(0.0, 0.0, psi0), target=(0.0, 0.0), current=cur)


#: training scenarios with water, ``robofish train --train-currents NAME``: config/currents.yaml's ``train_NAME``
TRAIN_CURRENTS = ("cross",)
#: the tasks they apply to (station keeping's training scenarios have currents of their own)
TRAIN_CURRENT_TASKS = ("target", "obstacle")


def add_training_current(rng: np.random.Generator, sc: Scenario, cfg: _config.Config, name: str) -> Scenario:
    """Give a training scenario the water of training scenario ``name`` (``currents.train_NAME``): with
    its ``probability`` a constant current of a speed from ``speed_range``, flowing at an angle from
    ``angle_range`` to the start-target line, to either side; otherwise still water. The four numbers
    are drawn every time, so what follows in the generator does not depend on the coin."""
    if name not in TRAIN_CURRENTS:
        raise ValueError(f"unknown training current {name!r}; choose one of {', '.join(TRAIN_CURRENTS)}")
    p = f"currents.train_{name}."
    wet = rng.random() < cfg.num(p + "probability")
    side = 1.0 if rng.random() < 0.5 else -1.0
    speed = _rng_range(rng, cfg[p + "speed_range"])
    angle = math.radians(_rng_range(rng, cfg[p + "angle_range"]))
    if wet:
        bearing = math.atan2(sc.target[1] - sc.start[1], sc.target[0] - sc.start[0])
        sc.current = currents.make("constant", speed, bearing + side * angle)
    return sc


SAMPLERS = {"target": sample_target, "obstacle": sample_obstacle, "station": sample_station}
