"""The joint servo every controller drives through (core/actuator.py): off, it is the model of before
to the bit; on, no RK4 stage of a benchmark episode leaves its torque-speed envelope, straight CPG
swimming never touches it, and RK4 still converges to an independent solver at fourth order."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from robofish_ros.core import config
from robofish_ros.core import currents
from robofish_ros.core import layout
from robofish_ros.core import params
from robofish_ros.core.actuator import demand, envelope_scale, knee_limit
from robofish_ros.core.integrator import FLAGS_ALL, advance, rhs_py
from robofish_ros.core.joint_load import drag_torques
from robofish_ros.core.sim import FishModel

sys.path.insert(0, str(Path(__file__).parent))
from actuator_reference import trajectories  # noqa: E402

FIXTURE = Path(__file__).parent / "fixtures" / "model_before_actuator.npz"


@pytest.fixture(scope="module")
def model_on():
    return FishModel.from_config(config.default().override("fish.joint_actuator.envelope", 1))


@pytest.fixture(scope="module")
def model_off():
    """The envelope switched off (before the speed envelope and the torque-limited servo): the model before the actuator."""
    return FishModel.from_config(config.default().override("fish.joint_actuator.envelope", 0))


def test_the_torque_limited_servo_is_the_default(model):
    assert model.P[params.P_ACT_ON] == 2.0


def test_envelope_off_is_the_model_before_the_actuator_to_the_bit(model_off):
    """400 RK4 steps of a CPG fish (hard turns past the joint knee, kappa 0.6-1.4, a gust) and of a
    direct-drive fish (3 Hz commands beyond the +-30 deg range) equal, bit for bit, the states the
    model wrote before the actuator existed (test/actuator_reference.py, commit ad70357)."""
    model = model_off
    assert model.P[params.P_ACT_ON] == 0.0
    ref = np.load(FIXTURE, allow_pickle=False)
    inp, states = trajectories(model, layout, currents)
    assert np.array_equal(inp, ref["inputs"])
    old = ref["states"].shape[-1]  # the states the servos' speeds were added behind stay zero there
    assert np.array_equal(states[..., :old].view(np.int64), ref["states"].view(np.int64))
    assert not states[..., old:].any()
    # and the reference is not trivial: both fish moved, the CPG one past the knee
    assert np.abs(states[-1, :, layout.X]).min() > 0.05
    th = model.joint_angles(states[:, 0], np.repeat(ref["inputs"][:1, 0], len(states), axis=0))
    assert np.abs(th[:, 0]).max() > model.P[params.P_JOINT_KNEE]


@pytest.mark.parametrize("envelope", [1, 2])
def test_the_servo_models_keep_their_bits(envelope):
    """The same schedule through the speed envelope (1) and the torque-limited servo (2, the default)
    equals, bit for bit, what commit e21c05a wrote (test/actuator_reference.py), before the simulator's
    speed-ups (the links' trigonometry and drag once a stage, exp of each CIN once a call, one work
    array a period): each was to keep every bit, so the shipped policies and the seeds studies stand."""
    model = FishModel.from_config(config.default().override("fish.joint_actuator.envelope", envelope))
    ref = np.load(FIXTURE.with_name(f"model_envelope_{envelope}.npz"), allow_pickle=False)
    inp, states = trajectories(model, layout, currents)
    assert np.array_equal(inp, ref["inputs"])
    assert np.array_equal(states.view(np.int64), ref["states"].view(np.int64))
    # not trivial: the torque-limited servos saturated somewhere on the way (their lag moved off zero)
    assert np.abs(states[:, 0, layout.SERVO1]).max() > 0.0


def test_envelope_on_changes_those_trajectories(model_on):
    """The same schedule with the envelope on: the servos limit both fish (the switch does something)."""
    ref = np.load(FIXTURE, allow_pickle=False)
    _, states = trajectories(model_on, layout, currents)
    assert np.abs(states[-1, :, :ref["states"].shape[-1]] - ref["states"][-1]).max(axis=1).min() > 1e-3


def test_knee_limit_shape():
    """Identity to the knee, never beyond the top, continuous in value and slope, odd, monotone."""
    top, knee = 1.0, 0.9
    x = np.linspace(-5, 5, 4001)
    out = np.array([knee_limit(v, top, knee) for v in x])
    inside = np.abs(x) <= knee * top
    assert np.array_equal(out[inside], x[inside])
    assert np.all(np.abs(out) <= top) and np.abs(out[np.abs(x) < 2]).max() < top
    assert np.allclose(out, -out[::-1])
    slope = np.diff(out) / np.diff(x)
    assert np.all(slope >= 0) and np.abs(np.diff(slope)).max() < 0.05  # no kink: a slope jump would be ~1


def test_demand_is_one_on_the_torque_speed_line(model_on):
    """rho = 1 where the drag of the demanded speed equals what the servo gives at that speed; the
    drag is quadratic in the rates, so scaling the rates by 1 / rho lands on the envelope."""
    P = model_on.P
    stall, w0 = P[params.P_ACT_STALL], P[params.P_ACT_NO_LOAD]
    k1, k2 = params.sweep_load_coefficients(P)
    # joint 2 alone, straight tail: M_2 = k_2 w^2 (the single-joint sizing law)
    w = params.loaded_top_speed(k2, stall, w0)
    _, m2 = drag_torques(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, w, P)
    assert m2 == pytest.approx(k2 * w * w, rel=1e-12)
    assert demand(w, m2, P) == pytest.approx(1.0, rel=1e-12)
    w = params.loaded_top_speed(k1, stall, w0)
    m1, _ = drag_torques(0.0, 0.0, 0.0, 0.0, 0.0, w, 0.0, P)
    assert demand(w, m1, P) == pytest.approx(1.0, rel=1e-12)
    # any demanded motion, scaled by 1 / rho_j, sits on joint j's envelope
    for th1, th2, w1, w2 in ((0.3, -0.4, 9.0, -4.0), (-0.2, 0.5, -3.0, 12.0)):
        m = drag_torques(0.0, 0.0, 0.0, th1, th2, w1, w2, P)
        for j, wj in enumerate((w1, w2)):
            r = demand(wj, m[j], P)
            ms = drag_torques(0.0, 0.0, 0.0, th1, th2, w1 / r, w2 / r, P)[j]
            assert abs(ms) == pytest.approx(stall * (1 - abs(wj / r) / w0), rel=1e-9)


def test_envelope_scale_is_one_below_the_knee_and_with_the_envelope_off(model_off, model_on):
    assert envelope_scale(0.1, 0.1, 2.0, 2.0, model_on.P) == 1.0
    assert envelope_scale(0.1, 0.1, 200.0, 200.0, model_off.P) == 1.0
    assert 0.0 < envelope_scale(0.1, 0.1, 20.0, 20.0, model_on.P) < 0.5


def _load_and_demand(P, stages):
    """Per stage and joint: the drag of the stage's servo rates (body at rest) and its demand rho."""
    m = np.array([drag_torques(0.0, 0.0, 0.0, *row, P) for row in stages])
    rho = np.array([[demand(w, mm, P) for w, mm in zip(rw, rm)] for rw, rm in zip(stages[:, 2:4], m)])
    return np.abs(m), rho


