"""PPO mechanics, the train command (logs, checkpoints, resume) and policy files."""

import csv
import json

import numpy as np
import pytest
import torch

from robofish_ros.envs import RoboFishVectorEnv
from robofish_ros.learning import policies
from robofish_ros.learning.ppo import PPO, PPOConfig
from robofish_ros.learning.td3 import TD3
from robofish_ros.apps.train import TrainArgs, train


def test_ppo_learns_a_bandit():
    """One-step episodes with reward -(a - 0.5)^2: the policy mean must move to 0.5."""
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    class Bandit(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (2,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return np.zeros(2, np.float32), {}

        def step(self, a):
            return np.zeros(2, np.float32), -float((a[0] - 0.5) ** 2), True, False, {}

    env = gym.vector.SyncVectorEnv([Bandit] * 8, autoreset_mode=AutoresetMode.SAME_STEP)
    agent = PPO(2, 1, PPOConfig(n_steps=32, lr=3e-3, minibatch_size=64), seed=0)
    agent.learn(env, 8 * 32 * 30)
    assert agent.predict(np.zeros((1, 2)))[0, 0] == pytest.approx(0.5, abs=0.1)


def test_ppo_save_load_round_trip_and_refusals(tmp_path):
    agent = PPO(12, 1, seed=3, meta={"task": "target"})
    p = agent.save(tmp_path / "ppo.safetensors")
    back = PPO.load(p, obs_dim=12, task="target")
    o = np.random.default_rng(0).standard_normal((5, 12))
    assert np.array_equal(agent.predict(o), back.predict(o))
    with pytest.raises(ValueError, match="act_dim = 1 but 2 is required"):
        PPO.load(p, act_dim=2)
    with pytest.raises(ValueError, match="algo 'ppo'"):
        TD3.load(p)
    pol = policies.load(str(p))
    assert pol.task == "target" and pol.act(o, {}).shape == (5, 1)


def test_policy_file_errors(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(FileNotFoundError, match="sidecar"):
        policies.load(str(bad))
    (tmp_path / "bad.pt.json").write_text(json.dumps({"algo": "td3", "obs_dim": 12, "act_dim": 1}))
    with pytest.raises(ValueError, match="not a loadable torch state dict"):
        policies.load(str(bad))
    (tmp_path / "bad.pt.json").write_text(json.dumps({"algo": "sac", "obs_dim": 12, "act_dim": 1}))
    with pytest.raises(ValueError, match="unknown algo 'sac'"):
        policies.load(str(bad))
    (tmp_path / "bad.pt.json").write_text("{broken")
    with pytest.raises(ValueError, match="not valid JSON"):
        policies.load(str(bad))


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("algo", ["td3", "ppo"])
def test_train_writes_logs_checkpoints_and_resumes(tmp_path, algo):
    out = tmp_path / algo
    args = TrainArgs(task="target", algo=algo, out=str(out), episodes=12, num_fish=4, learning_starts=200,
                     eval_every=6, progress=False)
    r = train(args)
    assert r["episodes"] >= 12 and (out / "policy.safetensors").is_file() and (out / "last.safetensors.json").is_file()
    side = json.loads((out / "policy.safetensors.json").read_text())
    for key in ("task", "obs_dim", "act_dim", "normalisation", "config_hash", "seed", "command", "code_version"):
        assert key in side
    ev = _rows(out / "eval.csv")
    assert len(ev) >= 2 and all(0.0 <= float(e["score"]) <= 1.0 for e in ev)
    ck = json.loads((out / "checkpoint.pt.json").read_text())
    assert ck["train_state"]["episodes"] == r["episodes"]
    # resume: continues the counters, appends to the logs, keeps the optimiser state
    args.episodes, args.resume = 24, True
    r2 = train(args)
    assert r2["episodes"] >= 24 and r2["updates"] > r["updates"]
    assert len(_rows(out / "eval.csv")) > len(ev)
    assert json.loads((out / "checkpoint.pt.json").read_text())["train_state"]["resumes"] == 1


def test_resume_without_checkpoint_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train(TrainArgs(out=str(tmp_path), resume=True, progress=False))


def test_checkpoint_restores_everything(tmp_path):
    from robofish_ros.learning.td3 import TD3Config
    env = RoboFishVectorEnv("target", num_envs=2)
    a = TD3(12, 1, TD3Config(learning_starts=64, batch_size=32), seed=0, meta={"task": "target"})
    a.learn(env, 200)
    a.save_checkpoint(tmp_path / "ck.pt")
    b = TD3.load(tmp_path / "ck.pt", checkpoint=True)
    assert b.n_updates == a.n_updates > 0 and len(b.buffer) == len(a.buffer)
    assert np.array_equal(b.buffer.obs[: len(a.buffer)], a.buffer.obs[: len(a.buffer)])
    for (k, x), (_, y) in zip(a.critic_opt.state_dict()["state"].items(), b.critic_opt.state_dict()["state"].items()):
        assert torch.equal(x["exp_avg"], y["exp_avg"])
    # the next updates are identical in both: same batches (numpy generator), same target noise (torch
    # generator, global, so replayed for each), same nets, targets and optimiser moments
    state = torch.get_rng_state()
    for agent in (a, b):
        torch.set_rng_state(state)
        for _ in range(2):  # an actor step too (policy_delay 2)
            agent.update(agent.buffer.sample(32))
    for k in ("actor", "q1", "q2", "actor_t", "q1_t", "q2_t"):
        for x, y in zip(getattr(a, k).parameters(), getattr(b, k).parameters()):
            assert torch.equal(x, y), k


def test_train_refuses_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="--algo must be one of"):
        train(TrainArgs(algo="sac", out=str(tmp_path), progress=False))
    with pytest.raises(ValueError, match="--utd"):
        train(TrainArgs(utd=0.0, out=str(tmp_path), progress=False))


def test_numpy_actor_matches_torch():
    o = np.random.default_rng(1).standard_normal((20, 12)).astype(np.float32)
    for agent in (TD3(12, 1, seed=2), PPO(12, 2, seed=2)):
        assert np.allclose(policies.from_agent(agent).act(o, {}), agent.predict(o), atol=1e-5)


def test_sigterm_writes_a_checkpoint_atomically(tmp_path):
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "robofish_ros.cli", "train", "--task", "target", "--out", str(out), "--episodes",
           "100000", "--num-fish", "4", "--learning-starts", "100", "--eval-every", "1000", "--no-progress", "--json"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (out / "train.csv").is_file() or len((out / "train.csv").read_text().splitlines()) < 2:
        assert time.time() < deadline and p.poll() is None, p.stderr.read() if p.poll() is not None else "no progress"
        time.sleep(0.5)
    p.send_signal(signal.SIGTERM)
    stdout, _ = p.communicate(timeout=120)
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert p.returncode == 143 and "interrupted" in summary["stop_reason"] and summary["interrupted"] == "SIGTERM"
    ck = json.loads((out / "checkpoint.pt.json").read_text())
    assert ck["train_state"]["episodes"] == summary["episodes"] > 0
    assert (out / "last.safetensors").is_file() and (out / "checkpoint.pt.replay.npz").is_file()
    assert not list(out.glob("*.tmp"))  # atomic writes leave no half files


def test_train_refuses_an_unusable_device(tmp_path):
    if torch.cuda.is_available():
        pytest.skip("a CUDA device is present")
    with pytest.raises(ValueError, match="no CUDA device"):
        train(TrainArgs(device="cuda", out=str(tmp_path), progress=False))
    with pytest.raises(ValueError, match="--device 'banana'"):
        train(TrainArgs(device="banana", out=str(tmp_path), progress=False))


def test_train_does_not_overwrite_a_run(tmp_path):
    args = TrainArgs(out=str(tmp_path), episodes=4, num_fish=4, learning_starts=100, eval_every=4, progress=False)
    train(args)
    with pytest.raises(ValueError, match="already holds a training run"):
        train(args)
    args.force = True
    assert train(args)["episodes"] >= 4
