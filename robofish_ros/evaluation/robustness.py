"""The robustness table: each controller on a benchmark under changes it was
not trained on, paired against its unperturbed run on the same episodes.

Every perturbation is declared once, in :data:`PERTURBATIONS`, with its unit and its reason. A
perturbation changes the model only through :meth:`Config.override` (which re-runs the schema,
so nothing reaches the kernels that ``config/*.yaml`` could not hold), the scenario's current
(the protocol's own field, the draw unchanged), or a wrapper between the task and the policy (the
observation delay). No model code knows it is being perturbed.

Per controller and perturbation: successes, Wilson 95 % CI, the arrival time (median over the
successful episodes; the mean is kept in the JSON too) and, against the controller's nominal run
on the same episodes, the discordant pairs and McNemar's exact p (binomial, two-sided), and the
median paired change of arrival time over the episodes both runs solved.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..control import load_policy
from ..core import config as _config
from ..core import currents
from ..core import protocols
from . import runner, stats
from .evaluate import episodes_of

#: the shipped controllers the table runs by default: (label, policy spec), as the report names them
CONTROLLERS = (("TD3-CPG", "builtin:td3-target"), ("DDPG-CPG", "builtin:ddpg-target"),
               ("PPO-CPG", "builtin:ppo-target"), ("PID-CPG", "pid"), ("TD3 (no CPG)", "builtin:td3nocpg-target"))

#: the names of the other shipped policies, for a table on their protocols (``--protocol circle``)
OTHER_NAMES = {"builtin:td3-obstacle": "TD3-CPG (obstacle)", "builtin:td3-station": "TD3-CPG (station)"}

ENVELOPE_KEY = "fish.joint_actuator.envelope"
NOMINAL = "nominal"


@dataclass(frozen=True)
class Perturbation:
    """One change the controllers were not trained on.

    ``scale``: config key -> factor (the value becomes value x factor); ``set``: config key -> value
    (for the servo's ``envelope`` a floor: a row that needs the envelope switches it on where the
    nominal model runs without it, and keeps the nominal model's torque-limited servo);
    ``copy``: config key -> the config key whose value it takes (another servo's figures);
    ``delay_steps``: the policy sees the observation of that many control periods ago;
    ``current``: (speed m/s, direction deg, world frame, the way the water flows) of a constant
    current on every episode; ``needs``: "cpg" (meaningless under direct joint drive, where the
    CPG drives nothing) or "ranges" (meaningless on a task whose observation has no range beams).
    ``reference``: the row it is also paired against, besides the nominal run (or None)."""

    name: str
    label: str
    unit: str
    reason: str
    scale: dict = field(default_factory=dict)
    set: dict = field(default_factory=dict)
    copy: dict = field(default_factory=dict)
    delay_steps: int = 0
    current: tuple[float, float] | None = None
    needs: str | None = None
    reference: str | None = None


_ADDED_MASS = ("fish.inertia.added_mass_surge", "fish.inertia.added_mass_sway", "fish.inertia.added_yaw_inertia")
_HULL_DRAG = ("fish.damping.surge_linear", "fish.damping.surge_quadratic", "fish.damping.sway_linear",
              "fish.damping.sway_quadratic", "fish.damping.yaw_linear", "fish.damping.yaw_quadratic")
STALL_FACTOR = 0.7
CURRENT_SPEED, CURRENT_DIRECTION = 0.10, 90.0  # m/s, deg


def _all(keys, factor):
    return {k: factor for k in keys}


PERTURBATIONS: tuple[Perturbation, ...] = (
    Perturbation("added-mass-20", "added mass −20 %", "x0.8 on the three added-mass terms",
                 "the hydrodynamic added mass (surge, sway, yaw; fish.yaml calls them calibrated strip-theory "
                 "estimates) is the least certain inertia of a real fish; the rigid mass is weighed", _all(_ADDED_MASS, 0.8)),
    Perturbation("added-mass+20", "added mass +20 %", "x1.2 on the three added-mass terms", "as above, the other way",
                 _all(_ADDED_MASS, 1.2)),
    Perturbation("hull-drag-30", "hull drag −30 %", "x0.7 on the six hull damping terms",
                 "the hull's linear and quadratic surge, sway and yaw damping are calibrated, not measured; the tail's "
                 "drag (the propulsor) is left alone", _all(_HULL_DRAG, 0.7)),
    Perturbation("hull-drag+30", "hull drag +30 %", "x1.3 on the six hull damping terms",
                 "as above (fouling, a skin, a camera housing)", _all(_HULL_DRAG, 1.3)),
    Perturbation("cpg-tau-10", "CPG τ −10 %", "x0.9 on cpg.oscillator.tau",
                 "the oscillator time constant sets the beat frequency (0.1537 / tau): a CPG on another "
                 "microcontroller clock or a mistuned one beats ~11 % faster", {"cpg.oscillator.tau": 0.9}, needs="cpg"),
    Perturbation("cpg-tau+10", "CPG τ +10 %", "x1.1 on cpg.oscillator.tau", "as above, ~9 % slower",
                 {"cpg.oscillator.tau": 1.1}, needs="cpg"),
    Perturbation("range-noise-x3", "range noise ×3", "x3 on sensor.range_sensor.noise_std",
                 "a murkier tank or a cheaper sonar; only a task that observes the range beams sees it",
                 {"sensor.range_sensor.noise_std": 3.0}, needs="ranges"),
    Perturbation("delay-1", "observation delay 1 period", "1 control period (tasks.control.period)",
                 "a real node graph delivers the sensor message late: the policy acts on the whole observation "
                 "(and the PID on the heading error) of one period ago", delay_steps=1),
    Perturbation("servo-envelope", "servo envelope on", "fish.joint_actuator.envelope = 1",
                 "a reference row only while the configuration runs without the torque-speed envelope: it separates "
                 "the envelope from the torque loss below", set={ENVELOPE_KEY: 1}),
    Perturbation("stall-torque-30", "servo stall torque −30 %", "x0.7 on fish.joint_actuator.stall_torque, envelope on",
                 "a servo run at a lower voltage, worn or under-specified; meaningless without the torque-speed "
                 "envelope, so this row switches it on", {"fish.joint_actuator.stall_torque": STALL_FACTOR},
                 set={ENVELOPE_KEY: 1}, reference="servo-envelope"),
    Perturbation("servo-weak-class", "weaker servo class (12.9 kg cm)",
                 "fish.joint_actuator stall torque and no-load speed from fish.weak_servo, envelope on",
                 "the weaker waterproof servo class (config/fish.yaml: weak_servo), an evaluation only: config "
                 "says it cannot drive this tail in straight swimming, and this row shows what each controller "
                 "does then", copy={"fish.joint_actuator.stall_torque": "fish.weak_servo.stall_torque",
                                   "fish.joint_actuator.no_load_speed": "fish.weak_servo.no_load_speed"},
                 set={ENVELOPE_KEY: 1}),
    Perturbation("current-0.10", f"constant current {CURRENT_SPEED:g} m/s toward +y",
                 f"{CURRENT_SPEED:g} m/s flowing toward world {CURRENT_DIRECTION:g} deg, every episode",
                 "every episode starts heading +x, so the flow crosses the start heading; over the benchmark's "
                 "targets (bearings to ±165°) it is a cross-current for some, head-on or following for others. "
                 f"{CURRENT_SPEED:g} m/s is a fifth of the 0.47 m/s straight swim and target-hard's lowest current",
                 current=(CURRENT_SPEED, CURRENT_DIRECTION)),
)
BY_NAME = {p.name: p for p in PERTURBATIONS}


def by_name(names) -> list[Perturbation]:
    """The declared perturbations of these names, in the order given; an unknown name is refused."""
    out = []
    for n in names:
        if n not in BY_NAME:
            raise ValueError(f"unknown perturbation {n!r}; choose from {', '.join(BY_NAME)}")
        out.append(BY_NAME[n])
    return out


# ------------------------------------------------------------------ applying one
def changes(p: Perturbation, cfg: _config.Config) -> dict:
    """The config values the perturbation sets: key -> new value (factors applied to ``cfg``'s values)."""
    out = {}
    for key, factor in p.scale.items():
        out[key] = float(cfg.num(key)) * float(factor)
    for key, source in p.copy.items():
        out[key] = float(cfg.num(source))
    for key, value in p.set.items():
        out[key] = max(value, int(cfg[key])) if key == ENVELOPE_KEY else value
    return out


def perturbed_config(p: Perturbation, cfg: _config.Config) -> _config.Config:
    """``cfg`` with the perturbation's values, through :meth:`Config.override` (the schema re-checks them)."""
    ch = changes(p, cfg)
    return cfg.override(ch) if ch else cfg


def perturbed_protocol(p: Perturbation, pr: protocols.Protocol) -> protocols.Protocol:
    """The same episodes; with ``p.current``, each scenario's current replaced by the constant one."""
    if p.current is None:
        return pr
    speed, direction = p.current
    row = currents.make("constant", speed, math.radians(direction))
    scen = [dataclasses.replace(sc, current=row.copy()) for sc in pr.scenarios]
    return protocols.Protocol(pr.name, pr.task, pr.seed, scen, list(pr.groups), list(pr.noise_seeds), pr.time_limit)


class DelayedPolicy:
    """A policy that acts on the observation (and info) of ``steps`` control periods ago.

    At the start of an episode nothing older exists, so the first ``steps`` decisions see the
    observation at the reset (the fish at rest). Each call stores copies, so a task that reuses
    its arrays cannot change what the policy will see later."""

    def __init__(self, inner, steps: int):
        if steps < 1:
            raise ValueError(f"delay must be >= 1 control period, got {steps}")
        self.inner, self.steps = inner, int(steps)
        self.name, self.task, self.direct = inner.name, inner.task, inner.direct
        self.frequency = bool(getattr(inner, "frequency", False))
        self.act_dim, self.obs_dim = inner.act_dim, inner.obs_dim
        self._queue: deque = deque()

    def reset(self, n: int) -> None:
        self.inner.reset(n)
        self._queue = deque()

    def act(self, obs, info):
        self._queue.append((np.array(obs, copy=True), {k: copy.deepcopy(v) for k, v in info.items()}))
        while len(self._queue) > self.steps + 1:
            self._queue.popleft()
        old_obs, old_info = self._queue[0]
        return self.inner.act(old_obs, old_info)


def not_applicable(p: Perturbation, policy, task: str, cfg: _config.Config) -> str | None:
    """Why the perturbation means nothing for this controller on this task (None: it applies)."""
    if p.needs == "cpg" and policy.direct:
        return "direct joint drive: the CPG drives no joint"
    if p.needs == "ranges" and task != "obstacle":
        return f"the {task} task's observation has no range beams"
    if p.name == "servo-envelope" and int(cfg[ENVELOPE_KEY]) >= 1:
        return "the envelope is already on in the nominal configuration"
    return None


# ------------------------------------------------------------------ one row
def _arrivals(res) -> np.ndarray:
    return np.array([e["arrival_time_s"] if e["success"] else np.nan for e in res.episodes], float)


def _row(res, base=None) -> dict:
    eps = res.episodes
    n, ok = len(eps), np.array([e["success"] for e in eps], bool)
    arr = _arrivals(res)
    k = int(ok.sum())
    row = {"episodes": n, "successes": k, "success_rate": k / n, "wilson_ci": list(stats.wilson(k, n)),
           "timeouts": int(sum(e["timeout"] for e in eps)), "collisions": int(sum(e["collision"] for e in eps)),
           "arrival_median_s": float(np.nanmedian(arr)) if k else math.nan,
           "arrival_mean_s": float(np.nanmean(arr)) if k else math.nan}
    if base is not None:
        row.update(paired(base, res))
    return row


def paired(base, res) -> dict:
    """The perturbed run against ``base`` on the same episodes: discordant pairs, McNemar's exact p, and the
    median of (perturbed - base) arrival over the episodes both solved."""
    if len(base.episodes) != len(res.episodes):
        raise ValueError("a paired comparison needs the same episodes")
    a = np.array([e["success"] for e in base.episodes], bool)
    b = np.array([e["success"] for e in res.episodes], bool)
    only_base, only_pert = stats.discordant(a, b)
    both = a & b
    d = (_arrivals(res) - _arrivals(base))[both]
    return {"nominal_only": only_base, "perturbed_only": only_pert, "both_solved": int(both.sum()),
            "mcnemar_exact_p": stats.mcnemar(only_base, only_pert, exact=True),
            "arrival_change_median_s": float(np.median(d)) if len(d) else math.nan}


# ------------------------------------------------------------------ the table
def run_table(controllers, protocol: str = "target", seed: int = 0, episodes: int | None = None,
              perturbations=PERTURBATIONS, cfg: _config.Config | None = None, log=None,
              progress: bool = False) -> dict:
    """Every controller, nominal then under every perturbation, on the same episodes.

    ``controllers``: (label, policy spec) pairs; ``log``: called with one line per finished run.
    Every policy, config and protocol is built (and so checked) before the first episode runs."""
    cfg = cfg if cfg is not None else _config.default()
    base_pr = episodes_of(protocol, seed, cfg, episodes)
    perturbations = list(perturbations)
    configs = {p.name: perturbed_config(p, cfg) for p in perturbations}
    prs = {p.name: perturbed_protocol(p, base_pr) for p in perturbations}
    pols = {label: load_policy(spec, task=base_pr.task, cfg=cfg) for label, spec in controllers}
    log = log or (lambda line: None)
    out = {"protocol": protocol, "seed": seed, "episodes": len(base_pr), "task": base_pr.task,
           "arrival_statistic": "median over the successful episodes (arrival_mean_s: their mean)",
           "mcnemar": "exact two-sided binomial test on the discordant pairs (nominal only / perturbed only)",
           "nominal": {"envelope": int(cfg[ENVELOPE_KEY]), "control_period_s": cfg.num("tasks.control.period")},
           "controllers": [{"name": label, "spec": spec, "direct": bool(pols[label].direct)}
                           for label, spec in controllers],
           "perturbations": [describe(p, cfg) for p in perturbations], "rows": []}
    for label, spec in controllers:
        t0 = time.time()
        base = runner.run(load_policy(spec, task=base_pr.task, cfg=cfg), base_pr, cfg, progress=progress)
        row = {"controller": label, "perturbation": NOMINAL, **_row(base), "wall_s": time.time() - t0}
        out["rows"].append(row)
        log(_line(label, "nominal", row))
        done = {NOMINAL: base}
        for p in perturbations:
            why = not_applicable(p, pols[label], base_pr.task, cfg)
            if why is not None:
                out["rows"].append({"controller": label, "perturbation": p.name, "not_applicable": why})
                log(f"  {label:<14} {p.label:<34} not applicable: {why}")
                continue
            t0 = time.time()
            pcfg = configs[p.name]
            pol = load_policy(spec, task=base_pr.task, cfg=pcfg)
            if p.delay_steps:
                pol = DelayedPolicy(pol, p.delay_steps)
            res = runner.run(pol, prs[p.name], pcfg, progress=progress)
            row = {"controller": label, "perturbation": p.name, **_row(res, base)}
            if p.reference in done:
                ref = paired(done[p.reference], res)
                row["reference"] = {"perturbation": p.reference, **ref}
            row["wall_s"] = time.time() - t0
            done[p.name] = res
            out["rows"].append(row)
            log(_line(label, p.label, row))
    return out


def describe(p: Perturbation, cfg: _config.Config) -> dict:
    """What the perturbation is, for the JSON: every config value it changes (from, to), and the rest."""
    ch = changes(p, cfg)
    return {"name": p.name, "label": p.label, "unit": p.unit, "reason": p.reason,
            "config": {k: {"from": cfg[k], "to": v, "unit": cfg.units.get(k, "")} for k, v in ch.items()},
            "delay_steps": p.delay_steps,
            "current": None if p.current is None else {"speed_mps": p.current[0], "direction_deg": p.current[1]},
            "needs": p.needs, "reference": p.reference}


def _fmt(x, spec):
    return "-" if x is None or not math.isfinite(x) else format(x, spec)


def _line(label, what, row) -> str:
    lo, hi = row["wilson_ci"]
    s = (f"  {label:<14} {what:<34} {row['successes']:>3}/{row['episodes']:<3} = {100 * row['success_rate']:5.1f} % "
         f"[{100 * lo:5.1f}, {100 * hi:5.1f}]  arrival median {_fmt(row['arrival_median_s'], '5.2f')} s")
    if "mcnemar_exact_p" in row:
        s += (f"  change {_fmt(row['arrival_change_median_s'], '+.2f')} s  discordant {row['nominal_only']}/"
              f"{row['perturbed_only']}  McNemar p {row['mcnemar_exact_p']:.3g}")
    return s + f"  ({row['wall_s']:.0f} s)"