class _StageChecked(FishModel):
    """The split integration, fish by fish, recording the servos' kinematics at every RK4 stage: the
    plant side's RK4 written out here, checked against ``body_period`` to the bit every period."""

    def advance(self, S, T, INP, CP, n_steps, flags=FLAGS_ALL):
        from robofish_ros.core.integrator import body_rhs

        for b in range(S.shape[0]):
            s, K = self.cpg_period(S[b], INP[b], n_steps)
            F = self.current_period(CP[b], T[b], n_steps)
            mode = INP[b, layout.IN_MODE]
            x = s.copy()
            side = list(layout.BODY_SIDE)
            dt = self.dt
            for j in range(n_steps):
                ks, tmp = [], x.copy()
                for st, (w, f) in enumerate(((0.0, 2 * j), (0.5, 2 * j + 1), (0.5, 2 * j + 1), (1.0, 2 * j + 2))):
                    ds = np.zeros(layout.STATE_DIM)
                    self.stages.append(body_rhs(tmp, K[4 * j + st], mode, F[f, 0], F[f, 1], self.P, flags, ds)[:4])
                    ks.append(ds)
                    if st < 3:
                        tmp = x.copy()
                        tmp[side] = x[side] + (dt if st == 2 else 0.5 * dt) * ds[side]
                x[side] = x[side] + dt / 6.0 * (ks[0][side] + 2.0 * ks[1][side] + 2.0 * ks[2][side] + ks[3][side])
            S[b], T[b] = self.body_period(s, T[b], K, F, n_steps, flags, mode)
            assert np.array_equal(x, S[b])


