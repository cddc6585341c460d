"""The training run's settings (learning/train.py): each refusal of ``validate`` with its whole message,
the hyperparameters ``td3_config`` hands the agent, and ``check_device``. No training runs here; the
mutants of these functions (scripts/mutation.sh, mutmut_config.RUNNERS) are caught in seconds."""

import pytest
import torch

from robofish_ros.learning.config import TRAIN_LR, TRAIN_N_STEP, TD3Config
from robofish_ros.core import config
from robofish_ros.learning.train import (
    Selection,
    TrainArgs,
    _max_transitions,
    _StopRule,
    check_device,
    parse_aims,
    td3_config,
    validate,
)


def refused(match, **settings):
    with pytest.raises(ValueError, match=match):
        validate(TrainArgs(**settings))


def test_the_defaults_pass():
    validate(TrainArgs())
    validate(TrainArgs(algo="ppo"))
    validate(TrainArgs(algo="td3", seeds=(0, 3)))  # a K-seed run


def test_each_refusal_names_the_flag_and_what_was_given():
    refused(r"^--task must be one of target, obstacle, station, got 'tarjet'$", task="tarjet")
    refused(r"^--algo must be one of .*, got 'td4'$", algo="td4")
    refused(r"^--resume and --force contradict each other: --resume continues the run in runs/x, --force replaces "
            r"it; give one$", resume=True, force=True, out="runs/x")
    refused(r"^--seeds trains several seeds as one batched computation for td3, ddpg, td3-nocpg and td3-kappa; for "
            r"ppo run one seed at a time", algo="ppo", seeds=(0, 1))
    refused(r"^--seeds must be distinct non-negative integers, got \[1, 1\]$", seeds=(1, 1))
    refused(r"^--seeds must be distinct non-negative integers, got \[-1, 2\]$", seeds=(-1, 2))
    refused(r"^--seeds must be distinct non-negative integers, got \[\]$", seeds=())
    refused(r"^--resume continues one-seed runs; a K-seed run \(--seeds\) does not resume", seeds=(0, 1), resume=True)
    refused(r"^--deploy must be one of target, online, got 'best'$", deploy="best")
    refused(r"^--lr sets TD3/DDPG's learning rate; PPO's is PPOConfig.lr \(.*\), got --lr 0.001$", algo="ppo", lr=1e-3)
    refused(r"^--n-step sets TD3/DDPG's return horizon; PPO uses GAE \(PPOConfig.gae_lambda\), got --n-step 3$",
            algo="ppo", n_step=3)
    refused(r"^--train-currents applies to the tasks target, obstacle; --task station's training scenarios have "
            r"currents of their own$", task="station", train_currents="cross")


def test_edges_that_pass():
    validate(TrainArgs(seeds=(0,)))  # one seed given as a K-seed list
    validate(TrainArgs(seeds=(0,), resume=True))  # a one-seed list resumes like a lone seed
    validate(TrainArgs(seeds=(0, 1), force=True))
    validate(TrainArgs(lr=1e-3, n_step=5))  # TD3 takes both
    validate(TrainArgs(algo="ddpg", lr=1e-3, n_step=1))


def test_td3_config_carries_the_runs_settings():
    c = td3_config(TrainArgs(learning_starts=77, utd=0.25, lr=2e-4, n_step=4, deploy="online"))
    assert (c.learning_starts, c.updates_per_step, c.actor_lr, c.critic_lr, c.n_step, c.deploy) == \
        (77, 0.25, 2e-4, 2e-4, 4, "online")
    assert c.twin_critics and c.policy_delay == TD3Config().policy_delay  # TD3 proper
    d = td3_config(TrainArgs())  # unset lr and n-step: ours
    assert (d.actor_lr, d.critic_lr, d.n_step) == (TRAIN_LR, TRAIN_LR, TRAIN_N_STEP)


