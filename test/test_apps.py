"""The commands layer: every subcommand dispatches to an app, one default per hyperparameter,
and the Stable-Baselines3 reference is configured from our own TD3Config."""

import dataclasses
import importlib

import pytest

from robofish_ros.cli import build_parser
from robofish_ros.learning.config import TD3Config


def _subparsers(p):
    for act in p._actions:
        if act.__class__.__name__ == "_SubParsersAction":
            yield from act.choices.items()


def test_every_command_dispatches_to_an_app_function():
    seen = []
    for name, sp in _subparsers(build_parser()):
        leaves = list(_subparsers(sp)) or [(None, sp)]
        for sub, leaf in leaves:
            func = leaf.get_default("func")
            module, attr = func.__qualname__.split(".")[1:]
            assert callable(getattr(importlib.import_module(f"robofish_ros.apps.{module}"), attr)), (name, sub)
            seen.append(" ".join(x for x in (name, sub) if x))
    assert {"swim", "bench sim", "bench pendulum", "bench train", "train", "evaluate", "compare", "report", "tune-pid",
            "convert-policy"} <= set(seen)


def test_learning_starts_has_one_default():
    from robofish_ros.learning.train import TrainArgs, td3_config
    args = build_parser().parse_args(["train", "--out", "x"])
    assert args.learning_starts == TrainArgs.learning_starts == TD3Config().learning_starts
    assert td3_config(TrainArgs()).learning_starts == TD3Config().learning_starts


def test_sb3_reference_uses_our_td3_config():
    from robofish_ros.apps.bench_train import sb3_hyperparameters
    c = TD3Config(updates_per_step=0.5)
    kw = sb3_hyperparameters(c, 8)
    assert kw["learning_rate"] == c.actor_lr and kw["learning_starts"] == c.learning_starts
    assert (kw["batch_size"], kw["tau"], kw["gamma"], kw["buffer_size"]) == (c.batch_size, c.tau, c.gamma, c.buffer_size)
    assert (kw["policy_delay"], kw["target_policy_noise"], kw["target_noise_clip"]) == (c.policy_delay, c.policy_noise,
                                                                                      c.noise_clip)
    assert kw["policy_kwargs"]["net_arch"] == [c.hidden, c.hidden] and kw["gradient_steps"] == 4
    # a changed config changes the reference, nothing is retyped
    c2 = dataclasses.replace(c, batch_size=64, learning_starts=123, hidden=32)
    kw2 = sb3_hyperparameters(c2, 8)
    assert (kw2["batch_size"], kw2["learning_starts"], kw2["policy_kwargs"]["net_arch"]) == (64, 123, [32, 32])
    with pytest.raises(ValueError, match="one learning rate"):
        sb3_hyperparameters(dataclasses.replace(c, critic_lr=1e-3), 8)
    with pytest.raises(ValueError, match="one-step targets"):
        sb3_hyperparameters(dataclasses.replace(c, n_step=3), 8)
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from robofish_ros.envs import RoboFishEnv
    model = sb3.TD3("MlpPolicy", DummyVecEnv([lambda: RoboFishEnv("target")]), **kw2, device="cpu")
    assert (model.batch_size, model.learning_starts, model.policy_delay) == (64, 123, c.policy_delay)


def test_bench_train_profile_times_every_part():
    from robofish_ros.apps.bench_train import profile
    p = profile(seconds=0.05)
    # every part timed (which costs more is a benchmark's figure, not a test's: a loaded machine reorders them)
    assert p["update_ms_K5_threads1"] > 0 and p["update_ms_K1_threads1"] > 0
    assert p["validation_s"] > 0 and p["env_step_ms_32_fish"] > 0 and p["act_ms_32_fish"] > 0


def test_bench_train_ratios_are_exact_or_bounded_by_each_sides_budget():
    from robofish_ros.apps.bench_train import ratios
    run = lambda seed, t: {"seed": seed, "reached": t is not None, "time_to_target_s": t}
    ours = [run(0, 30.0), run(1, 60.0), run(2, None), run(3, None)]
    sb3 = [run(0, 90.0), run(1, None), run(2, 100.0), run(3, None)]
    r = ratios(ours, sb3, budget=180.0, sb3_budget=240.0)
    per = r["speedup_vs_sb3_per_seed"]
    assert [p["kind"] for p in per] == ["exact", "at least", "at most", "unknown"]
    assert per[0]["ratio"] == pytest.approx(3.0) and per[0]["text"] == "3.00x"
    assert per[1]["ratio"] == pytest.approx(4.0) and per[1]["text"] == ">= 4.00x"  # SB3's own 240 s budget
    assert per[2]["ratio"] == pytest.approx(100 / 180) and per[2]["text"] == "<= 0.56x"  # ours' 180 s
    assert per[3]["ratio"] is None and r["speedup_vs_sb3_median"] is None
    r = ratios(ours[:2], sb3[:2], budget=180.0)  # one budget for both sides when SB3's is not given
    assert r["speedup_vs_sb3_per_seed"][1]["ratio"] == pytest.approx(3.0)
    assert r["speedup_vs_sb3_median"] == pytest.approx(3.0) and r["speedup_vs_sb3_median_text"] == ">= 3.00x"
    r = ratios([run(0, 30.0), run(1, 10.0), run(2, 20.0)], [run(0, 60.0), run(1, 50.0), run(2, None)], 100.0)
    assert r["speedup_vs_sb3_median"] == pytest.approx(5.0) and r["speedup_vs_sb3_median_text"] == ">= 5.00x"


def test_bench_train_settings_state_each_side_and_the_changed_recipe():
    from robofish_ros.apps.bench_train import settings
    from robofish_ros.learning.config import TRAIN_LR, TRAIN_N_STEP, TRAIN_NUM_FISH, TRAIN_UTD
    d = settings()
    assert (d["num_fish"], d["utd"], d["lr"], d["deploy"], d["changed"]) == (TRAIN_NUM_FISH, TRAIN_UTD, TRAIN_LR,
                                                                             "target", {})
    assert d["sb3"] == {"num_fish": 8, "utd": 0.5, "lr": 3e-4, "n_step": 1, "deploy": "online"}
    assert d["n_step"] == TRAIN_N_STEP
    a = settings({"lr": 3e-4, "deploy": "online", "num_fish": 8})
    assert (a["lr"], a["deploy"], a["num_fish"], a["utd"]) == (3e-4, "online", 8, TRAIN_UTD)
    assert a["changed"] == {"lr": 3e-4, "deploy": "online", "num_fish": 8} and a["sb3"] == d["sb3"]