def _run_benchmark(spec, episodes, cfg):
    from robofish_ros.control import load_policy
    from robofish_ros.core.tasks import BatchTask
    from robofish_ros.core import protocols

    pr = protocols.build("target", 0, cfg).head(episodes)
    pol = load_policy(spec, task="target", cfg=cfg)
    task = BatchTask("target", len(pr), cfg=cfg, direct=pol.direct, episode_time=pr.time_limit)
    base = task.model
    task.model = _StageChecked(P=base.P, dt=base.dt, cin0=base.cin0)
    object.__setattr__(task.model, "stages", [])
    for i, (sc, seed) in enumerate(zip(pr.scenarios, pr.noise_seeds)):
        task.reset_one(i, seed=seed, scenario=sc)
    obs, info = task.reset_obs(np.arange(len(pr)))
    pol.reset(len(pr))
    alive = np.ones(len(pr), bool)
    for _ in range(task.max_steps):
        obs, _, term, trunc, info = task.step(np.asarray(pol.act(obs, info)).reshape(len(pr), -1), active=alive)
        alive &= ~(term | trunc)
        if not alive.any():
            break
    return np.array(task.model.stages), task.model.P


@pytest.mark.parametrize("spec", ["builtin:td3nocpg-target", "builtin:td3-target"])
def test_no_rk4_stage_of_a_benchmark_episode_leaves_the_envelope(spec):
    """Envelope on, the first episodes of the target benchmark: at every RK4 stage each joint is
    inside its envelope (the links' drag at the stage's joint angles and rates, body at rest -- the
    load the servo model takes -- is at most stall (1 - |w| / w0)); the envelope is really reached,
    and every joint stays inside its mechanical limit."""
    cfg = config.default().override("fish.joint_actuator.envelope", 1)
    stages, P = _run_benchmark(spec, 6, cfg)
    load, rho = _load_and_demand(P, stages)
    assert np.all(load <= P[params.P_ACT_STALL] * (1 - np.abs(stages[:, 2:4]) / P[params.P_ACT_NO_LOAD]) * (1 + 1e-12))
    assert np.all(rho <= 1.0 + 1e-12)
    assert np.all(np.abs(stages[:, :2]) < P[params.P_JOINT_LIMIT])
    assert rho.max() > (0.95 if spec == "builtin:td3nocpg-target" else 0.8)  # not vacuous


def test_straight_cpg_swimming_never_touches_the_envelope(model_off, model_on):
    """Lambda 0, kappa 1 for 30 s (the calibration swim at 1.46 Hz): with the envelope on the servos
    never lag their commands (the lag stays 0.0 exactly), so theta_j is eq. 14's and every state is
    the envelope-off model's to the bit; the demand stays below the knee."""
    model = model_off
    S_on, S_off = model_on.initial_state(1), model.initial_state(1)
    T_on, T_off = np.zeros(1), np.zeros(1)
    INP, CP = model.inputs(1), np.zeros((1, layout.CURRENT_DIM))
    rho = 0.0
    for _ in range(300):
        model_on.advance(S_on, T_on, INP, CP, 10)
        model.advance(S_off, T_off, INP, CP, 10)
        th1, th2, w1, w2 = model_on.joint_kinematics(S_on[0], INP[0])
        m = drag_torques(0.0, 0.0, 0.0, th1, th2, w1, w2, model_on.P)
        rho = max(rho, demand(w1, m[0], model_on.P), demand(w2, m[1], model_on.P))
    assert S_on[0, layout.SERVO1] == 0.0 and S_on[0, layout.SERVO2] == 0.0
    assert np.array_equal(S_on.view(np.int64), S_off.view(np.int64))
    assert 0.5 < rho < model_on.P[params.P_ACT_KNEE]  # joint 1 asks for ~83 % of the envelope
    assert 1.41 < model_on.beat_frequency(S_on)[0] < 1.51