def test_ddpg_gets_ddpgs_config_with_the_same_settings():
    c = td3_config(TrainArgs(algo="ddpg", learning_starts=77, utd=0.25, lr=2e-4, n_step=2))
    ref = TD3Config.ddpg()
    assert (c.twin_critics, c.policy_noise, c.policy_delay) == (ref.twin_critics, ref.policy_noise, ref.policy_delay)
    assert not c.twin_critics and c.policy_delay == 1
    assert (c.learning_starts, c.updates_per_step, c.actor_lr, c.critic_lr, c.n_step) == (77, 0.25, 2e-4, 2e-4, 2)


def test_devices():
    check_device("cpu")
    for bad in ("gpu", "cuda:", "cuda:x", "CPU", " cpu", 3):
        with pytest.raises(ValueError, match=r"^--device .*: choose cpu, or cuda \(cuda:N for the N-th GPU\)$"):
            check_device(bad)
    if not torch.cuda.is_available():  # this machine and CI: no GPU
        for dev in ("cuda", "cuda:1"):
            with pytest.raises(ValueError, match=rf"^--device {dev}: no CUDA device is available to this torch build "
                                                 r"\(use --device cpu\)$"):
                check_device(dev)
    else:  # a machine with GPUs: one index past the last is refused with the range
        n = torch.cuda.device_count()
        check_device("cuda")
        with pytest.raises(ValueError, match=rf"this machine has {n} CUDA device\(s\) \(cuda:0 to cuda:{n - 1}\)$"):
            check_device(f"cuda:{n}")


def test_the_most_transitions_a_run_can_give():
    """30 s episodes of 0.1 s control periods (config/tasks.yaml): 300 steps each."""
    assert _max_transitions(TrainArgs(episodes=7), config.default()) == 7 * 300
    short = config.default().override("tasks.control.episode_time", 12.0)
    assert _max_transitions(TrainArgs(episodes=7), short) == 7 * 120


def test_stop_at_score_stops_at_the_score_itself_and_only_when_confirmed():
    stop = _StopRule(0.95)
    assert stop.reason({"score": 0.95, "confirmed": True, "confirm_score": 0.97}) == \
        "confirmed validation score 0.950 >= 0.95"
    assert stop.reason({"score": 0.96, "confirmed": True, "confirm_score": None}) == "validation score 0.960 >= 0.95"
    assert stop.reason({"score": 0.9499, "confirmed": True, "confirm_score": 0.99}) is None
    assert stop.reason({"score": 1.0, "confirmed": False, "confirm_score": None}) is None
    assert _StopRule(None).reason({"score": 1.0, "confirmed": True, "confirm_score": 1.0}) is None


def test_stop_aims_stop_only_when_every_protocols_lower_bound_reaches_its_aim_on_both_draws():
    keys = {"constant": "constant_stay_ratio_lower", "gust": "gust_stay_ratio_lower"}
    select = Selection(lambda policy: second, keys)
    first = {"score": 0.995, "tiebreak": 0.1, "constant_stay_ratio_lower": 0.99, "gust_stay_ratio_lower": 0.995}
    second = {"score": 0.99, "tiebreak": 0.1, "constant_stay_ratio_lower": 0.985, "gust_stay_ratio_lower": 0.989}
    judged = select(None, first, (-1.0, 0.0))
    assert judged["lower"] == {"constant": 0.985, "gust": 0.989}  # the lower draw's bound, per protocol
    stop = _StopRule(None, {"constant": 0.97, "gust": 0.99})
    assert stop.reason(judged) is None  # gust's second draw is below its aim, though the first is above
    second["gust_stay_ratio_lower"] = 0.99
    judged = select(None, first, (-1.0, 0.0))
    assert stop.reason(judged) == "lower 95 % bounds on both draws constant 0.985 >= 0.97, gust 0.990 >= 0.99"
    assert _StopRule(0.996, stop.aims).reason(judged) is None  # with --stop-score both must hold
    assert _StopRule(0.99, stop.aims).reason(judged).startswith("confirmed validation score 0.990 >= 0.99; lower")
    # a first draw below the best so far is not confirmed: it never stops a seed, whatever its bounds
    assert stop.reason(select(None, first, (0.999, 0.0))) is None
    # without confirmation the first draw's bounds alone
    alone = Selection(None, keys)(None, first, (-1.0, 0.0))
    assert alone["lower"] == {"constant": 0.99, "gust": 0.995} and stop.reason(alone) is not None


