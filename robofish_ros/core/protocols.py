"""The paper's evaluation protocols as seeded scenario sets (Tables 1, 5-9; SPEC 6).

``build(name, seed, cfg)`` returns a :class:`Protocol`: the task it runs on, one
:class:`~robofish_ros.core.scenarios.Scenario` per episode, a group label per episode (target
sector, rectangle scenario, current kind) and one sensor-noise seed per episode. The same seed
always gives the same set; another seed draws a fresh set from the same distribution. Geometry
and counts live in ``config/protocols.yaml``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import config as _config
from . import currents
from .scenarios import Scenario, path_frame, sample_station, slalom_bars

PROTOCOLS = ("target", "random-start", "circle", "rect", "constant", "gust", "target-hard", "target-current")
TASK_OF = {"target": "target", "random-start": "target", "circle": "obstacle", "rect": "obstacle",
           "constant": "station", "gust": "station", "target-hard": "target", "target-current": "target"}
#: protocols beyond the paper (kept apart from its tables in the report)
BEYOND_PAPER = ("target-hard", "target-current")


@dataclass
class Protocol:
    name: str
    task: str
    seed: int
    scenarios: list[Scenario]
    groups: list[str]
    noise_seeds: list[int] = field(default_factory=list)
    #: episode time limit in s; None: the task's (``tasks.control.episode_time``)
    time_limit: float | None = None

    def __len__(self) -> int:
        return len(self.scenarios)

    def head(self, n: int) -> "Protocol":
        """The first n episodes (the same episodes whatever n: draws never depend on the count)."""
        return Protocol(self.name, self.task, self.seed, self.scenarios[:n], self.groups[:n], self.noise_seeds[:n],
                        self.time_limit)


def _range(cfg, key):
    lo, hi = cfg[key]
    return float(lo), float(hi)


def _target(rng, cfg, p="protocols.target."):
    dlo, dhi = _range(cfg, p + "distance_range")
    sc, gr = [], []
    for name, (lo, hi, count) in cfg[p + "sectors"].items():
        for _ in range(int(count)):
            a = math.radians(rng.uniform(lo, hi))
            d = rng.uniform(dlo, dhi)
            sc.append(Scenario(start=(0.0, 0.0, 0.0), target=(d * math.cos(a), d * math.sin(a))))
            gr.append(name)
    return sc, gr


def cross_currents(rng, scenarios, cfg, p: str) -> None:
    """Give each scenario a constant current from ``p + current_speed_range``, flowing at an angle to
    its start-target line drawn from ``p + cross_angle_range``, to either side (with equal odds)."""
    vlo, vhi = _range(cfg, p + "current_speed_range")
    alo, ahi = _range(cfg, p + "cross_angle_range")
    for s in scenarios:
        bearing = math.atan2(s.target[1] - s.start[1], s.target[0] - s.start[0])
        side = 1.0 if rng.random() < 0.5 else -1.0
        s.current = currents.make("constant", rng.uniform(vlo, vhi), bearing + side * math.radians(rng.uniform(alo, ahi)))


def _target_hard(rng, cfg):
    """The benchmark's sectors, farther targets and a constant cross-current: the water flows at
    an angle to the start-target line drawn from ``cross_angle_range`` (either side)."""
    p = "protocols.target_hard."
    sc, gr = _target(rng, cfg, p)
    cross_currents(rng, sc, cfg, p)
    return sc, gr


def _random_start(rng, cfg):
    p = "protocols.random_start."
    box = cfg.num(p + "start_box")
    hlo, hhi = _range(cfg, p + "heading_range")
    tx, ty = cfg[p + "target"]
    sc = []
    for _ in range(int(cfg.num(p + "episodes"))):
        x0, y0 = rng.uniform(-box, box, 2)
        psi0 = math.radians(rng.uniform(hlo, hhi))
        sc.append(Scenario(start=(float(x0), float(y0), psi0), target=(float(tx), float(ty))))
    return sc, ["random_start"] * len(sc)


def _circle(rng, cfg):
    p = "protocols.circle."
    sc = []
    for _ in range(int(cfg.num(p + "episodes"))):
        d = rng.uniform(*_range(cfg, p + "distance_range"))
        a = math.radians(rng.uniform(*_range(cfg, p + "bearing_range")))
        target = (d * math.cos(a), d * math.sin(a))
        g, n, D = path_frame((0.0, 0.0), target)
        r = rng.uniform(*_range(cfg, p + "radius_range"))
        c = g * (rng.uniform(*_range(cfg, p + "path_fraction_range")) * D) + n * rng.uniform(
            *_range(cfg, p + "lateral_offset_range"))
        sc.append(Scenario(start=(0.0, 0.0, 0.0), target=target, circles=np.array([[c[0], c[1], r]])))
    return sc, ["circle"] * len(sc)


def _rect(rng, cfg):
    p = "protocols.rect."
    tx, ty = (float(v) for v in cfg[p + "target"])
    sc, gr = [], []
    for k, (s1, s2, gap, w, h) in enumerate(cfg[p + "scenarios"], start=1):
        for _ in range(int(cfg.num(p + "trials"))):
            off = rng.uniform(*_range(cfg, p + "opening_offset_range"))
            psi0 = math.radians(rng.uniform(*_range(cfg, p + "heading_range")))
            rects = slalom_bars((0.0, 0.0), (tx, ty), s1, s2, gap, w, h, opening_offset=off)
            sc.append(Scenario(start=(0.0, 0.0, psi0), target=(tx, ty), rects=rects))
            gr.append(f"scenario_{k}")
    return sc, gr


def _station(kind):
    def draw(rng, cfg):
        n = int(cfg.num("protocols.station.episodes"))
        return [sample_station(rng, cfg, kind=kind) for _ in range(n)], [kind] * n
    return draw


_DRAW = {"target": _target, "random-start": _random_start, "circle": _circle, "rect": _rect,
         "constant": _station("constant"), "gust": _station("gust"), "target-hard": _target_hard,
         "target-current": _target}
_TIME_LIMIT = {"target-hard": "protocols.target_hard.time_limit"}
#: protocols that replay another's draw (its episodes and noise seeds, seed for seed) and add water to it:
#: the currents come from a generator of their own, so the shared draw stays the other protocol's
_SAME_DRAW_AS = {"target-current": "target"}
_ADD_CURRENTS = {"target-current": "protocols.target_current."}


def _generator(name: str, seed: int) -> np.random.Generator:
    # one generator per protocol and seed, salted by the name so 'circle' seed 0 and 'rect' seed 0 differ
    salt = sum(ord(ch) * 131 ** i for i, ch in enumerate(name)) % (2**31)
    return np.random.default_rng([int(seed), salt])


def build(name: str, seed: int = 0, cfg: _config.Config | None = None) -> Protocol:
    if name not in _DRAW:
        raise ValueError(f"unknown protocol {name!r}; choose one of {', '.join(PROTOCOLS)}")
    cfg = cfg if cfg is not None else _config.default()
    rng = _generator(_SAME_DRAW_AS.get(name, name), seed)
    scenarios, groups = _DRAW[name](rng, cfg)
    noise = [int(s) for s in rng.integers(0, 2**63, len(scenarios))]
    if name in _ADD_CURRENTS:
        cross_currents(_generator(name, seed), scenarios, cfg, _ADD_CURRENTS[name])
    limit = cfg.num(_TIME_LIMIT[name]) if name in _TIME_LIMIT else None
    return Protocol(name, TASK_OF[name], int(seed), scenarios, groups, noise, limit)
