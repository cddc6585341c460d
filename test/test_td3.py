"""TD3 / DDPG agent: update mechanics, persistence and its refusals (learning quality: slow tests)."""

import json

import numpy as np
import pytest
import torch

from robofish_ros.envs import RoboFishVectorEnv
from robofish_ros.learning.td3 import TD3, ReplayBuffer, TD3Config


def test_defaults_are_the_papers():
    c = TD3Config()
    assert (c.hidden, c.batch_size, c.gamma, c.tau, c.actor_lr, c.critic_lr) == (128, 256, 0.99, 5e-3, 3e-4, 3e-4)
    d = TD3Config.ddpg()
    assert (d.twin_critics, d.policy_noise, d.policy_delay) == (False, 0.0, 1)
    assert TD3(12, 1, d).q2 is None


def test_critic_regresses_a_known_target():
    """With gamma = 0 the critic must fit Q(s, a) = r exactly: the TD target of eq. 36 reduces to r."""
    agent = TD3(3, 1, TD3Config(gamma=0.0, batch_size=64, critic_lr=3e-3), seed=0)
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(3, 1, 4096, rng)
    o = rng.standard_normal((4096, 3)).astype(np.float32)
    a = rng.uniform(-1, 1, (4096, 1)).astype(np.float32)
    r = (o[:, 0] + 2.0 * a[:, 0]).astype(np.float32)
    buf.add(o, a, r, o, np.zeros(4096, np.float32))
    for _ in range(1500):
        agent.update(buf.sample(64))
    with torch.no_grad():
        q = agent.q1(torch.cat([torch.as_tensor(o[:256]), torch.as_tensor(a[:256])], 1))[:, 0].numpy()
    assert np.sqrt(np.mean((q - r[:256]) ** 2)) < 0.1


def test_learn_runs_on_the_vector_env_and_fills_the_buffer():
    env = RoboFishVectorEnv("target", num_envs=4)
    agent = TD3(12, 1, TD3Config(learning_starts=200, batch_size=32, updates_per_step=0.25), seed=1)
    agent.learn(env, total_steps=800)
    assert len(agent.buffer) == 800 and agent.n_updates > 0
    assert np.all(np.abs(agent.predict(np.zeros((2, 12)))) <= 1.0)


def test_save_load_roundtrip_and_refusals(tmp_path):
    agent = TD3(12, 1, seed=3, meta={"task": "target"})
    p = agent.save(tmp_path / "pol.safetensors")
    assert not list(tmp_path.glob("*.tmp"))  # atomic write left no temp files
    side = json.loads((tmp_path / "pol.safetensors.json").read_text())
    assert side["obs_dim"] == 12 and side["task"] == "target" and side["algo"] == "td3"
    again = TD3.load(p, obs_dim=12, act_dim=1, task="target")
    x = np.random.default_rng(0).standard_normal((5, 12))
    np.testing.assert_array_equal(agent.predict(x), again.predict(x))
    with pytest.raises(ValueError, match="obs_dim = 12 but 27"):
        TD3.load(p, obs_dim=27)
    with pytest.raises(ValueError, match="task = 'target' but 'station'"):
        TD3.load(p, task="station")
    with pytest.raises(FileNotFoundError):
        TD3.load(tmp_path / "missing.pt")
    # a file that is not a plain state dict is refused by weights_only loading
    import argparse

    torch.save({"actor": argparse.Namespace(payload="arbitrary object")}, tmp_path / "evil.pt")
    (tmp_path / "evil.pt.json").write_text((tmp_path / "pol.safetensors.json").read_text())
    with pytest.raises(Exception, match="(?i)weights.only|unsupported global"):
        TD3.load(tmp_path / "evil.pt")


@pytest.mark.parametrize("deploy", ["target", "online"])
def test_the_deployed_actor_is_validated_and_shipped(tmp_path, deploy):
    """cfg.deploy picks the actor that from_agent validates and save() ships; exploration acts with the online one."""
    from robofish_ros.control import load_policy
    from robofish_ros.learning.policies import from_agent

    agent = TD3(12, 1, TD3Config(deploy=deploy), seed=3, meta={"task": "target"})
    with torch.no_grad():
        for p in agent.actor_s.parameters():
            p.add_(0.3)  # the online actor moves away from its Polyak average
    o = np.random.default_rng(0).standard_normal((6, 12)).astype(np.float32)
    with torch.no_grad():
        online = agent.actor(torch.as_tensor(o)).numpy()
        target = agent.actor_t(torch.as_tensor(o)).numpy()
    assert np.abs(online - target).max() > 0.05
    want = target if deploy == "target" else online
    np.testing.assert_allclose(from_agent(agent).act(o, {}), want, atol=1e-5)
    agent.save(tmp_path / "p.safetensors")
    np.testing.assert_allclose(load_policy(str(tmp_path / "p.safetensors")).act(o, {}), want, atol=1e-5)
    np.testing.assert_allclose(agent.predict(o), online, atol=1e-5)
    with pytest.raises(ValueError, match="deploy must be one of target, online, got 'best'"):
        TD3(12, 1, TD3Config(deploy="best"))