def test_stop_aims_are_read_as_protocol_aim_pairs_and_anything_else_is_refused():
    keys = {"constant": "c", "gust": "g"}
    assert parse_aims(None, {}) == {}
    assert parse_aims("constant=0.97,gust=0.99", keys) == {"constant": 0.97, "gust": 0.99}
    assert parse_aims(" gust=1 ", keys) == {"gust": 1.0}
    for bad in ("constant", "constant=", "constant=x", "constant=1.01", "constant=-0.1", "circle=0.9",
                "constant=0.9,constant=0.95", "constant=nan"):
        with pytest.raises(ValueError, match=r"^--stop-aims .*: .* is not an aim; want PROTOCOL=AIM\[,PROTOCOL=AIM\.\.\.\] "
                                             r"with PROTOCOL one of constant, gust and AIM in \[0, 1\]"):
            parse_aims(bad, keys)
    with pytest.raises(ValueError, match=r"^--stop-aims 'rect=0.9': the obstacle task's validation states no lower confidence"):
        parse_aims("rect=0.9", {}, "obstacle")


def test_td3_kappa_is_for_the_target_and_obstacle_tasks():
    validate(TrainArgs(task="target", algo="td3-kappa", out="runs/x"))
    validate(TrainArgs(task="obstacle", algo="td3-kappa", out="runs/x"))
    refused(r"^--algo td3-kappa adds the frequency \(kappa, eq. 28\) to the target and obstacle tasks' action; station "
            r"keeping's td3 modulates it already: use --algo td3$", task="station", algo="td3-kappa")


def test_the_command_line_is_read_from_the_settings_dataclass(capsys):
    """Every field of TrainArgs with a flag is on `robofish train`'s command line, with its range's refusal; the
    --resume help names exactly the flags of what a resumed run may change."""
    import re
    from dataclasses import fields

    from robofish_ros.cli import build_parser
    from robofish_ros.learning.config import FLAGS, RANGES, RESUME_MAY_CHANGE

    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--help"])
    text = capsys.readouterr().out
    assert set(FLAGS.values()) <= set(re.findall(r"--[a-z-]+", text))
    for name, allowed in RANGES.items():
        with pytest.raises(SystemExit):
            build_parser().parse_args(["train", "--out", "x", allowed.flag, "-1e300"])
        assert allowed.flag in capsys.readouterr().err
    resume = next(f for f in fields(TrainArgs) if f.name == "resume").metadata["help"]
    assert set(re.findall(r"--[a-z-]+", resume)) == {FLAGS[n] for n in RESUME_MAY_CHANGE if n in FLAGS}


def test_what_a_resume_compares_and_what_it_may_change_are_the_flags_docs_failures_md_lists():
    """learning/config.RUN_FIELDS and RESUME_MAY_CHANGE, derived from TrainArgs' field declarations, against
    the --resume row of docs/failures.md (written for a person, independently of the derivation)."""
    import re
    from pathlib import Path

    from robofish_ros.learning.config import FLAGS, RESUME_MAY_CHANGE, RUN_FIELDS

    text = (Path(__file__).resolve().parents[1] / "docs" / "failures.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| `--resume` with a flag that differs"))
    compared, rest = row.split("the saved run (", 1)[1].split(") |", 1)
    assert set(re.findall(r"`(--[\w-]+)`", compared)) == set(RUN_FIELDS.values())
    may = rest.split("|")[0].split("flags not given")[1]
    assert set(re.findall(r"`(--[\w-]+)`", may)) == {FLAGS[n] for n in RESUME_MAY_CHANGE if n in FLAGS}


def test_a_setting_of_an_unknown_kind_is_refused_where_it_is_declared():
    from robofish_ros.learning.config import setting

    with pytest.raises(ValueError) as e:
        setting(0, "--x", kind="flags")
    assert str(e.value) == "setting --x: kind must be one of value, switch, flag, seed_list, out_dir, threads, got 'flags'"
    assert setting(0, "--x").metadata["kind"] == "value"
