"""K seeds in one TD3 agent and one batched simulation: each seed is the lone run of that seed.

What is identical to the bit: initial weights, the episode stream of each seed's fish group, the
states given the same actions, and a kept seed across ``keep()``. What is not: the batched matmul
of the 128 -> 1 layer rounds in the last bit, so weights drift apart by float rounding only (checked
here at 1e-6 after 20 updates; a real bug in the batching moves them by ~1e-3 after one).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from robofish_ros.envs import RoboFishVectorEnv
from robofish_ros.learning.td3 import TD3, TD3Config


def _params(seq):
    return torch.cat([p.detach().flatten() for p in seq.parameters()])


def _batch(rng, K, B=32, obs=12):
    f = lambda x: torch.as_tensor(x, dtype=torch.float32)  # noqa: E731
    return (f(rng.standard_normal((K, B, obs))), f(rng.uniform(-1, 1, (K, B, 1))), f(rng.standard_normal((K, B))),
            f(rng.standard_normal((K, B, obs))), f((rng.random((K, B)) < 0.2) * 1.0))


def test_each_seed_starts_with_the_weights_of_its_lone_run():
    many = TD3(12, 1, seeds=[5, 3, 7])
    for k, s in enumerate([5, 3, 7]):
        lone = TD3(12, 1, seed=s)
        for name, net in lone.seed_nets(0).items():
            assert torch.equal(_params(net), _params(many.seed_nets(k)[name])), (s, name)
    assert not torch.equal(_params(many.seed_nets(0)["actor"]), _params(many.seed_nets(1)["actor"]))


@pytest.mark.parametrize("twin", [True, False])
def test_a_seed_of_a_batched_agent_learns_as_its_lone_agent(twin):
    cfg = TD3Config(batch_size=32) if twin else TD3Config.ddpg(batch_size=32)
    lone, many = TD3(12, 1, cfg, seed=3), TD3(12, 1, cfg, seeds=[5, 3, 7])
    rng = np.random.default_rng(0)
    for _ in range(20):
        b = _batch(rng, 3)
        lone.update(tuple(x[1] for x in b))
        many.update(b)
    for name, net in lone.seed_nets(0).items():
        d = (_params(net) - _params(many.seed_nets(1)[name])).abs().max().item()
        assert d < 1e-6, (name, d)
    # and the other seeds did learn (from their own batches), so the check above is not vacuous
    assert (_params(many.seed_nets(0)["actor"]) - _params(TD3(12, 1, cfg, seed=5).actor)).abs().max() > 1e-3


def test_seed_batches_do_not_leak_into_each_other():
    """Seed 1's weights depend on seed 1's batch only: change seed 0's batch, seed 1 is unchanged."""
    rng = np.random.default_rng(1)
    b = _batch(rng, 2)
    a1, a2 = TD3(12, 1, TD3Config(batch_size=32), seeds=[0, 1]), TD3(12, 1, TD3Config(batch_size=32), seeds=[0, 1])
    b2 = tuple(torch.cat([x[:1] * 3.0 + 1.0, x[1:]]) for x in b)
    for _ in range(4):
        a1.update(b)
        a2.update(b2)
    for name in ("actor", "q1", "q2", "q1_t"):
        assert torch.equal(_params(a1.seed_nets(1)[name]), _params(a2.seed_nets(1)[name])), name
    assert not torch.equal(_params(a1.seed_nets(0)["q1"]), _params(a2.seed_nets(0)["q1"]))


