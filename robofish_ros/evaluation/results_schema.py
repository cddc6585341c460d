"""The report's results file (``reports/results.json``), typed: what ``apps/report.collect`` writes and
what ``evaluation/report_text`` and the docs' figure blocks read.

Each part is a ``TypedDict``; :func:`check` holds a results object to them (every key declared, every
required key present, every value of its declared kind, each protocol summary with the figures the
renderer reads), so a results file written by another version, cut short or edited by hand is refused
with one line naming the file, the key and what is wrong, before any section reads it.
"""

import types
import typing
from typing import Any, NotRequired, TypedDict


#: The rclpy ring probe beside a benchmark's figures (apps/ring_probe): its processes, hops a lap, and the
#: key bench graph's and bench train's JSON files give it under and the report reads.
RING_PROBE_PROCS = 4
RING_PROBE_KEY = f"ring_probe_ms_per_lap_of_{RING_PROBE_PROCS}"

class Summary(TypedDict):
    """``runner.summarize``: one controller on one protocol (the keys the renderer reads; it holds more). Only
    the success rate is required: a section reads what a part holds, and files of older versions hold less."""

    protocol: NotRequired[str]
    seed: NotRequired[int]
    policy: NotRequired[str]
    episodes: NotRequired[int]
    successes: NotRequired[int]
    success_rate: float
    wilson_ci: NotRequired[list]
    collisions: NotRequired[int]
    collision_rate: NotRequired[float]
    timeouts: NotRequired[int]
    arrival_time_mean_s: NotRequired[float]
    path_stretch_mean: NotRequired[float]
    energy_proxy_mean: NotRequired[float]
    max_abs_theta_deg: NotRequired[float]
    min_clearance_mean_m: NotRequired[float]  # the obstacle task's (hull), null elsewhere
    min_com_clearance_mean_m: NotRequired[float]  # the obstacle task's (centre of mass), null elsewhere
    stay_ratio_mean: NotRequired[float]  # the station task's, null elsewhere
    # the joints' figures (evaluation/metrics: the servos, their work and the sine fit of direct drive)
    biomimetic_rate: NotRequired[float]
    cost_of_transport_jpm_mean: NotRequired[float]
    over_envelope_theta1_mean: NotRequired[float]
    over_envelope_theta2_mean: NotRequired[float]
    peak_torque_theta1_nm_max: NotRequired[float]
    peak_torque_theta2_nm_max: NotRequired[float]
    groups: NotRequired[dict]


class Gains(TypedDict):
    kp: float
    ki: float
    kd: float


class TunedPID(Gains):
    success_rate: float
    seed: int
    grid_size: int


class Meta(TypedDict):
    seeds: dict
    cpu_count: typing.Optional[int]
    wall_s: float


class Model(TypedDict):
    speed_mps: float
    turn: dict


class Results(TypedDict):
    """The whole file. The parts a run could not measure (a policy file missing, no seeds study yet) are
    absent, or null where the key itself says the part was looked for."""

    methods: list
    pid_paper_gains: Gains
    target_seed0: dict[str, Summary]
    target_seed1: dict[str, Summary]
    paired: dict
    fresh: NotRequired[dict[str, Summary]]  # files of older versions have none
    model: Model
    training: list
    bench: dict
    pendulum: dict
    figures: list
    missing: list
    meta: Meta
    seeds: typing.Optional[dict]
    robustness: NotRequired[typing.Optional[list]]  # read at render time from robustness*.json
    verdicts: NotRequired[typing.Optional[dict]]  # judged at render time from the seeds studies (verdicts.json)
    tuned_pid: NotRequired[TunedPID]
    pid_failures: NotRequired[dict]
    target_hard: NotRequired[dict[str, Summary]]
    paired_hard: NotRequired[dict]
    target_hard_reach: NotRequired[dict]
    target_current: NotRequired[dict]
    random_start: NotRequired[Summary]
    random_start_detail: NotRequired[dict]
    circle: NotRequired[Summary]
    circle_detail: NotRequired[dict]
    rect: NotRequired[Summary]
    rect_detail: NotRequired[dict]
    constant: NotRequired[Summary]
    gust: NotRequired[Summary]
    joints: NotRequired[dict]


class ResultsError(ValueError):
    """A results object that is not of the shape :class:`Results` declares."""


def _kinds(hint) -> tuple[tuple[type, ...], Any]:
    """(the JSON kinds a value of ``hint`` may be, what is inside: the TypedDict it is, ``(TD,)`` when each of
    its values is one (dict[str, TD]), or None)."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        kinds, inner = (), None
        for arg in typing.get_args(hint):
            k, i = _kinds(arg)
            kinds, inner = kinds + k, inner or i
        return kinds, inner
    if hint is type(None):
        return (type(None),), None
    if typing.is_typeddict(hint):
        return (dict,), hint
    if origin is dict:
        args = typing.get_args(hint)
        value = args[1] if len(args) == 2 else None
        return (dict,), (value,) if value is not None and typing.is_typeddict(value) else None
    if origin is list or hint is list:
        return (list,), None
    if hint is dict:
        return (dict,), None
    if hint is float:
        return (int, float), None  # JSON writes a whole float as an integer only if we did; accept both
    if hint is int:
        return (int,), None
    if hint is str:
        return (str,), None
    return (object,), None


def _check_typed(value: dict, td, where: str, allow_more: bool) -> None:
    hints = typing.get_type_hints(td)  # NotRequired dropped: __required_keys__ says which keys must be there
    required = td.__required_keys__
    for key in sorted(required - set(value)):
        raise ResultsError(f"{where or '/'}: no key {key!r} (a {td.__name__} has {', '.join(sorted(required))})")
    if not allow_more:
        unknown = sorted(set(value) - set(hints))
        if unknown:
            raise ResultsError(f"{where or '/'}: unknown key {unknown[0]!r} (a {td.__name__} has "
                               f"{', '.join(sorted(hints))})")
    for key, hint in hints.items():
        if key not in value:
            continue
        kinds, inner = _kinds(hint)
        v = value[key]
        if object not in kinds and (isinstance(v, bool) or not isinstance(v, kinds)):
            if not (v is None and float in kinds):  # a figure that could not be measured is null (NaN in memory)
                raise ResultsError(f"{where}/{key}: {type(v).__name__} {str(v)[:40]!r}, expected "
                                   f"{' or '.join(sorted({k.__name__ for k in kinds}))}")
        if isinstance(inner, tuple) and isinstance(v, dict):
            for name, item in v.items():
                if not isinstance(item, dict):
                    raise ResultsError(f"{where}/{key}/{name}: {type(item).__name__}, expected an object")
                _check_typed(item, inner[0], f"{where}/{key}/{name}", allow_more=True)
        elif inner is not None and isinstance(v, dict):
            _check_typed(v, inner, f"{where}/{key}", allow_more=inner is not Results)


def check(R: dict, where: str = "results") -> None:
    """Refuse ``R`` (naming ``where``, the key's JSON pointer and what is wrong) unless it is of
    :class:`Results`' shape."""
    if not isinstance(R, dict):
        raise ResultsError(f"{where}: {type(R).__name__}, expected an object")
    try:
        _check_typed(R, Results, "", allow_more=False)
    except ResultsError as e:
        raise ResultsError(f"{where}: {e}") from None
