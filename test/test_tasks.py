"""Task environments: rewards term by term (Table A1), termination, reproducibility, Gymnasium API."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import robofish_ros.envs  # noqa: F401  (registers the ids)
from robofish_ros.core import config, layout
from robofish_ros.core.scenarios import Scenario
from robofish_ros.core.tasks import BatchTask, safety_reward, station_reward, target_reward
from robofish_ros.envs import ENV_IDS, RoboFishEnv, RoboFishVectorEnv


def weights(section):
    return dict(config.default()[f"tasks.{section}"])


def only(w, key):
    """All weights zero but one: isolates a single Table A1 term."""
    return {k: (v if k == key else 0.0) for k, v in w.items()}


STATE = dict(d_prev=5.0, d=4.96, e_psi=0.3, v_p=0.4, v=0.05, r=0.2, lam=1.5, lam_prev=1.0, ydot=0.3, success=False)


@pytest.mark.parametrize("section", ["reward_target", "reward_obstacle"])
def test_target_reward_terms(section):
    w = weights(section)
    s = STATE
    expect = {
        "w_d": w["w_d"] * 0.04, "w_h": w["w_h"] * math.cos(0.3), "w_v": w["w_v"] * 0.4,
        "w_s": -w["w_s"] * 0.05 ** 2, "w_r": -w["w_r"] * 0.2 ** 2, "w_lambda": -w["w_lambda"] * 1.5 ** 2,
        "w_dlambda": -w["w_dlambda"] * 0.5 ** 2, "w_e": -w["w_e"] * 0.3 ** 2, "w_t": -w["w_t"], "R_g": 0.0,
    }
    for k, e in expect.items():
        assert target_reward(only(w, k), **s) == pytest.approx(e, rel=1e-12), k
    assert target_reward(only(w, "R_g"), **{**s, "success": True}) == pytest.approx(w["R_g"])
    assert target_reward(w, **s) == pytest.approx(sum(expect.values()), rel=1e-12)
    if section == "reward_target":  # Table A1 task 1 values, as printed
        assert (w["w_d"], w["w_h"], w["w_v"], w["w_s"], w["w_r"], w["w_lambda"], w["w_dlambda"], w["w_e"], w["w_t"],
                w["R_g"]) == (2.0, 1.0, 0.85, 0.5, 0.1, 0.015, 0.06, 0.02, 0.02, 50.0)


def test_safety_reward_terms():
    w = weights("reward_obstacle")
    args = dict(e_free=0.2, e_obs=0.4, rho=0.6, eta=0.3, recovery=0.02, safe_passes=1)
    expect = {"w_f": w["w_f"] * math.cos(0.2), "w_0": -w["w_0"] * math.cos(0.4) * 0.6, "w_n": -w["w_n"] * 0.3,
              "w_c": w["w_c"] * 0.02, "R_cp": w["R_cp"]}
    for k, e in expect.items():
        assert safety_reward(only(w, k), **args) == pytest.approx(e, rel=1e-12), k
    # an obstacle behind the fish (cos e_obs < 0) costs nothing
    assert safety_reward(only(w, "w_0"), **{**args, "e_obs": 2.5}) == 0.0
    assert (w["w_f"], w["w_0"], w["w_n"], w["w_c"], w["R_cp"], w["R_coll"]) == (0.8, 0.4, 1.6, 0.8, 15.0, -200.0)


def test_station_reward_terms():
    w = weights("reward_station")
    args = dict(d_prev=0.2, d=0.15, inside=True, speed_sq=0.01, r=0.3, ydot=0.4)
    expect = {"w_app": w["w_app"] * 0.05, "w_dist": -w["w_dist"] * 0.15, "w_st": w["w_st"], "w_v": -w["w_v"] * 0.01,
              "w_r": -w["w_r"] * 0.09, "w_e": -w["w_e"] * 0.16, "w_t": -w["w_t"]}
    for k, e in expect.items():
        assert station_reward(only(w, k), **args) == pytest.approx(e, rel=1e-12), k
    assert station_reward(only(w, "w_st"), **{**args, "inside": False}) == 0.0
    assert (w["w_dist"], w["w_app"], w["w_st"], w["w_v"], w["w_r"], w["w_e"], w["w_t"]) == (4.0, 1.0, 2.0, 0.1, 0.1, 0.02, 0.01)


def test_env_reward_is_eq_32_of_the_step():
    """The reward an episode returns is eq. 32 written out here term by term on the info it returns."""
    env = RoboFishEnv("target")
    env.reset(seed=3, options={"scenario": Scenario(start=(0, 0, 0), target=(4.0, 1.0))})
    prev = math.hypot(4.0, 1.0)  # the distance at the start
    lam_prev = 0.0
    for action in (0.6, 0.6, -0.2):
        obs, rew, *_, info = env.step(np.array([action]))
        w = weights("reward_target")
        c, s = math.cos(info["psi"]), math.sin(info["psi"])
        vx, vy = c * info["u"] - s * info["v"], s * info["u"] + c * info["v"]
        g = np.array(info["target"]) - [info["x"], info["y"]]
        vp = (vx * g[0] + vy * g[1]) / np.hypot(*g)
        e = math.atan2(g[1], g[0]) - info["psi"]
        lam = info["lambda"]
        want = (w["w_d"] * (prev - info["distance"]) + w["w_h"] * math.cos(e) + w["w_v"] * vp - w["w_s"] * info["v"] ** 2
                - w["w_r"] * info["r"] ** 2 - w["w_lambda"] * lam ** 2 - w["w_dlambda"] * (lam - lam_prev) ** 2
                - w["w_e"] * info["ydot_tail"] ** 2 - w["w_t"])
        assert rew == pytest.approx(want, rel=1e-9)
        assert lam == pytest.approx(np.clip(action * 3.0, lam_prev - 0.5, lam_prev + 0.5))  # eq. 26 rate limit
        prev, lam_prev = info["distance"], lam


def test_station_reward_of_the_step():
    """Eq. 35 on the info of a station-keeping step in a current (speed over ground, not through water)."""
    env = RoboFishEnv("station")
    env.reset(seed=2)
    prev = env.core.d_prev[0]
    for _ in range(3):
        obs, rew, *_, info = env.step(np.array([0.3, -0.4]))
        w = weights("reward_station")
        c, s = math.cos(info["psi"]), math.sin(info["psi"])
        ug = np.array([info["u"] + c * info["current"][0] + s * info["current"][1],
                       info["v"] - s * info["current"][0] + c * info["current"][1]])
        d = info["distance"]
        want = (w["w_app"] * (prev - d) - w["w_dist"] * d + w["w_st"] * (d <= 0.25) - w["w_v"] * float(ug @ ug)
                - w["w_r"] * info["r"] ** 2 - w["w_e"] * info["ydot_tail"] ** 2 - w["w_t"])
        assert rew == pytest.approx(want, rel=1e-9) and info["in_station"] == (d <= 0.25)
        prev = d


@pytest.mark.parametrize("env_id", list(ENV_IDS.values()))
def test_gymnasium_check_env(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(gym.make(env_id).unwrapped)


@pytest.mark.parametrize("task", ["target", "obstacle", "station"])
def test_direct_mode_env(task):
    env = RoboFishEnv(task, direct=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env)
    obs, info = env.reset(seed=0)
    assert env.action_space.shape == (2,)
    for _ in range(20):
        obs, r, term, trunc, info = env.step(np.array([1.0, -1.0]))
    lim = math.radians(config.default().num("fish.joint_servo.angle_limit"))
    assert info["theta1"] == pytest.approx(lim, rel=1e-3) and info["theta2"] == pytest.approx(-lim, rel=1e-3)


def test_observation_dims_and_spaces():
    assert RoboFishEnv("target").observation_space.shape == (12,)
    assert RoboFishEnv("obstacle").observation_space.shape == (27,)
    assert RoboFishEnv("station").observation_space.shape == (12,)
    assert RoboFishEnv("target").action_space.shape == (1,)
    assert RoboFishEnv("station").action_space.shape == (2,)


def run(env, actions, seed, scenario=None):
    obs, info = env.reset(seed=seed, options={"scenario": scenario} if scenario else None)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(np.append(obs, r))
        if term or trunc:
            break
    return out


def test_episode_reproducible_from_seed_and_actions():
    acts = np.random.default_rng(0).uniform(-1, 1, (120, 1))
    a = run(RoboFishEnv("obstacle"), acts, seed=11)
    b = run(RoboFishEnv("obstacle"), acts, seed=11)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    c = run(RoboFishEnv("obstacle"), acts, seed=12)
    assert not np.array_equal(a[0], c[0])


def test_batched_episode_equals_single_episode():
    """Fish i of a batch evolves exactly as the same episode alone (no cross-talk)."""
    acts = np.random.default_rng(1).uniform(-1, 1, (60, 3, 2))
    batch = BatchTask("station", 3)
    single = BatchTask("station", 1)
    for i, s in enumerate((5, 6, 7)):
        batch.reset_one(i, seed=s)
    single.reset_one(0, seed=6)
    for a in acts:
        ob, rb, *_ = batch.step(a)
        os_, rs, *_ = single.step(a[1:2])
        np.testing.assert_array_equal(ob[1], os_[0])
        assert rb[1] == rs[0]


def test_success_terminates_and_pays_goal_reward():
    env = RoboFishEnv("target")
    env.reset(seed=0, options={"scenario": Scenario(start=(0, 0, 0), target=(0.8, 0.0))})
    for k in range(100):
        obs, r, term, trunc, info = env.step(np.array([0.0]))
        if term:
            break
    assert term and info["success"] and info["distance"] <= 0.15 and r > 40.0
    with pytest.raises(RuntimeError):
        env.step(np.array([0.0]))


def test_collision_terminates_with_penalty():
    env = RoboFishEnv("obstacle")
    sc = Scenario(start=(0, 0, 0), target=(5.0, 0.0), circles=[[1.0, 0.0, 0.3]])
    env.reset(seed=0, options={"scenario": sc})
    for k in range(100):
        obs, r, term, trunc, info = env.step(np.array([0.0]))
        if term:
            break
    assert term and info["collision"] and not info["success"] and r < -150.0
    assert info["clearance"] <= 0.0 and info["x"] < 1.0


def test_timeout_and_early_stop():
    env = RoboFishEnv("target")
    sc = Scenario(start=(0, 0, 0), target=(-6.0, 0.0))
    env.reset(seed=0, options={"scenario": sc})
    for n in range(1, 400):  # bounded: a broken time limit fails here instead of hanging
        *_, term, trunc, info = env.step(np.array([0.0]))  # swims straight away from the target
        if term or trunc:
            break
    assert trunc and info["timeout"] and not info["early_stop"] and n == 300 and info["t"] == pytest.approx(30.0)
    env = RoboFishEnv("target", early_stop=True)
    env.reset(seed=0, options={"scenario": sc})
    for n in range(1, 301):
        *_, term, trunc, info = env.step(np.array([0.0]))
        if term or trunc:
            break
    assert trunc and info["early_stop"] and not info["timeout"] and n < 300


def test_info_carries_metric_quantities():
    env = RoboFishEnv("station")
    env.reset(seed=4)
    *_, info = env.step(np.array([0.0, 1.0]))
    for key in ("x", "y", "psi", "lambda", "kappa", "clearance", "ydot_tail", "theta1", "theta2", "energy",
                "path_length", "in_station", "current", "f_hat", "A_hat"):
        assert key in info
    assert info["kappa"] == pytest.approx(1.0 + 0.55 * math.tanh(1.0))
    assert np.hypot(*info["current"]) > 0.2


def test_vector_env_autoreset():
    env = RoboFishVectorEnv("target", num_envs=4)
    obs, info = env.reset(seed=0)
    assert obs.shape == (4, 12)
    seen_done = False
    for _ in range(320):
        obs, r, term, trunc, info = env.step(np.zeros((4, 1)))
        if (term | trunc).any():
            seen_done = True
            assert "final_obs" in info and info["_final_obs"].any()
            assert np.all(env.core.steps[term | trunc] == 0)  # already restarted
            break
    assert seen_done


def test_bad_inputs_are_rejected():
    with pytest.raises(ValueError, match=r"^unknown task 'swim'; choose one of \('target', 'obstacle', 'station'\)$"):
        BatchTask("swim")
    with pytest.raises(ValueError, match=r"^number of fish must be >= 1, got 0$"):
        BatchTask("target", 0)
    env = RoboFishEnv("target")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^actions must be finite$"):
        env.step(np.array([np.nan]))
    with pytest.raises(TypeError, match="Scenario"):
        env.reset(options={"scenario": {"start": (0, 0, 0)}})
    with pytest.raises(ValueError, match="at most"):
        env.reset(options={"scenario": Scenario(circles=np.ones((9, 3)))})


def test_batch_task_defaults_and_reset_state():
    """BatchTask defaults to CPG mode without the early stop; a reset clears the previous episode's inputs."""
    assert BatchTask("target").n == 1
    t = BatchTask("target", 1)
    assert t.act_dim == 1 and not t.direct and not t.early_stop
    t.reset_one(0, seed=0, scenario=Scenario(start=(0, 0, 0), target=(-6.0, 0.0)))
    for n in range(1, 400):  # swimming away: only the time limit ends it
        *_, term, trunc, info = t.step(np.zeros((1, 1)))
        if term[0] or trunc[0]:
            break
    assert n == 300 and info["timeout"][0]
    d = BatchTask("obstacle", 1, direct=True)
    d.reset_one(0, seed=0)
    d.step(np.array([[0.8, -0.6]]))
    d.reset_one(0, seed=1)
    obs, info = d.reset_obs(np.array([0]))
    assert obs[0, 11] == 0.0 and info["lambda"][0] == 0.0 and info["kappa"][0] == 1.0  # no stale joint command
    assert info["distance"][0] == pytest.approx(np.hypot(*(info["target"][0] - [info["x"][0], info["y"][0]])))
    o1, _ = BatchTask("target", 3).observe()
    o2, _ = BatchTask("target", 3).observe(np.arange(3))
    np.testing.assert_array_equal(o1, o2)