def _rk4_vs_solve_ivp(model, dt, t_end, inp):
    cp = np.zeros(layout.CURRENT_DIM)
    s0 = model.initial_state(1)[0]
    s0[layout.U] = 0.2
    ref = solve_ivp(rhs_py, (0.0, t_end), s0, method="DOP853", rtol=1e-12, atol=1e-14, args=(inp, cp, model.P, FLAGS_ALL))
    S = s0.reshape(1, -1).copy()
    advance(S, np.zeros(1), dt, int(round(t_end / dt)), inp.reshape(1, -1), cp.reshape(1, -1), model.P, FLAGS_ALL)
    return S[0], ref.y[:, -1]


@pytest.mark.parametrize("drive", ["cpg", "direct"])
def test_rk4_agrees_with_solve_ivp_against_the_envelope(model_on, drive):
    """Envelope on and reached (a fast hard CPG turn; a held 25 deg direct-drive step), RK4 converges to
    DOP853 at fourth order (the limit is continuous in value and slope) and agrees to 1e-8 at fine dt."""
    if drive == "cpg":
        inp = model_on.inputs(1, lam=6.0, kappa=1.4)[0]
    else:
        inp = model_on.inputs(1, mode=layout.MODE_DIRECT, cmd1=math.radians(25.0), cmd2=math.radians(-25.0))[0]
    # the envelope is reached on this input: the servos lag, or turn slower than asked
    S = model_on.initial_state(1)
    S[0, layout.U] = 0.2
    lag, slowest = 0.0, 1.0
    for _ in range(150):
        advance(S, np.zeros(1), 0.01, 1, inp.reshape(1, -1), np.zeros((1, layout.CURRENT_DIM)), model_on.P, FLAGS_ALL)
        th1, th2 = model_on.joint_angles(S, inp.reshape(1, -1))[0]
        lag = max(lag, abs(S[0, layout.SERVO1]))
        if drive == "direct":
            tau = model_on.P[params.P_TAU_SERVO]
            slowest = min(slowest, envelope_scale(th1, th2, (inp[layout.IN_CMD1] - th1) / tau,
                                                  (inp[layout.IN_CMD2] - th2) / tau, model_on.P))
    assert lag > math.radians(1.0) if drive == "cpg" else slowest < 0.9
    errs = []
    for dt in (0.01, 0.005, 0.0005):
        ours, ref = _rk4_vs_solve_ivp(model_on, dt, 1.5, inp)
        errs.append(np.max(np.abs(ours - ref) / np.maximum(np.abs(ref), 1.0)))
    assert errs[0] / errs[1] > 12.0, errs
    assert errs[2] < 1e-8, errs


def test_envelope_switch_is_checked(tmp_path):
    import shutil

    d = tmp_path / "cfg"
    shutil.copytree(config.config_dir(), d)
    f = d / "fish.yaml"
    text = f.read_text()
    assert "envelope:         {value: 2," in text  # the replace below must hit
    f.write_text(text.replace("envelope:         {value: 2,", "envelope:         {value: 3,"))
    with pytest.raises(config.ConfigError, match=r"fish.yaml: joint_actuator.envelope = 3: must be a whole number in \[0, 2\]"):
        config.load(d)


def test_the_cheap_load_bound_is_an_upper_bound(model_on, rng):
    """envelope_scale skips the exact drag when a bound of it is below the knee: the bound must hold."""
    P = model_on.P
    L1, L2 = P[params.P_L1], P[params.P_L2]
    k = 0.5 * P[params.P_RHO] * max(P[params.P_CN], P[params.P_CT])
    for th1, th2, w1, w2 in rng.uniform([-0.7, -0.7, -15, -15], [0.7, 0.7, 15, 15], size=(2000, 4)):
        m1, m2 = drag_torques(0.0, 0.0, 0.0, th1, th2, w1, w2, P)
        v1, v2 = 0.5 * L1 * abs(w1), L1 * abs(w1) + 0.5 * L2 * abs(w1 + w2)
        f2 = k * P[params.P_AREA2] * v2 * v2
        assert abs(m1) <= (k * P[params.P_AREA1] * v1 * v1 * 0.5 * L1 + f2 * (L1 + 0.5 * L2)) * (1 + 1e-12)
        assert abs(m2) <= f2 * 0.5 * L2 * (1 + 1e-12)
