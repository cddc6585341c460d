"""REPORT.md's joint sections: the joints' kinematics, their limit, and the load each carries."""

from __future__ import annotations

from ...core import config as _config
from .. import paper
from ..metrics import SINE_FIT_MAX_HZ, SINE_FIT_MIN_HZ
from .format import _f, _fin, _ms, _pct, _table


def joints(R: dict, cfg: _config.Config) -> list[str]:
    s = R.get("target_seed0", {}).get("TD3 (no CPG)")
    j = R.get("joints")
    if s is None or j is None:
        return []
    p = paper.JOINTS_NOCPG
    period = cfg.num("tasks.control.period")
    sat = cfg.num("protocols.metrics.saturation_fraction")
    return ["## Joint motion — TD3 without CPG (target benchmark, seed "
            f"{R['meta']['seeds']['report']})", "",
            _table(["metric", "paper", "ours (TD3 no CPG)", "ours (TD3-CPG, for reference)"], [
                ["sine-fit R² θ1", _ms(*p["r2_theta1"]), _ms(s["r2_theta1_mean"], s["r2_theta1_std"]),
                 _f(j["td3cpg_r2_theta1"])],
                ["sine-fit R² θ2", _ms(*p["r2_theta2"]), _ms(s["r2_theta2_mean"], s["r2_theta2_std"]),
                 _f(j["td3cpg_r2_theta2"])],
                ["saturation θ2 %", _ms(*p["saturation_theta2"]),
                 _ms(100 * s["saturation_theta2_mean"], 100 * s["saturation_theta2_std"]), "–"],
                ["biomimetic rate %", f"{p['biomimetic_rate']:.1f}", _pct(s["biomimetic_rate"]), "–"]]), "",
            f"Sine fit: best least-squares a sin(2πft) + b cos(2πft) + c over f in {SINE_FIT_MIN_HZ:g}–"
            f"{min(SINE_FIT_MAX_HZ, 0.45 / period):g} Hz on the {1 / period:g} Hz control samples; saturation: "
            f"|θ| ≥ {100 * sat:g} % of the {cfg.num('fish.joint_servo.angle_limit'):g}° joint limit "
            "(`config/fish.yaml: joint_servo.angle_limit`); biomimetic: both R² ≥ "
            f"{cfg.num('protocols.metrics.sine_r2_threshold'):g}.", "", *joint_limit(R, cfg)]



def joint_limit(R: dict, cfg: _config.Config) -> list[str]:
    """The largest |theta| of every controller against the fish's mechanical joint limit."""
    lim, knee = cfg.num("fish.joints.angle_limit"), cfg.num("fish.joints.soft_knee")
    seed = R["meta"]["seeds"]["report"]
    rows = [[name, _f(s.get("max_abs_theta_deg"), 1)] for name, s in R.get("target_seed0", {}).items()]
    for key, label in (("circle", "TD3-CPG, circle"), ("rect", "TD3-CPG, rectangles"), ("constant", "TD3-CPG, "
                       "constant current"), ("gust", "TD3-CPG, gust")):
        if key in R:
            rows.append([label, _f(R[key].get("max_abs_theta_deg"), 1)])
    if not rows:
        return []
    return [f"Mechanical joint limit ±{lim:g}° (`config/fish.yaml: joints`, not in the paper): the CPG's output "
            f"θ_j = sat(δ_j y_j) is eq. 14 up to {knee:g}° (above every straight-swimming amplitude) and approaches "
            f"the limit smoothly beyond it, so no λ can drive a joint past it; direct joint commands are clipped to "
            f"±{cfg.num('fish.joint_servo.angle_limit'):g}°. Largest |θ| of either joint in any episode (control "
            "samples):", "", _table([f"controller (benchmark, seed {seed}, unless named)", "largest abs(θ) (°)"], rows), ""]



JOINT_LOAD_PROTOCOLS = (("target_seed0", "target"), ("target_seed1", "target, fresh seed"), ("target_hard", "target-hard"))


JOINT_LOAD_PROTOCOLS = (("target_seed0", "target"), ("target_seed1", "target, fresh seed"), ("target_hard", "target-hard"))
JOINT_LOAD_TD3 = (("random_start", "random-start"), ("circle", "circle"), ("rect", "rectangles"),
                  ("constant", "constant current"), ("gust", "gust"))



def joint_load(R: dict, cfg: _config.Config) -> list[str]:
    """Each joint's speed, torque and power, per controller and protocol, where measured."""
    rows = []

    def pair(s, what, stat, d):
        """Joint 1 / joint 2 of one figure (keys ``WHAT_thetaJ_STAT``)."""
        return " / ".join(_f(s[f"{what}_theta{j}_{stat}"], d) for j in (1, 2))

    def add(name, label, s):
        if not (isinstance(s, dict) and _fin(s.get(f"peak_speed_theta{1}_dps_mean"))):
            return
        over = " / ".join(_pct(s[f"over_envelope_theta{j}_mean"]) for j in (1, 2))
        rows.append([name, label, pair(s, "peak_speed", "dps_mean", 0), pair(s, "peak_speed", "dps_max", 0),
                     pair(s, "rms_speed", "dps_mean", 0), pair(s, "peak_torque", "nm_mean", 2),
                     pair(s, "peak_torque", "nm_max", 2), _f(s["mean_power_w_mean"], 2),
                     f"{_f(s.get('positive_work_j_mean'), 1)} / {_f(s.get('work_j_mean'), 1)}",
                     _f(s.get("cost_of_transport_jpm_mean"), 2), _f(s.get("cost_of_transport_jpm_mean_success"), 2),
                     over])

    for key, label in JOINT_LOAD_PROTOCOLS:
        for name, s in (R.get(key) or {}).items():
            add(name, label, s)
    for key, label in JOINT_LOAD_TD3:
        add("TD3-CPG", label, R.get(key))
    if not rows:
        return []
    a = "fish.joint_actuator."
    switch = int(cfg[a + "envelope"])
    model = {2: "is a hard limit in these runs: each servo's torque is the joint's whole load, within the envelope "
                f"(`envelope: {switch}`).",
             1: "limits the joint speeds against the links' drag with the body at rest in these runs "
                f"(`envelope: {switch}`); the torque is only measured.",
             0: "does not limit anything in these runs (its switch `envelope` is off)."}[switch]
    return ["## Joint load", "",
            "Each joint's angular speed, the torque it carries (the links' drag with the body's motion through the "
            "water, their inertia, the reaction with the body, the servo's rotor), the mechanical power Σ τ_j θ_j', "
            "sampled at every integration step (`core/joint_load.py`, `core/joint_meter.py`). Per joint (first / second): "
            "the mean over episodes of each episode's peak, the largest peak of any episode, the RMS speed, and "
            "the share of the time the torque lies outside the servo's torque-speed envelope "
            f"({cfg.num(a + 'stall_torque'):g} N m stall, {cfg.num(a + 'no_load_speed'):g}°/s no-load, "
            "`config/fish.yaml: joint_actuator`). Per episode, both joints: the positive work (the integral of the "
            "positive part of τ θ') and "
            "the work ∫ |τ θ'| dt (means over all episodes), and the cost of transport, the positive work per metre "
            "of path (over all episodes; over the successful ones). The envelope " + model, "",
            _table(["controller", "protocol", "peak speed (°/s)", "largest (°/s)", "RMS speed (°/s)",
                    "peak torque (N m)", "largest (N m)", "mean power (W)", "work, positive / all (J)",
                    "CoT (J/m)", "CoT, successful (J/m)", "outside envelope (%)"], rows), ""]