def test_obstacle_observation_carries_seeded_sensor_noise():
    """The beams the observation uses are the true ranges plus noise_std x the episode's own normal draws."""
    from robofish_ros.core import layout
    from robofish_ros.core.sensor import RangeSensor
    t = BatchTask("obstacle", 2)
    sc = Scenario(start=(0, 0, 0), target=(5.0, 0.0), circles=[[2.0, 0.3, 0.5]], rects=[[1.5, -1.2, 1.0, 0.4, 0.3]])
    for i in range(2):
        t.reset_one(i, seed=40 + i, scenario=sc)
    obs, ex = t.observe(np.array([0, 1]))
    s = RangeSensor.from_config()
    S = t.S
    true = s.true_ranges(S[:, layout.X], S[:, layout.Y], S[:, layout.PSI], t.circles, t.cmask, t.rects, t.rmask)
    for i in range(2):
        noise = np.random.default_rng(40 + i).standard_normal(11)
        want = np.clip(true[i] + s.noise_std * noise, 0.0, s.max_range).astype(np.float32)
        np.testing.assert_array_equal(ex["beams"][i], want.astype(np.float64))
        np.testing.assert_array_equal(obs[i, 12:23], (want.astype(np.float64) / s.max_range).astype(np.float32))
    assert not np.array_equal(ex["beams"][0], ex["beams"][1])  # each episode its own draws


