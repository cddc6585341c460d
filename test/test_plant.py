"""Plant in the loop: the estimator that makes the policy's observation from what a lab measures, the
commands sampled from the CPG's periods, and the graph driving a fish it does not simulate
(``run_stack.py --plant external`` against ``fish_plant`` behind a late, lossy link, with a blackout).
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robofish_ros.core import layout, params
from robofish_ros.core.estimator import PoseEstimator, tail_filters_update
from robofish_ros.core.sim import FishModel
from robofish_ros.nodes.wire import command_at

ROOT = Path(__file__).resolve().parents[1]
MODEL = FishModel.from_config()
P = MODEL.P


# ------------------------------------------------------------------ the pose estimator
def test_velocity_in_the_body_frame_and_yaw_rate_across_the_seam():
    """A fish crossing psi = pi (where the reported yaw jumps to -pi) at 0.2 rad/s while moving at (0.3, 0.1)
    m/s over ground: u, v are that velocity seen from its heading, r is 0.2 rad/s, not a 2 pi jump."""
    est = PoseEstimator(window=0.15)
    vx, vy, r = 0.3, 0.1, 0.2
    for i in range(30):
        t = 10.0 + 0.01 * i
        psi = math.pi - 0.03 + r * 0.01 * i
        est.add(t, 1.0 + vx * 0.01 * i, -2.0 + vy * 0.01 * i, math.atan2(math.sin(psi), math.cos(psi)))
    u, v, rr = est.velocity()
    psi = math.pi - 0.03 + r * 0.29
    assert u == pytest.approx(math.cos(psi) * vx + math.sin(psi) * vy, abs=1e-9)
    assert v == pytest.approx(-math.sin(psi) * vx + math.cos(psi) * vy, abs=1e-9)
    assert rr == pytest.approx(r, abs=1e-9)
    assert est.path == pytest.approx(math.hypot(vx, vy) * 0.29, rel=1e-9)
    assert len(est.samples) == 16  # the window: 0.15 s of 10 ms samples, both ends in


def test_a_reordered_pose_is_refused_and_a_jump_starts_afresh():
    est = PoseEstimator(window=0.2, jump_speed=10.0)
    assert est.velocity() == (0.0, 0.0, 0.0)  # nothing yet
    assert est.add(1.00, 0.0, 0.0, 0.0) and est.add(1.01, 0.005, 0.0, 0.0)
    assert not est.add(1.005, 0.002, 0.0, 0.0)  # older than the last: a link that reordered
    assert est.velocity()[0] == pytest.approx(0.5)
    assert est.add(1.02, 3.0, 0.0, 0.0)  # 300 m/s: the fish was placed by hand
    assert est.jumps == 1 and len(est.samples) == 1 and est.velocity() == (0.0, 0.0, 0.0)
    assert est.path == pytest.approx(0.005)  # the jump is no swimming
    assert est.add(1.03, -3.0, 0.0, 0.0) and est.jumps == 2
    with pytest.raises(ValueError):
        PoseEstimator(window=0.0)


# ------------------------------------------------------------------ the tail filters
def test_tail_filters_hand_case():
    """Joint 1 turning at w with both joints at 0: the tip moves sideways at (L1 + L2) w; from rest each
    filter moves by the exact factor 1 - exp(-dt / tau), the energy integral by y_dot_lp^2 dt."""
    s = np.zeros(layout.STATE_DIM)
    w, dt = 1.5, 0.02
    tail_filters_update(s, 0.0, 0.0, w, 0.0, dt, P)
    vtip = (P[params.P_L1] + P[params.P_L2]) * w
    ydot = vtip * (1.0 - math.exp(-dt / P[params.P_TAU_YDOT]))
    assert s[layout.YDOT_LP] == pytest.approx(ydot, rel=1e-12)
    assert s[layout.TIPV_SQ] == pytest.approx(vtip**2 * (1.0 - math.exp(-dt / P[params.P_TAU_EST])), rel=1e-12)
    assert s[layout.TIP_MEAN] == 0.0 and s[layout.TIP_VAR] == 0.0  # the tip on the axis
    assert s[layout.ENERGY] == pytest.approx(ydot**2 * dt, rel=1e-12)
    before = s.copy()
    tail_filters_update(s, 0.3, 0.1, 0.0, 0.0, 0.0, P)  # no time, no change
    assert np.array_equal(s, before)
    # the tip held off the axis: the running mean moves toward it by the same factor each time
    from robofish_ros.core.dynamics import tail_points

    s = np.zeros(layout.STATE_DIM)
    ytip, g = tail_points(0.3, 0.0, P)[5], 1.0 - math.exp(-dt / P[params.P_TAU_MEAN])
    for _ in range(2):
        tail_filters_update(s, 0.3, 0.0, 0.0, 0.0, dt, P)
    assert s[layout.TIP_MEAN] == pytest.approx(ytip * (1.0 - (1.0 - g) ** 2), rel=1e-12)
    s = before
    assert np.array_equal(s, before)


def test_tail_filters_from_sampled_joints_follow_the_models_own():
    """The estimator fed the simulated servos' angles and speeds at 100 Hz (what joint_states carries) gives
    f_hat, A_hat and y_dot_tail close to those the model integrates within its RK4 steps."""
    S = MODEL.initial_state(1)[0]
    inp = MODEL.inputs(1, lam=0.0, kappa=1.0)[0]
    F = MODEL.current_period(np.zeros(layout.CURRENT_DIM), 0.0, 1)
    est = np.zeros(layout.STATE_DIM)
    joints, t, ydot = None, 0.0, []
    for _ in range(1200):  # 12 s of CPG swimming, one physics step at a time
        S, K = MODEL.cpg_period(S, inp, 1)
        S, t = MODEL.body_period(S, t, K, F, 1)
        if joints is not None:
            tail_filters_update(est, *joints, MODEL.dt, P)
        joints = MODEL.servo_state(S, K[-1], layout.MODE_CPG)
        ydot.append((S[layout.YDOT_LP], est[layout.YDOT_LP]))
    f_model, f_est = MODEL.beat_frequency(S[None, :])[0], MODEL.beat_frequency(est[None, :])[0]
    a_model, a_est = MODEL.beat_amplitude(S[None, :])[0], MODEL.beat_amplitude(est[None, :])[0]
    assert f_model > 1.0 and a_model > 0.02  # swimming
    assert f_est == pytest.approx(f_model, rel=0.03)
    assert a_est == pytest.approx(a_model, rel=0.03)
    y = np.asarray(ydot[600:])
    assert np.sqrt(np.mean((y[:, 0] - y[:, 1]) ** 2)) < 0.15 * np.sqrt(np.mean(y[:, 0] ** 2))
    assert est[layout.ENERGY] == pytest.approx(S[layout.ENERGY], rel=0.05)


# ------------------------------------------------------------------ commands from the CPG's periods
def test_commands_are_sampled_between_the_steps_of_the_period_in_hand():
    n = 10
    K = np.zeros((4 * n + 1, layout.CMD_DIM))
    K[:, 0] = np.arange(4 * n + 1) * 0.0025  # joint 1 at step j: 0.01 j
    K[:, 1] = -np.arange(4 * n + 1) * 0.005  # joint 2: -0.02 j
    periods = [(0.0, 0.1, K)]
    assert command_at(periods, 0.025, 0.01, n, (9.0, 9.0)) == pytest.approx((0.025, -0.05))
    assert command_at(periods, 0.0, 0.01, n, (9.0, 9.0)) == pytest.approx((0.0, 0.0))
    assert command_at(periods, 0.0999, 0.01, n, (9.0, 9.0)) == pytest.approx((0.0999, -0.1998))
    assert command_at(periods, 0.3, 0.01, n, (9.0, 9.0)) == (K[-1, 0], K[-1, 1])  # past them all: the last held
    assert command_at(periods, -0.01, 0.01, n, (9.0, 9.0)) == (9.0, 9.0)  # before them: what was held
    assert command_at([], 0.05, 0.01, n, (1.0, 2.0)) == (1.0, 2.0)


# ------------------------------------------------------------------ the graph and an external fish
@pytest.mark.timeout(300)
def test_the_graph_drives_an_external_fish_through_a_lossy_link_and_a_blackout(tmp_path):
    """One target episode in wall-clock time against fish_plant (30 +- 10 ms each way, 5 % loss, a 1 s
    motion-capture blackout 3 s in): the fish reaches the target; the watchdog trips once, puts the tail in
    neutral (commands of exactly 0 rad) and lets the commands resume; the commands go out at 50 Hz."""
    from test_interop import graph_env

    from robofish_ros.bag.reader import open_bag

    env = graph_env()
    plant = subprocess.Popen([sys.executable, "-m", "robofish_ros.nodes.fish_plant", "--ros-args",
                              "-p", "latency:=0.03", "-p", "jitter:=0.01", "-p", "loss:=0.05", "-p", "blackout:=1.0",
                              "-p", "blackout_at:=3.0"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        r = subprocess.run([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--plant", "external",
                            "--episodes", "1", "--out", str(tmp_path / "run"), "--json"], env=env,
                           capture_output=True, text=True, timeout=240)
    finally:
        plant.terminate()
        plant_out = plant.communicate(timeout=30)[0]
    assert r.returncode == 0, r.stderr[-3000:] + plant_out[-2000:]
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["success_rate"] == 1.0, s
    log = (tmp_path / "run" / "logs" / "plant_interface.log").read_text()
    assert log.count("watchdog: no fresh pose or joint state") == 1, log[-3000:]
    assert log.count("commands resume") == 1, log[-3000:]
    with open_bag(tmp_path / "run" / "bag") as b:
        cmds = [tuple(m.data) for _, _, m in b.messages(["/forward_position_controller/commands"])]
        trips = [int(kv.value) for _, _, m in b.messages(["/diagnostics"]) for st in m.status
                 if st.name == "/plant_interface" for kv in st.values if kv.key == "watchdog_trips"]
    t_ep = s["arrival_time_mean_s"]
    assert 0.85 * 50 * t_ep <= len(cmds) <= 1.15 * 50 * (t_ep + 1.0), (len(cmds), t_ep)
    neutral = sum(1 for c in cmds if c == (0.0, 0.0))
    assert 0.3 * 50 <= neutral <= 1.2 * 50, neutral  # about the blackout less the watchdog's 0.3 s
    assert trips and trips[-1] == 1


def test_bad_flags_are_refused_in_one_line_before_anything_starts():
    for cmd, text in (([sys.executable, "-m", "robofish_ros.cli", "bench", "plant", "--sweep-latency-ms", "30,x"],
                       "--sweep-latency-ms: expected comma-separated latencies in [0, 2000] ms"),
                      ([sys.executable, "-m", "robofish_ros.cli", "bench", "plant", "--loss", "1.5"], "--loss"),
                      ([sys.executable, str(ROOT / "scripts" / "run_stack.py"), "--plant", "external",
                        "--real-time-factor", "2"], "--plant external runs in wall-clock time")):
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr, r.stderr
