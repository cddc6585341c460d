"""The allowed value of every key in ``config/*.yaml``, checked when the folder is loaded.

:func:`check` runs inside :func:`robofish_ros.core.config.load`, so a bad value is refused before
any command starts working, with one message naming the file, the key, the value and the allowed
range. The ranges are wide physical bounds, not tuning advice: they keep every value where the
model's equations still mean something (positive masses and time constants, probabilities in
[0, 1], angles within a turn, the RK4 step well below the CPG's fastest time constant, counts that
are whole numbers >= 0). A key without a rule here fails ``test_every_config_key_has_a_rule``.

Rule kinds:

* ``Num(lo, hi)``: one number in ``[lo, hi]``; ``open_lo`` / ``open_hi`` exclude the bound.
* ``Int(lo, hi)``: a whole number in ``[lo, hi]`` (YAML ``12``, not ``12.5`` or ``true``).
* ``Pair(lo, hi)``: ``[a, b]`` with ``lo <= a <= b <= hi`` (a sampling interval).
* ``Vec(n, lo, hi)``: ``n`` numbers, each in ``[lo, hi]``.
* ``Row(cols, names)``: a list whose entry ``j`` is checked by ``cols[j]``; ``Rows(row)``: a non-empty list of them.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass


class _Bad(Exception):
    """A value breaks its rule; ``str`` says what is allowed ("must be in [0, 1]")."""


def _fmt(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _number(v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _Bad("a number")
    f = float(v)
    if not math.isfinite(f):
        raise _Bad("a finite number")
    return f


@dataclass(frozen=True)
class Num:
    lo: float
    hi: float
    open_lo: bool = False
    open_hi: bool = False

    def allowed(self) -> str:
        return f"{'(' if self.open_lo else '['}{_fmt(self.lo)}, {_fmt(self.hi)}{')' if self.open_hi else ']'}"

    def check(self, v) -> None:
        try:
            f = _number(v)
        except _Bad:
            raise _Bad(f"must be a number in {self.allowed()}") from None
        if f < self.lo or f > self.hi or (self.open_lo and f == self.lo) or (self.open_hi and f == self.hi):
            raise _Bad(f"must be in {self.allowed()}")


@dataclass(frozen=True)
class Int:
    lo: int
    hi: int

    def allowed(self) -> str:
        return f"a whole number in [{self.lo}, {self.hi}]"

    def check(self, v) -> None:
        if isinstance(v, bool) or not isinstance(v, int) or not self.lo <= v <= self.hi:
            raise _Bad(f"must be {self.allowed()}")


@dataclass(frozen=True)
class Pair:
    lo: float
    hi: float

    def allowed(self) -> str:
        return f"[low, high] with {_fmt(self.lo)} <= low <= high <= {_fmt(self.hi)}"

    def check(self, v) -> None:
        if not isinstance(v, list) or len(v) != 2:
            raise _Bad(f"must be {self.allowed()}")
        try:
            a, b = _number(v[0]), _number(v[1])
        except _Bad:
            raise _Bad(f"must be {self.allowed()}") from None
        if not self.lo <= a <= b <= self.hi:
            raise _Bad(f"must be {self.allowed()}")


@dataclass(frozen=True)
class Vec:
    n: int
    lo: float
    hi: float

    def allowed(self) -> str:
        return f"{self.n} numbers, each in [{_fmt(self.lo)}, {_fmt(self.hi)}]"

    def check(self, v) -> None:
        if not isinstance(v, list) or len(v) != self.n:
            raise _Bad(f"must be {self.allowed()}")
        try:
            ok = all(self.lo <= _number(x) <= self.hi for x in v)
        except _Bad:
            ok = False
        if not ok:
            raise _Bad(f"must be {self.allowed()}")


@dataclass(frozen=True)
class Row:
    cols: tuple
    names: tuple

    def allowed(self) -> str:
        return "[" + ", ".join(f"{n}: {c.allowed()}" for n, c in zip(self.names, self.cols)) + "]"

    def check(self, v) -> None:
        if not isinstance(v, list) or len(v) != len(self.cols):
            raise _Bad(f"must be {self.allowed()}")
        for name, c, x in zip(self.names, self.cols, v):
            try:
                c.check(x)
            except _Bad as e:
                raise _Bad(f"its {name} {x!r} {e}") from None


@dataclass(frozen=True)
class Rows:
    row: Row

    def allowed(self) -> str:
        return f"a non-empty list of rows {self.row.allowed()}"

    def check(self, v) -> None:
        if not isinstance(v, list) or not v:
            raise _Bad(f"must be {self.allowed()}")
        for i, r in enumerate(v):
            try:
                self.row.check(r)
            except _Bad as e:
                raise _Bad(f"row {i + 1}: {e}") from None


#: sampling intervals of angles, bearings and headings (deg)
_ANGLE = Pair(-180.0, 180.0)
#: reward weights: every weight multiplies a term whose sign the equation fixes (eqs. 32-35)
_W = Num(0.0, 1000.0)
_COUNT = Int(0, 1_000_000)
_EPISODES = Int(1, 1_000_000)

RULES: dict[str, object] = {
    # ---------------------------------------------------------------- fish.yaml
    "fish.geometry.body_length": Num(0.0, 2.0, open_lo=True),
    "fish.geometry.link1_length": Num(0.0, 2.0, open_lo=True),
    "fish.geometry.link2_length": Num(0.0, 2.0, open_lo=True),
    "fish.geometry.com_to_joint1": Num(0.0, 2.0),
    "fish.geometry.body_half_width": Num(0.0, 1.0),
    "fish.inertia.mass": Num(0.0, 100.0, open_lo=True),
    "fish.inertia.added_mass_surge": Num(0.0, 100.0),
    "fish.inertia.added_mass_sway": Num(0.0, 100.0),
    "fish.inertia.yaw_inertia": Num(0.0, 10.0, open_lo=True),
    "fish.inertia.added_yaw_inertia": Num(0.0, 10.0),
    "fish.damping.surge_linear": Num(0.0, 1000.0),
    "fish.damping.surge_quadratic": Num(0.0, 1000.0),
    "fish.damping.sway_linear": Num(0.0, 1000.0),
    "fish.damping.sway_quadratic": Num(0.0, 1000.0),
    "fish.damping.yaw_linear": Num(0.0, 100.0),
    "fish.damping.yaw_quadratic": Num(0.0, 100.0),
    "fish.tail.link1_area": Num(0.0, 1.0),
    "fish.tail.link2_area": Num(0.0, 1.0),
    "fish.tail.normal_drag_coeff": Num(0.0, 10.0),
    "fish.tail.tangential_drag_coeff": Num(0.0, 10.0),
    "fish.water.density": Num(100.0, 2000.0),  # fresh water 1000, sea water 1025
    # RK4 on the CPG: the fastest time constant is tau / kappa_max ~ 0.078 s; dt <= 0.02 s keeps it resolved
    "fish.integration.dt": Num(1e-4, 0.02),
    "fish.joints.angle_limit": Num(0.0, 90.0, open_lo=True),
    "fish.joints.soft_knee": Num(0.0, 90.0, open_lo=True),  # and below angle_limit (params.pack)
    "fish.joint_servo.time_constant": Num(0.0, 1.0, open_lo=True),
    "fish.joint_servo.angle_limit": Num(0.0, 90.0, open_lo=True),
    "fish.joint_servo.speed_time_constant": Num(0.0, 1.0, open_lo=True),
    # the joint servo (core/actuator.py) and the joint-torque read-out (core/joint_load.py)
    "fish.joint_actuator.envelope": Int(0, 2),
    "fish.joint_actuator.saturated_substeps": Int(1, 50),
    "fish.joint_actuator.rotor_inertia": Num(0.0, 1.0),
    "fish.joint_actuator.stall_torque": Num(0.0, 100.0, open_lo=True),
    "fish.joint_actuator.no_load_speed": Num(0.0, 10000.0, open_lo=True),
    "fish.joint_actuator.speed_knee": Num(0.0, 0.99),
    "fish.joint_actuator.link1_mass": Num(0.0, 10.0),
    "fish.joint_actuator.link2_mass": Num(0.0, 10.0),
    # the weaker servo class, read only by the robustness table's servo-weak-class row
    "fish.weak_servo.stall_torque": Num(0.0, 100.0, open_lo=True),
    "fish.weak_servo.no_load_speed": Num(0.0, 10000.0, open_lo=True),
    # ---------------------------------------------------------------- cpg.yaml
    "cpg.oscillator.tau": Num(0.02, 1.0),
    "cpg.oscillator.amplitude_A": Num(0.0, 90.0, open_lo=True),
    "cpg.oscillator.beta": Num(0.0, 1.0),
    "cpg.oscillator.w_ein_cin": Num(0.0, 10.0),
    "cpg.oscillator.w_lin_cin": Num(0.0, 10.0),
    "cpg.oscillator.w_ein_lin": Num(0.0, 10.0),
    "cpg.oscillator.w_ein_mn": Num(0.0, 10.0),
    "cpg.oscillator.w_sn_mn": Num(0.0, 10.0),
    "cpg.coupling.alpha": Num(0.0, 1.0, open_lo=True),
    "cpg.coupling.gamma": Num(0.0, 1.0, open_lo=True),
    "cpg.coupling.k_c": Num(0.0, 10.0),
    "cpg.coupling.lin_ref": Num(0.0, 90.0, open_lo=True),
    "cpg.output.delta": Vec(2, -2.0, 2.0),
    "cpg.sensory.tau_res": Num(0.0, 10.0, open_lo=True),
    "cpg.sensory.tau_rec": Num(0.0, 10.0, open_lo=True),
    "cpg.sensory.rho": Num(0.0, 100.0),
    "cpg.sensory.threshold": Num(0.0, 10.0),
    "cpg.initial.cin_left": Num(-90.0, 90.0),
    "cpg.estimators.tail_speed_filter_tau": Num(0.0, 100.0, open_lo=True),
    "cpg.estimators.beat_estimator_tau": Num(0.0, 100.0, open_lo=True),
    "cpg.estimators.tail_mean_tau": Num(0.0, 100.0, open_lo=True),
    # ---------------------------------------------------------------- tasks.yaml
    "tasks.control.period": Num(0.0, 10.0, open_lo=True),  # and a whole number of dt steps (cross-check)
    "tasks.control.episode_time": Num(0.0, 3600.0, open_lo=True),
    "tasks.modulation.lambda_max_target": Num(0.0, 10.0, open_lo=True),  # |lambda| = 10 would bend joint 2 by 56 deg without the joint limit
    "tasks.modulation.lambda_max_obstacle": Num(0.0, 10.0, open_lo=True),
    "tasks.modulation.lambda_max_station": Num(0.0, 10.0, open_lo=True),
    "tasks.modulation.dlambda_max": Num(0.0, 10.0, open_lo=True),
    "tasks.modulation.k_f": Num(0.0, 0.99),  # kappa = 1 + k_f tanh(a) stays well above 0
    "tasks.observation.speed_scale": Num(0.0, 100.0, open_lo=True),
    "tasks.observation.yaw_rate_scale": Num(0.0, 100.0, open_lo=True),
    "tasks.observation.distance_scale": Num(0.0, 1000.0, open_lo=True),
    "tasks.observation.frequency_scale": Num(0.0, 100.0, open_lo=True),
    "tasks.observation.amplitude_scale": Num(0.0, 10.0, open_lo=True),
    "tasks.success.goal_radius": Num(0.0, 10.0, open_lo=True),
    "tasks.success.station_radius": Num(0.0, 10.0, open_lo=True),
    "tasks.early_stop.window": Num(0.0, 3600.0, open_lo=True),  # and >= tasks.control.period (cross-check)
    "tasks.early_stop.min_progress": Num(0.0, 100.0),
    "tasks.early_stop.station_max_distance": Num(0.0, 1000.0, open_lo=True),
    **{f"tasks.reward_target.{k}": _W for k in ("w_d", "w_h", "w_v", "w_s", "w_r", "w_lambda", "w_dlambda", "w_e",
                                                 "w_t")},
    "tasks.reward_target.R_g": Num(0.0, 10000.0),
    **{f"tasks.reward_obstacle.{k}": _W for k in ("w_d", "w_h", "w_v", "w_s", "w_r", "w_lambda", "w_dlambda", "w_e",
                                                   "w_t", "w_f", "w_0", "w_n", "w_c")},
    "tasks.reward_obstacle.R_g": Num(0.0, 10000.0),
    "tasks.reward_obstacle.R_cp": Num(0.0, 10000.0),
    "tasks.reward_obstacle.R_coll": Num(-10000.0, 0.0),  # signed: a penalty
    "tasks.reward_obstacle.repulsion_gain": Num(0.0, 10.0),
    "tasks.reward_obstacle.repulsion_eps": Num(0.0, 10.0, open_lo=True),
    "tasks.reward_obstacle.proximity_range": Num(0.0, 100.0, open_lo=True),
    "tasks.reward_obstacle.near_range": Num(0.0, 100.0, open_lo=True),
    "tasks.reward_obstacle.safe_pass_clearance": Num(0.0, 10.0),
    "tasks.reward_obstacle.collision_clearance": Num(-1.0, 1.0),
    **{f"tasks.reward_station.{k}": _W for k in ("w_app", "w_dist", "w_st", "w_v", "w_r", "w_e", "w_t")},
    "tasks.scenario_target.distance_range": Pair(0.0, 1000.0),
    "tasks.scenario_target.start_box": Num(0.0, 1000.0),
    "tasks.scenario_obstacle.circle_radius_range": Pair(0.0, 10.0),
    "tasks.scenario_obstacle.path_fraction_range": Pair(0.0, 1.0),
    "tasks.scenario_obstacle.lateral_offset_range": Pair(-100.0, 100.0),
    "tasks.scenario_obstacle.rect_probability": Num(0.0, 1.0),
    "tasks.scenario_station.gust_probability": Num(0.0, 1.0),
    # ---------------------------------------------------------------- sensor.yaml
    "sensor.range_sensor.beams": Int(2, 361),  # two at least: the beams span the field of view, edge to edge
    "sensor.range_sensor.field_of_view": Num(1.0, 360.0),
    "sensor.range_sensor.max_range": Num(1e-3, 1000.0),
    "sensor.range_sensor.noise_std": Num(0.0, 100.0),
    "sensor.range_sensor.mount_forward": Num(-2.0, 2.0),
    # ---------------------------------------------------------------- currents.yaml
    "currents.gust.pulse1_time": Num(0.0, 3600.0),
    "currents.gust.pulse2_time": Num(0.0, 3600.0),
    "currents.gust.pulse_width": Num(0.0, 3600.0, open_lo=True),
    "currents.gust.peak_gain": Num(0.0, 10.0),
    "currents.station_constant.speed_range": Pair(0.0, 10.0),
    "currents.station_constant.direction_range": _ANGLE,
    "currents.station_constant.heading_range": _ANGLE,
    "currents.station_gust.speed_range": Pair(0.0, 10.0),
    "currents.station_gust.direction_range": _ANGLE,
    "currents.station_gust.heading_range": _ANGLE,
    "currents.station_gust.amplitude_range": Pair(0.0, 10.0),
    "currents.station_gust.phase_shift_range": Pair(-3600.0, 3600.0),
    "currents.sine.relative_amplitude": Num(0.0, 1.0),  # above 1 the current would reverse
    "currents.sine.frequency": Num(0.0, 100.0),
    "currents.train_cross.probability": Num(0.0, 1.0),
    "currents.train_cross.speed_range": Pair(0.0, 10.0),
    "currents.train_cross.angle_range": Pair(0.0, 180.0),
    # ---------------------------------------------------------------- protocols.yaml
    "protocols.target.episodes": _EPISODES,  # and the sum of the sector counts (cross-check)
    "protocols.target.distance_range": Pair(0.0, 1000.0),
    "protocols.target.sectors.*": Row((Num(-180.0, 180.0), Num(-180.0, 180.0), _COUNT),
                                      ("bearing low (deg)", "bearing high (deg)", "count")),
    "protocols.target_hard.episodes": _EPISODES,  # and the sum of the sector counts (cross-check)
    "protocols.target_hard.time_limit": Num(0.0, 3600.0, open_lo=True),  # and >= tasks.control.period
    "protocols.target_hard.distance_range": Pair(0.0, 1000.0),
    "protocols.target_hard.sectors.*": Row((Num(-180.0, 180.0), Num(-180.0, 180.0), _COUNT),
                                           ("bearing low (deg)", "bearing high (deg)", "count")),
    "protocols.target_hard.current_speed_range": Pair(0.0, 10.0),
    "protocols.target_hard.cross_angle_range": Pair(0.0, 180.0),
    "protocols.target_current.current_speed_range": Pair(0.0, 10.0),
    "protocols.target_current.cross_angle_range": Pair(0.0, 180.0),
    "protocols.random_start.episodes": _EPISODES,
    "protocols.random_start.start_box": Num(0.0, 1000.0),
    "protocols.random_start.heading_range": _ANGLE,
    "protocols.random_start.target": Vec(2, -1000.0, 1000.0),
    "protocols.circle.episodes": _EPISODES,
    "protocols.circle.distance_range": Pair(0.0, 1000.0),
    "protocols.circle.bearing_range": _ANGLE,
    "protocols.circle.radius_range": Pair(0.0, 10.0),
    "protocols.circle.path_fraction_range": Pair(0.0, 1.0),
    "protocols.circle.lateral_offset_range": Pair(-100.0, 100.0),
    "protocols.rect.trials": _EPISODES,
    "protocols.rect.target": Vec(2, -1000.0, 1000.0),
    "protocols.rect.scenarios": Rows(Row((Num(0.0, 1.0), Num(0.0, 1.0), Num(0.0, 100.0, open_lo=True),
                                          Num(0.0, 100.0, open_lo=True), Num(0.0, 100.0, open_lo=True)),
                                         ("s1", "s2", "gap (m)", "w (m)", "h (m)"))),
    "protocols.rect.opening_offset_range": Pair(-100.0, 100.0),
    "protocols.rect.heading_range": _ANGLE,
    "protocols.station.episodes": _EPISODES,
    "protocols.metrics.saturation_fraction": Num(0.0, 1.0, open_lo=True),
    "protocols.metrics.sine_r2_threshold": Num(0.0, 1.0),
    "protocols.metrics.bootstrap_resamples": Int(100, 10_000_000),
    "protocols.metrics.station_success_stay_ratio": Num(0.0, 1.0),
    **{f"protocols.bars.{k}": Num(0.0, 1.0) for k in (
        "target_success", "target_success_fresh", "arrival_tolerance", "stretch_tolerance", "energy_tolerance",
        "target_current_success", "circle_success", "circle_collisions", "rect_success", "stay_ratio_constant",
        "stay_ratio_gust", "solved", "significance", "station_margin_constant", "station_margin_gust")},
    "protocols.bars.circle_com_clearance": Num(0.0, 10.0),
    "protocols.bars.task_training_s": Num(0.0, 86400.0, open_lo=True),
}


def leaves(values: dict, prefix: str = ""):
    """(dotted key, value) of every leaf of a nested dict of config values."""
    for k, v in values.items():
        if isinstance(v, dict):
            yield from leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def rule_for(key: str):
    """The rule of a dotted key (``file.section.name``), or None; ``a.b.*`` matches every key under ``a.b``."""
    if key in RULES:
        return RULES[key]
    parent = key.rsplit(".", 1)[0]
    return RULES.get(parent + ".*")


def _children(prefix: str) -> set[str]:
    """The names the rules know directly under a dotted prefix (``"sensor.range_sensor"`` -> beams, ...)."""
    depth = prefix.count(".") + 1 if prefix else 0
    return {key.split(".")[depth] for key in RULES
            if (not prefix or key.startswith(prefix + ".")) and key.count(".") >= depth}


def unknown(values: dict, prefix: str = "") -> list[tuple[str, object, str]]:
    """(dotted key, value, reason) of every key no rule knows -- a typo ("beamz") would otherwise be
    silently ignored while the model runs on the default. Only the outermost unknown name is named
    (a misspelt group is one problem, not one per key inside it), with the nearest known name."""
    out = []
    known = _children(prefix)
    for name, v in values.items():
        key = f"{prefix}.{name}" if prefix else name
        if name in known and "*" not in known:
            if isinstance(v, dict) and key not in RULES:
                out += unknown(v, key)
            elif isinstance(v, dict):
                out.append((key, None, f"must be {RULES[key].allowed()}, not a group of keys"))
            continue
        if "*" in known:  # a free-named entry (a sector): its value is the rule's to check
            continue
        near = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.5)
        where = prefix.split(".", 1)[1] + "." if "." in prefix else ""
        hint = f"did you mean '{where}{near[0]}'?" if near else f"known here: {', '.join(sorted(known))}"
        out.append((key, None, f"is not a known key ({hint})"))
    return out


def problems(values: dict, units: dict | None = None) -> list[tuple[str, object, str]]:
    """Every (dotted key, value, reason) of ``values`` that is unknown, breaks a rule, is missing, or fails a
    cross-check."""
    units = units or {}
    out = unknown(values)
    seen = set()
    for key, v in leaves(values):
        rule = rule_for(key)
        if rule is None:
            continue
        seen.add(key if key in RULES else key.rsplit(".", 1)[0] + ".*")
        try:
            rule.check(v)
        except _Bad as e:
            unit = units.get(key)
            with_unit = unit and unit != "1" and isinstance(rule, (Num, Pair, Vec))
            out.append((key, v, str(e) + (f" {unit}" if with_unit else "")))
    for key in RULES:
        if key not in seen and key not in {k for k, _, _ in out}:
            out.append((key.removesuffix(".*"), None, f"is missing; it must be {RULES[key].allowed()}"))
    if out:
        return out
    # cross-checks between keys (once every key is in range)
    for proto in ("target", "target_hard"):
        tgt = values["protocols"][proto]
        total = sum(int(s[2]) for s in tgt["sectors"].values())
        if total != tgt["episodes"]:
            out.append((f"protocols.{proto}.episodes", tgt["episodes"], f"must equal the sum of the {proto}.sectors "
                        f"counts ({total})"))
        for name, (lo, hi, _) in tgt["sectors"].items():
            if lo > hi:
                out.append((f"protocols.{proto}.sectors.{name}", tgt["sectors"][name], "must have bearing low <= high"))
    joints, servo = values["fish"]["joints"], values["fish"]["joint_servo"]
    if joints["soft_knee"] >= joints["angle_limit"]:
        out.append(("fish.joints.soft_knee", joints["soft_knee"], f"must be below fish.joints.angle_limit = "
                    f"{joints['angle_limit']!r} deg"))
    if servo["angle_limit"] > joints["angle_limit"]:
        out.append(("fish.joint_servo.angle_limit", servo["angle_limit"], f"must not exceed the mechanical limit "
                    f"fish.joints.angle_limit = {joints['angle_limit']!r} deg"))
    dt = values["fish"]["integration"]["dt"]
    ctl = values["tasks"]["control"]
    if ctl["period"] < dt or abs(round(ctl["period"] / dt) * dt - ctl["period"]) > 1e-9:
        out.append(("tasks.control.period", ctl["period"], f"must be a whole number (>= 1) of fish.integration.dt = "
                    f"{dt!r} s steps"))
    elif ctl["episode_time"] < ctl["period"]:
        out.append(("tasks.control.episode_time", ctl["episode_time"], f"must be >= tasks.control.period = "
                    f"{ctl['period']!r} s"))
    elif values["protocols"]["target_hard"]["time_limit"] < ctl["period"]:
        out.append(("protocols.target_hard.time_limit", values["protocols"]["target_hard"]["time_limit"],
                    f"must be >= tasks.control.period = {ctl['period']!r} s"))
    elif values["tasks"]["early_stop"]["window"] < ctl["period"]:
        out.append(("tasks.early_stop.window", values["tasks"]["early_stop"]["window"],
                    f"must be >= tasks.control.period = {ctl['period']!r} s"))
    return out
