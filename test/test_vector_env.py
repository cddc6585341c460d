"""The vector env's same-step autoreset (final_obs / final_info against the same episode alone) and
the training aid's early stops (station distance, target no-progress window)."""

import numpy as np
import pytest

from robofish_ros.core import config
from robofish_ros.core.scenarios import Scenario
from robofish_ros.envs import RoboFishEnv, RoboFishVectorEnv

CFG = config.default()
NEAR = Scenario(start=(0, 0, 0), target=(0.9, 0.0))  # reached in ~20 steps swimming straight
FAR = [Scenario(start=(0, 0, 0), target=(5.0, 2.0)), Scenario(start=(1, 1, 0.5), target=(-4.0, 3.0))]


def alone(scenario, steps):
    """The same episode in a single env: [(obs, info)] after reset and after each of ``steps`` steps."""
    env = RoboFishEnv("target")
    obs, info = env.reset(seed=0, options={"scenario": scenario})
    out = [(obs, info)]
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(np.array([0.0]))
        out.append((obs, info))
        if term or trunc:
            break
    return out


@pytest.fixture(scope="module")
def first_end():
    """Run fish 0 (near target) and two far fish until fish 0 succeeds."""
    env = RoboFishVectorEnv("target", num_envs=3)
    obs, _ = env.reset(seed=0, options={"scenarios": [NEAR, *FAR]})
    for k in range(1, 100):
        obs, rew, term, trunc, info = env.step(np.zeros((3, 1)))
        if (term | trunc).any():
            return env, k, obs, rew, term, trunc, info
    raise AssertionError("fish 0 never arrived")


def test_final_obs_is_the_last_observation_of_the_ended_episode(first_end):
    env, k, obs, rew, term, trunc, info = first_end
    ref = alone(NEAR, 100)
    assert len(ref) - 1 == k  # the episode ended at the same step as alone
    assert term.tolist() == [True, False, False] and not trunc.any()
    assert info["_final_obs"].tolist() == [True, False, False]
    np.testing.assert_array_equal(info["final_obs"][0], ref[-1][0])
    assert not np.array_equal(obs[0], info["final_obs"][0])  # the returned one starts the next episode


def test_final_info_holds_the_ended_episode_not_the_new_one(first_end):
    env, k, obs, rew, term, trunc, info = first_end
    last = alone(NEAR, 100)[-1][1]
    fi = info["final_info"]
    assert fi["success"][0] and not fi["success"][1:].any()
    for key in ("t", "x", "y", "psi", "distance", "energy", "path_length"):
        assert fi[key][0] == last[key], key
    assert fi["t"][0] == pytest.approx(k * 0.1) and fi["distance"][0] <= CFG.num("tasks.success.goal_radius")
    assert fi["reward"][0] == rew[0] > 40.0
    # the live info and the core already belong to the restarted fish 0
    assert env.core.T[0] == 0.0 and env.core.steps[0] == 0
    assert info["t"][0] == fi["t"][0]  # the step's own info is the ended episode's too


def test_the_new_episode_starts_from_its_reset_observation(first_end):
    env, k, obs, *_ = first_end
    fresh = alone(env.core.scenario_of(0), 0)[0][0]
    np.testing.assert_array_equal(obs[0], fresh)


def test_the_other_fish_are_untouched_by_the_reset(first_end):
    env, k, obs, rew, term, trunc, info = first_end
    for i, sc in enumerate(FAR, start=1):
        ref = alone(sc, k)
        np.testing.assert_array_equal(obs[i], ref[k][0])
        np.testing.assert_array_equal(info["final_obs"][i], ref[k][0])  # final_obs is the full step's obs
        assert info["x"][i] == ref[k][1]["x"]


def test_no_final_keys_while_every_episode_runs():
    env = RoboFishVectorEnv("target", num_envs=2)
    env.reset(seed=1, options={"scenarios": FAR})
    *_, info = env.step(np.zeros((2, 1)))
    assert "final_obs" not in info and "final_info" not in info


def test_vector_env_stream_is_seeded():
    def stream(seed):
        env = RoboFishVectorEnv("target", num_envs=2)
        obs, _ = env.reset(seed=seed)
        return [obs] + [env.step(np.full((2, 1), 0.3))[0] for _ in range(5)]
    a, b, c = stream(4), stream(4), stream(5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])


# ------------------------------------------------------------------ early stops
def test_station_early_stop_fires_when_the_fish_leaves():
    """Swimming straight out of a 0.25 m station: truncated on the first step beyond 1.5 m, not before."""
    limit = CFG.num("tasks.early_stop.station_max_distance")
    sc = Scenario(start=(0, 0, 0), target=(0.0, 0.0))
    env = RoboFishEnv("station", early_stop=True)
    env.reset(seed=0, options={"scenario": sc})
    ds = []
    for _ in range(300):
        _, _, term, trunc, info = env.step(np.array([0.0, 1.0]))
        ds.append(info["distance"])
        if term or trunc:
            break
    assert trunc and not term and info["early_stop"] and not info["timeout"]
    assert ds[-1] > limit and max(ds[:-1]) <= limit
    # without the training aid the same swim runs to the time limit
    env = RoboFishEnv("station")
    env.reset(seed=0, options={"scenario": sc})
    for n in range(1, 400):  # bounded: a broken time limit fails here instead of hanging
        _, _, term, trunc, info = env.step(np.array([0.0, 1.0]))
        if term or trunc:
            break
    assert n == 300 and info["timeout"] and not info["early_stop"]