def test_keep_drops_seeds_and_leaves_the_kept_ones_exactly_as_they_would_be():
    rng = np.random.default_rng(2)
    batches = [_batch(rng, 3) for _ in range(8)]
    full, kept = TD3(12, 1, TD3Config(batch_size=32), seeds=[0, 1, 2]), TD3(12, 1, TD3Config(batch_size=32),
                                                                            seeds=[0, 1, 2])
    for i, b in enumerate(batches):
        if i == 4:
            kept.keep([2, 0])  # seed 1 finished; the order may change too
        full.update(b)
        kept.update(b if i < 4 else tuple(x[[2, 0]] for x in b))
    assert kept.seeds == [2, 0] and kept.n_seeds == 2
    for k_full, k_kept in ((2, 0), (0, 1)):
        for name, net in full.seed_nets(k_full).items():
            d = (_params(net) - _params(kept.seed_nets(k_kept)[name])).abs().max().item()
            assert d < 1e-6, (name, d)  # the optimiser's moments went along (a fresh Adam moves ~1e-4)


def test_fish_groups_draw_the_episodes_of_lone_envs():
    K, n = 3, 4
    many = RoboFishVectorEnv("target", num_envs=K * n, early_stop=True, groups=K)
    lones = [RoboFishVectorEnv("target", num_envs=n, early_stop=True) for _ in range(K)]
    seeds = [11, 22, 33]
    o = many.reset(seed=seeds)[0]
    os_ = [e.reset(seed=s)[0] for e, s in zip(lones, seeds)]
    assert np.array_equal(o, np.concatenate(os_))
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(400):  # long enough for episodes to end and autoreset (early stop on)
        a = rng.uniform(-1, 1, (K * n, 1))
        o, r, te, tr, _ = many.step(a)
        outs = [e.step(a[k * n:(k + 1) * n]) for k, e in enumerate(lones)]
        assert np.array_equal(o, np.concatenate([x[0] for x in outs]))
        assert np.array_equal(r, np.concatenate([x[1] for x in outs]))
        ends += int((te | tr).sum())
    assert ends > 0
    with pytest.raises(ValueError, match="2 seed"):
        many.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="divide"):
        RoboFishVectorEnv("target", num_envs=10, groups=3)


def test_a_k_seed_training_run_writes_each_seeds_files(tmp_path):
    from robofish_ros.apps.train import train
    from robofish_ros.learning.train import TrainArgs
    out = tmp_path / "run"
    r = train(TrainArgs(task="target", out=str(out), episodes=6, seeds=(4, 9), num_fish=2, learning_starts=64,
                        eval_every=3, progress=False))
    assert r["seeds"] == [4, 9] and [s["seed"] for s in r["per_seed"]] == [4, 9]
    for s in (4, 9):
        d = out / f"seed-{s}"
        side = json.loads((d / "policy.safetensors.json").read_text())
        assert side["seed"] == s and side["validation"]["episodes"] in (3, 6)
        assert json.loads((d / "summary.json").read_text())["seed"] == s
        assert (d / "eval.csv").read_text().count("\n") == 3  # header + the two validations
    assert json.loads((out / "summary.json").read_text())["per_seed"][1]["seed"] == 9
    from robofish_ros.control import load_policy
    p4, p9 = load_policy(str(out / "seed-4" / "policy.safetensors")), load_policy(str(out / "seed-9" / "last.safetensors"))
    obs = np.random.default_rng(0).standard_normal((5, 12)).astype(np.float32)
    assert not np.allclose(p4.act(obs, {}), p9.act(obs, {}))


def test_k_seed_runs_refuse_what_they_cannot_do(tmp_path):
    from robofish_ros.learning.train import TrainArgs, validate
    with pytest.raises(ValueError, match="ppo"):
        validate(TrainArgs(algo="ppo", seeds=(0, 1)))
    with pytest.raises(ValueError, match="distinct"):
        validate(TrainArgs(seeds=(1, 1)))
    with pytest.raises(ValueError, match="does not resume"):
        validate(TrainArgs(seeds=(0, 1), resume=True))