def test_control_timing():
    from robofish_ros.core.tasks import control_timing
    assert control_timing(config.default(), 0.01) == (10, pytest.approx(0.1), 300)
    assert control_timing(config.default().override("tasks.control.period", 0.05), 0.01)[::2] == (5, 600)
    with pytest.raises(config.ConfigError, match=r"^tasks.control.period must be a whole number of "
                                                 r"fish.integration.dt steps$"):
        control_timing(config.default(), 0.03)  # a model step the config's period is no multiple of
    with pytest.raises(config.ConfigError, match=r"tasks\.yaml: control\.period = 0\.105: must be a whole number"):
        config.default().override("tasks.control.period", 0.105)  # the config's own step: refused at once


def test_collision_clearance_comes_from_the_config():
    """d_coll of the config: the same close start collides at once with d_coll = 5 cm, not with 0."""
    sc = Scenario(start=(0, 0, 0), target=(5.0, 0.0), circles=[[0.0, 0.2, 0.15]])  # hull clearance ~2.5 cm
    hits = []
    for d_coll in (0.0, 0.05):
        t = BatchTask("obstacle", 1, cfg=config.default().override("tasks.reward_obstacle.collision_clearance", d_coll))
        t.reset_one(0, seed=0, scenario=sc)
        *_, term, _, info = t.step(np.zeros((1, 1)))
        assert 0.0 < info["clearance"][0] < 0.05
        hits.append(bool(info["collision"][0]))
    assert hits == [False, True]