def test_station_keeping_inside_never_stops_early():
    env = RoboFishEnv("station", early_stop=True)
    env.reset(seed=0, options={"scenario": Scenario(start=(-0.1, 0, 0), target=(0.0, 0.0))})
    for n in range(1, 301):
        # circle inside the station: hard left turns
        _, _, term, trunc, info = env.step(np.array([1.0, -1.0]))
        if term or trunc:
            break
    assert n == 300 and info["timeout"] and not info["early_stop"] and info["distance"] < 1.5


def test_target_early_stop_is_the_no_progress_window():
    """Swimming away from the target: the best distance (improved by >= 0.3 m) is the start's, so the
    episode is cut on the first step more than 8 s after it."""
    window = CFG.num("tasks.early_stop.window")
    env = RoboFishEnv("target", early_stop=True)
    env.reset(seed=0, options={"scenario": Scenario(start=(0, 0, 0), target=(-6.0, 0.0))})
    ts = []
    for _ in range(300):
        _, _, term, trunc, info = env.step(np.array([0.0]))
        ts.append(info["t"])
        if term or trunc:
            break
    assert trunc and info["early_stop"] and not info["timeout"]
    assert ts[-1] > window and ts[-2] <= window + 1e-9


def test_target_early_stop_waits_while_progress_is_made():
    """Toward the target the best distance keeps improving: no early stop before arrival."""
    env = RoboFishEnv("target", early_stop=True)
    env.reset(seed=0, options={"scenario": Scenario(start=(0, 0, 0), target=(6.0, 0.0))})
    for _ in range(300):
        _, _, term, trunc, info = env.step(np.array([0.0]))
        if term or trunc:
            break
    assert term and info["success"] and not info["early_stop"]


# ---------------------------------------------------------------- the Gymnasium surface
def test_registered_ids_make_their_task_without_a_time_limit_wrapper():
    import gymnasium as gym

    from robofish_ros.envs import ENV_IDS, register_envs
    register_envs()  # idempotent
    assert ENV_IDS == {"target": "RoboFish/TargetReaching-v0", "obstacle": "RoboFish/ObstacleAvoidance-v0",
                       "station": "RoboFish/StationKeeping-v0"}
    for task, env_id in ENV_IDS.items():
        env = gym.make(env_id)
        assert env.unwrapped.core.task == task and env.spec.max_episode_steps is None
        assert type(env.unwrapped).__name__ == {"target": "TargetReachingEnv", "obstacle": "ObstacleAvoidanceEnv",
                                                 "station": "StationKeepingEnv"}[task]


def test_spaces():
    for task, (o, a) in {"target": (12, 1), "obstacle": (27, 1), "station": (12, 2)}.items():
        env = RoboFishEnv(task)
        assert env.observation_space.shape == (o,) and env.observation_space.dtype == np.float32
        assert np.all(env.observation_space.low == -np.inf) and np.all(env.observation_space.high == np.inf)
        assert env.action_space.shape == (a,) and env.action_space.dtype == np.float32
        assert np.all(env.action_space.low == -1.0) and np.all(env.action_space.high == 1.0)
    v = RoboFishVectorEnv("station", num_envs=3)
    assert v.observation_space.shape == (3, 12) and v.action_space.shape == (3, 2) and v.num_envs == 3


def test_single_env_seeding_and_info():
    env = RoboFishEnv("target")
    with pytest.raises(RuntimeError, match=r"^call reset\(\) before step\(\) \(and after an episode ends\)$"):
        env.step(np.array([0.0]))
    a, info = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    c, _ = env.reset()  # continues the seeded stream: a new target
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert isinstance(info["x"], float) and info["current"].shape == (2,) and isinstance(info["target"], np.ndarray)
    obs, rew, term, trunc, info = env.step(np.array([0.2], np.float32))
    assert obs.shape == (12,) and isinstance(rew, float) and term is False and trunc is False
    # a first reset without a seed draws one from the env's generator (seeded by gymnasium)
    e1, e2, e3 = RoboFishEnv("target"), RoboFishEnv("target"), RoboFishEnv("target")
    for e, s in ((e1, 3), (e2, 3), (e3, 4)):
        e.np_random, e._np_random_seed = np.random.default_rng(s), s
    first = [e.reset()[0] for e in (e1, e2, e3)]
    np.testing.assert_array_equal(first[0], first[1])
    assert not np.array_equal(first[0], first[2])


def test_single_env_plays_the_given_scenario():
    sc = Scenario(start=(1.0, -2.0, 0.3), target=(4.0, 2.0), circles=[[2.5, 0.0, 0.3]])
    env = RoboFishEnv("obstacle")
    env.reset(seed=0, options={"scenario": sc})
    got = env.scenario
    assert got.start == (1.0, -2.0, 0.3) and got.target == (4.0, 2.0)
    np.testing.assert_array_equal(got.circles, [[2.5, 0.0, 0.3]])
    assert got.rects.shape == (0, 5)


def test_defaults_and_autoreset_contract():
    from gymnasium.vector import AutoresetMode
    assert RoboFishEnv().core.task == "target"
    v = RoboFishVectorEnv()
    assert v.core.task == "target" and v.num_envs == 16 and not v.core.early_stop and not v.core.direct
    assert RoboFishVectorEnv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, _ = RoboFishVectorEnv("target", num_envs=2).reset()  # no seed: a fresh stream
    assert obs.shape == (2, 12)


def test_final_info_has_no_final_obs_inside(first_end):
    info = first_end[-1]
    assert "final_obs" not in info["final_info"] and "_final_obs" not in info["final_info"]


def test_scenario_option_must_be_a_scenario():
    env = RoboFishEnv("target")
    with pytest.raises(TypeError, match=r"^options\['scenario'\] must be a robofish_ros.core.scenarios.Scenario, got dict$"):
        env.reset(options={"scenario": {"start": (0, 0, 0)}})