# ------------------------------------------------------------- the stacked nets and acting (mutation survivors)
def test_a_stack_computes_each_member_as_its_own_sequential_does():
    """Against nn.Sequential built independently (Linear, ReLU, ..., Tanh): ReLU between layers only,
    tanh on the actor only, each member its own weights."""
    from torch import nn

    from robofish_ros.learning.td3 import Stack, mlp
    torch.manual_seed(0)
    for squash in (True, False):
        members = [mlp(5, 2, 16, nn.Tanh() if squash else None) for _ in range(3)]
        for m in members:  # big weights: tanh saturates, the last layer's output goes well below zero
            for p in m.parameters():
                p.data.mul_(4.0)
        st = Stack(members)
        x = torch.randn(3, 7, 5)
        y = st(x)
        for k, m in enumerate(members):
            assert torch.allclose(y[k], m(x[k]), atol=1e-5)
            assert torch.allclose(st.member(k)(x[k]), m(x[k]), atol=1e-5)
        assert (y.abs() <= 1).all() if squash else (y.min() < -1 and y.max() > 1)


def test_predict_adds_each_seeds_own_noise_and_clips():
    agent = TD3(12, 1, seeds=[1, 2])
    obs = np.random.default_rng(0).standard_normal((2 * 50, 12)).astype(np.float32)
    clean = agent.predict(obs)
    assert np.array_equal(clean, agent.predict(obs, 0.0)) and (np.abs(clean) < 1).all()  # no noise by default
    z = [np.random.default_rng(s) for s in (1, 2)]  # the seeds' generators, untouched so far
    expected = np.clip(np.concatenate([clean[k * 50:(k + 1) * 50] + 0.1 * z[k].standard_normal((50, 1))
                                       for k in range(2)]), -1, 1)
    assert np.allclose(agent.predict(obs, 0.1), expected, atol=1e-6)
    loud = agent.predict(obs, 10.0)
    assert loud.min() == -1.0 and loud.max() == 1.0 and loud.shape == (100, 1)


def test_the_replay_buffer_stays_full_after_wrapping_and_samples_every_row():
    from robofish_ros.learning.td3 import ReplayBuffer
    b = ReplayBuffer(1, 1, 5, np.random.default_rng(0))
    o = np.zeros((4, 1), np.float32)
    b.add(o, o, np.zeros(4), o, np.zeros(4))
    b.add(o, o, np.zeros(4), o, np.zeros(4))  # wraps: full
    b.add(o[:1], o[:1], np.zeros(1), o[:1], np.zeros(1))  # ptr + n < size now, still full
    assert len(b) == 5
    two = ReplayBuffer(1, 1, 10, np.random.default_rng(0))
    two.add(np.array([[0.0], [1.0]], np.float32), np.zeros((2, 1)), np.zeros(2), np.zeros((2, 1)), np.zeros(2))
    assert set(two.sample(200)[0][:, 0].tolist()) == {0.0, 1.0}


def test_each_seeds_n_step_replay_is_its_lone_runs():
    """3-step transitions of a K-seed run land in each seed's own buffer exactly as in its lone run
    (warm-up actions, so no learning to round differently; episodes end and autoreset meanwhile)."""
    n, steps = 3, 120  # fish per seed, vector steps
    cfg = TD3Config(n_step=3, learning_starts=10 ** 6, buffer_size=4096)
    seeds = [4, 9]
    many = TD3(12, 1, cfg, seeds=seeds)
    many.learn(RoboFishVectorEnv("target", num_envs=2 * n, early_stop=True, groups=2), total_steps=steps * n,
               env_seed=seeds)
    for k, s in enumerate(seeds):
        lone = TD3(12, 1, cfg, seed=s)
        lone.learn(RoboFishVectorEnv("target", num_envs=n, early_stop=True), total_steps=steps * n, env_seed=s)
        a, b = lone.buffer, many.buffers[k]
        assert len(a) == len(b) > 0
        for name in ("obs", "act", "rew", "nxt", "done", "horizon"):
            assert np.array_equal(getattr(a, name)[:len(a)], getattr(b, name)[:len(b)]), (s, name)
        assert (a.horizon[:len(a)] < cfg.n_step).any()  # some episodes ended inside the window (short horizons)