# ------------------------------------------------------------- mutation survivors closed
def test_a_new_scenario_replaces_every_obstacle_of_the_last_one():
    """reset_one clears the previous episode's obstacles: three circles, then one, then only rectangles."""
    t = BatchTask("obstacle", 1)
    t.reset_one(0, scenario=Scenario(start=(0.0, 0.0, 0.0), target=(6.0, 0.0),
                                     circles=np.array([[2.0, 0.5, 0.3], [3.0, -0.5, 0.3], [4.0, 0.0, 0.4]])))
    one = Scenario(start=(0.0, 0.0, 0.0), target=(6.0, 0.0), circles=np.array([[3.0, 2.0, 0.25]]))
    t.reset_one(0, scenario=one)
    assert int(t.cmask[0].sum()) == 1 and not t.rmask[0].any() and np.all(t.circles[0, 1:] == 0.0)
    # the clearance is to that one circle only: from the hull (within a body length of the CoM)
    c = float(t.clearance(np.array([0]))[0])
    assert np.hypot(3.0, 2.0) - 0.25 - 0.3 < c < np.hypot(3.0, 2.0) - 0.25
    t.reset_one(0, scenario=Scenario(start=(0.0, 0.0, 0.0), target=(6.0, 0.0),
                                     rects=np.array([[3.0, 3.0, 0.4, 0.4, 0.0]])))
    assert not t.cmask[0].any() and int(t.rmask[0].sum()) == 1 and np.all(t.circles[0] == 0.0)


