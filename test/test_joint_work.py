"""The joint figures against hand cases: the work, positive work and mean power of
both joints summed from samples taken here, step by step, outside the meter; the time outside the
envelope counted against the speed-dependent bound, not the stall torque alone; the cost of
transport of an evaluated episode from its own work and path."""

import math

import numpy as np
import pytest

from robofish_ros.core import config
from robofish_ros.core import layout
from robofish_ros.core import params
from robofish_ros.core.currents import current_velocity
from robofish_ros.core.integrator import body_rhs, cpg_rhs
from robofish_ros.core.joint_meter import (JOINT_STATS_DIM, JS_OVER1, JS_OVER2, JS_PEAK_TAU1, JS_SAMPLES)
from robofish_ros.core.sim import FishModel
from robofish_ros.evaluation.metrics import joint_figures

WEAK = {"fish.joint_actuator.stall_torque": 1.265, "fish.joint_actuator.no_load_speed": 333.3}


def _model(envelope, **over):
    cfg = config.default().override("fish.joint_actuator.envelope", envelope)
    for k, v in over.items():
        cfg = cfg.override(k, v)
    return FishModel.from_config(cfg)


def _hand_samples(model, S, T, INP, CP, steps):
    """(tau1, w1, tau2, w2) at the start of every RK4 step, read from the servo model (envelope 2 reports
    its own torque), while the fish advances one step at a time."""
    out = []
    scratch = np.zeros(layout.STATE_DIM)
    for _ in range(steps):
        s = S[0].copy()
        c = np.array(cpg_rhs(s, INP[0], model.P, scratch))
        cx, cy = current_velocity(CP[0], T[0], model.P)
        _, _, w1, w2, tau1, tau2, _ = body_rhs(s, c, INP[0, layout.IN_MODE], cx, cy, model.P, 7, np.zeros(layout.STATE_DIM))
        out.append((tau1, w1, tau2, w2))
        model.advance(S, T, INP, CP, 1)
    return np.array(out)


@pytest.mark.parametrize("mode", ["cpg", "direct"])
def test_work_and_power_of_both_joints_equal_the_sum_of_hand_samples(mode):
    model = _model(2)
    dt = model.dt
    INP = (model.inputs(1, lam=2.5, kappa=1.3) if mode == "cpg"
           else model.inputs(1, mode=layout.MODE_DIRECT, cmd1=0.45, cmd2=-0.4))
    CP = np.zeros((1, layout.CURRENT_DIM))
    S, T = model.initial_state(1), np.zeros(1)
    model.advance(S, T, INP, CP, 200)
    S2, T2 = S.copy(), T.copy()
    J = np.zeros((1, JOINT_STATS_DIM))
    if mode == "direct":  # a command that flips every 0.1 s: the servos accelerate, saturate and brake
        hand = []
        for k in range(20):
            INP[0, layout.IN_CMD1], INP[0, layout.IN_CMD2] = (0.45, -0.4) if k % 2 else (-0.45, 0.4)
            model.advance_measured(S, T, INP, CP, 10, J)
            hand.append(_hand_samples(model, S2, T2, INP, CP, 10))
        hand = np.concatenate(hand)
    else:
        model.advance_measured(S, T, INP, CP, 200, J)
        hand = _hand_samples(model, S2, T2, INP, CP, 200)
    assert np.array_equal(S, S2)  # the meter changes nothing
    p1, p2 = hand[:, 0] * hand[:, 1], hand[:, 2] * hand[:, 3]
    fig = joint_figures(J[0], dt)
    assert fig["work_j"] == pytest.approx((np.abs(p1) + np.abs(p2)).sum() * dt, rel=1e-12)
    assert fig["positive_work_j"] == pytest.approx((np.maximum(p1, 0) + np.maximum(p2, 0)).sum() * dt, rel=1e-12)
    assert fig["mean_power_w"] == pytest.approx((p1 + p2).mean(), rel=1e-12)
    # both joints carry a share (dropping joint 2 would show), and some of the work is braking
    assert np.abs(p2).sum() > 0.05 * np.abs(p1).sum()
    assert fig["work_j"] > fig["positive_work_j"] > 0.5 * fig["work_j"] * (mode == "cpg")
    assert fig["peak_torque_theta2_nm"] == pytest.approx(np.abs(hand[:, 2]).max(), rel=1e-12)


def test_time_outside_the_envelope_counts_the_speed_term():
    """The weaker servo under the speed envelope of envelope 1, beating at kappa 1.4: the whole load
    passes the torque the servo has at its speed, tau_s (1 - w / w_0), some of the time, though it never
    comes near the stall torque: a count against the stall torque alone would read 0."""
    model = _model(1, **WEAK)
    S, T = model.initial_state(1), np.zeros(1)
    INP, CP = model.inputs(1, kappa=1.4), np.zeros((1, layout.CURRENT_DIM))
    model.advance(S, T, INP, CP, 500)
    J = np.zeros((1, JOINT_STATS_DIM))
    model.advance_measured(S, T, INP, CP, 500, J)
    stall = model.P[params.P_ACT_STALL]
    assert J[0, JS_PEAK_TAU1] < 0.9 * stall
    assert J[0, JS_OVER1] / J[0, JS_SAMPLES] > 0.02
    # the torque-limited servo on the same commands: never outside
    limited = _model(2, **WEAK)
    S, T = limited.initial_state(1), np.zeros(1)
    limited.advance(S, T, INP, CP, 500)
    J = np.zeros((1, JOINT_STATS_DIM))
    limited.advance_measured(S, T, INP, CP, 500, J)
    assert J[0, JS_OVER1] == 0 and J[0, JS_OVER2] == 0


def test_cost_of_transport_is_the_positive_work_per_metre_of_each_episode():
    from robofish_ros.evaluation.evaluate import evaluate

    res, s = evaluate("target", "builtin:td3-target", episodes=4)
    for e in res.episodes:
        assert e["positive_work_j"] > 0 and e["path_length_m"] > 1.0
        assert e["cost_of_transport_jpm"] == pytest.approx(e["positive_work_j"] / e["path_length_m"], rel=1e-15)
    succ = [e for e in res.episodes if e["success"]]
    assert s["cost_of_transport_jpm_mean_success"] == pytest.approx(
        np.mean([e["cost_of_transport_jpm"] for e in succ]), rel=1e-12)
    assert s["work_j_mean"] == pytest.approx(np.mean([e["work_j"] for e in res.episodes]), rel=1e-12)
    assert all(math.isnan(v) for k, v in joint_figures(None).items() if "work" in k)