def test_the_progress_state_starts_at_the_true_distance():
    t = BatchTask("target", 1)
    t.reset_one(0, scenario=Scenario(start=(1.0, 2.0, 0.3), target=(4.0, -2.0)))
    assert t.d_prev[0] == t.best_d[0] == pytest.approx(5.0)


def test_an_episode_that_succeeds_is_not_also_stopped_early():
    """With a window so short that every step lacks progress, the success step still terminates only."""
    cfg = config.default().override("tasks.early_stop.window", 0.1).override("tasks.early_stop.min_progress", 50.0)
    t = BatchTask("target", 2, cfg=cfg, early_stop=True)
    r = cfg.num("tasks.success.goal_radius")
    t.reset_one(0, scenario=Scenario(start=(0.0, 0.0, 0.0), target=(0.5 * r, 0.0)))  # succeeds at once
    t.reset_one(1, scenario=Scenario(start=(0.0, 0.0, 0.0), target=(6.0, 0.0)))  # no progress: early stop
    for _ in range(3):
        _, _, term, trunc, info = t.step(np.zeros((2, 1)))
        if trunc[1]:
            break
    assert term[0] and info["success"][0] and not trunc[0] and not info["early_stop"][0]
    assert trunc[1] and info["early_stop"][1] and not term[1]


def test_step_with_an_active_mask_integrates_only_those_fish():
    """active=mask: masked-out fish keep their state and time exactly; the others get the same
    state as a step of the whole batch (the fish are independent)."""
    a, b = BatchTask("target", 4), BatchTask("target", 4)
    for t in (a, b):
        for i in range(4):
            t.reset_one(i, seed=i)
    act = np.array([[0.3], [-0.5], [1.0], [0.0]])
    for _ in range(3):
        a.step(act)
        b.step(act)
    frozen_S, frozen_T = b.S[[1, 3]].copy(), b.T[[1, 3]].copy()
    a.step(act)
    b.step(act, active=np.array([True, False, True, False]))
    np.testing.assert_array_equal(b.S[[0, 2]], a.S[[0, 2]])
    np.testing.assert_array_equal(b.T[[0, 2]], a.T[[0, 2]])
    np.testing.assert_array_equal(b.S[[1, 3]], frozen_S)
    np.testing.assert_array_equal(b.T[[1, 3]], frozen_T)


def test_frequency_modulation_on_the_target_task():
    """td3-kappa: a second action sets kappa by eq. 28 (1 + k_f tanh(a)), the first the bias by eq. 26 (the
    target task's own, rate limited), against hand values; the fish then beats faster or slower."""
    cfg = config.default()
    k_f, lam_max = cfg.num("tasks.modulation.k_f"), cfg.num("tasks.modulation.lambda_max_target")
    dlam = cfg.num("tasks.modulation.dlambda_max")
    task = BatchTask("target", 3, frequency=True)
    assert task.act_dim == 2 and RoboFishEnv("target", frequency=True).action_space.shape == (2,)
    for i in range(3):
        task.reset_one(i, seed=i)
    task.reset_obs(np.arange(3))
    a = np.array([[0.1, 1.0], [-1.0, -0.5], [0.0, 7.0]])  # the last: beyond [-1, 1], clipped
    task.apply_action(a)
    kappa = task.INP[:, layout.IN_KAPPA]
    assert kappa == pytest.approx([1 + k_f * math.tanh(1.0), 1 - k_f * math.tanh(0.5), 1 + k_f * math.tanh(1.0)],
                                  abs=1e-15)
    assert task.lam == pytest.approx([min(0.1 * lam_max, dlam), -min(lam_max, dlam), 0.0], abs=1e-15)
    plain = BatchTask("target", 1)
    plain.reset_one(0, seed=0)
    plain.reset_obs(np.arange(1))
    plain.apply_action(np.array([[0.1]]))
    assert plain.INP[0, layout.IN_KAPPA] == 1.0
    for bad in (dict(task="station"), dict(task="target", direct=True)):
        with pytest.raises(ValueError, match="frequency"):
            BatchTask(n=1, frequency=True, **bad)
