"""TD3 and PPO storage and bootstrapping on scripted episodes: what goes into the replay buffer and
the rollout, the TD target on termination vs truncation, TD3's delayed actor and target updates."""

import numpy as np
import pytest
import torch
from torch import nn

from robofish_ros.learning.ppo import PPO, PPOConfig
from robofish_ros.learning.td3 import TD3, ReplayBuffer, TD3Config


class ScriptedEnv:
    """A vector env with same-step autoreset whose episodes end on a script.

    Observation of fish i: [steps since its reset, i]; reward of step t for fish i: 10 t + i.
    ``ends`` maps (step t, fish i) -> "term" or "trunc".
    """

    def __init__(self, n, ends):
        self.num_envs, self.ends = n, ends
        self.actions = []

    def _obs(self):
        return np.stack([self.k, np.arange(self.num_envs)], axis=1).astype(np.float32)

    def reset(self, seed=None, options=None):
        self.t, self.k = 0, np.zeros(self.num_envs)
        return self._obs(), {}

    def step(self, actions):
        self.actions.append(np.array(actions, copy=True))
        self.t += 1
        self.k += 1
        n = self.num_envs
        term = np.array([self.ends.get((self.t, i)) == "term" for i in range(n)])
        trunc = np.array([self.ends.get((self.t, i)) == "trunc" for i in range(n)])
        rew = 10.0 * self.t + np.arange(n)
        obs, info = self._obs(), {}
        done = term | trunc
        if done.any():
            info = {"final_obs": obs.copy(), "_final_obs": done.copy()}
            self.k[done] = 0
            obs = self._obs()
        return obs, rew, term, trunc, info


# ------------------------------------------------------------------------ TD3 storage
def test_td3_replay_stores_final_obs_and_only_termination_as_done():
    env = ScriptedEnv(2, {(2, 0): "trunc", (3, 1): "term", (5, 0): "term", (5, 1): "trunc"})
    agent = TD3(2, 1, TD3Config(learning_starts=10 ** 6, buffer_size=64), seed=0)
    agent.learn(env, total_steps=12)
    b = agent.buffer
    assert len(b) == 12 and agent.n_updates == 0
    k = {0: 0, 1: 0}
    for t in range(1, 7):
        for i in range(2):
            row = 2 * (t - 1) + i
            assert b.obs[row].tolist() == [k[i], i]
            assert b.nxt[row].tolist() == [k[i] + 1, i]  # the episode's own next obs, never the reset one
            assert b.rew[row] == 10 * t + i
            assert b.done[row] == (1.0 if env.ends.get((t, i)) == "term" else 0.0)
            np.testing.assert_array_equal(b.act[row], np.asarray(env.actions[t - 1][i], np.float32))
            k[i] = 0 if (t, i) in env.ends else k[i] + 1
    assert np.all(np.abs(b.act[:12]) <= 1.0) and len(np.unique(b.act[:12])) == 12  # uniform random warm-up


@pytest.mark.parametrize("utd, updates", [(0.5, 3), (0.25, 1), (1.0, 6)])
def test_td3_updates_per_transition_after_warm_up(utd, updates):
    env = ScriptedEnv(2, {})
    agent = TD3(2, 1, TD3Config(learning_starts=8, batch_size=4, updates_per_step=utd), seed=0)
    agent.learn(env, total_steps=12)  # 6 vector steps, the buffer reaches 8 at the 4th
    assert agent.n_updates == updates


def test_td3_callback_stops_learning():
    env = ScriptedEnv(3, {})
    agent = TD3(2, 1, TD3Config(learning_starts=10 ** 6), seed=0)
    seen = []
    agent.learn(env, total_steps=300, callback=lambda ag, steps, *rest: seen.append(steps) or steps < 9)
    assert seen == [3, 6, 9] and len(agent.buffer) == 9


def test_td3_replay_buffer_wraps_saves_and_samples_only_filled_rows(tmp_path):
    rng = np.random.default_rng(0)
    b = ReplayBuffer(2, 1, 5, rng)
    rows = lambda lo, hi: np.arange(lo, hi, dtype=np.float32)  # noqa: E731
    b.add(np.stack([rows(0, 3)] * 2, 1), rows(0, 3)[:, None], rows(0, 3), np.stack([rows(0, 3)] * 2, 1), np.zeros(3))
    assert (len(b), b.ptr, b.full) == (3, 3, False)
    for _ in range(20):
        o, a, r, o2, d = b.sample(64)
        assert set(r.numpy().tolist()) <= {0.0, 1.0, 2.0}
    b.add(np.stack([rows(3, 7)] * 2, 1), rows(3, 7)[:, None], rows(3, 7), np.stack([rows(3, 7)] * 2, 1), np.ones(4))
    assert (len(b), b.ptr, b.full) == (5, 2, True)
    assert b.rew.tolist() == [5.0, 6.0, 2.0, 3.0, 4.0]  # oldest rows overwritten first
    assert b.done.tolist() == [1.0, 1.0, 0.0, 1.0, 1.0]
    b.save(tmp_path / "r.npz")
    back = ReplayBuffer.load(tmp_path / "r.npz", 5, np.random.default_rng(0))
    assert (back.ptr, back.full, len(back)) == (2, True, 5)
    for name in ("obs", "nxt", "act", "rew", "done"):
        np.testing.assert_array_equal(getattr(back, name), getattr(b, name))
    with pytest.raises(ValueError, match="more than the buffer size"):
        ReplayBuffer.load(tmp_path / "r.npz", 4, np.random.default_rng(0))


# ----------------------------------------------------------------------- TD3 target
def _constant(net, value):
    with torch.no_grad():
        net[-1].weight.zero_()
        net[-1].bias.fill_(value)


def _batch(r, d):
    return (torch.zeros(1, 2), torch.zeros(1, 1), torch.tensor([r]), torch.ones(1, 2), torch.tensor([d]))


@pytest.mark.parametrize("done, target", [(0.0, 1.0 + 0.9 * 5.0), (1.0, 1.0)])
def test_td3_target_bootstraps_unless_terminated(done, target):
    """Online critics output 0, target critics 5 and 7: y = r + gamma (1 - d) min(5, 7), and the
    critic loss (before the step) is the two critics' squared errors 2 y^2."""
    agent = TD3(2, 1, TD3Config(gamma=0.9), seed=0)
    for net, v in ((agent.q1, 0.0), (agent.q2, 0.0), (agent.q1_t, 5.0), (agent.q2_t, 7.0)):
        _constant(net, v)
    out = agent.update(_batch(1.0, done))
    assert out["critic_loss"] == pytest.approx(2 * target ** 2, rel=1e-6)


def test_ddpg_target_uses_its_single_critic():
    agent = TD3(2, 1, TD3Config.ddpg(gamma=0.5), seed=0)
    _constant(agent.q1, 0.0)
    _constant(agent.q1_t, 4.0)
    assert agent.update(_batch(2.0, 0.0))["critic_loss"] == pytest.approx((2.0 + 0.5 * 4.0) ** 2, rel=1e-6)


def _params(net):
    return [p.detach().clone() for p in net.parameters()]


def _same(a, b):
    return all(torch.equal(x, y) for x, y in zip(a, b))


@pytest.mark.parametrize("delay", [1, 3])
def test_td3_actor_and_targets_change_only_every_policy_delay(delay):
    agent = TD3(3, 1, TD3Config(policy_delay=delay, batch_size=16, tau=0.1), seed=0)
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(3, 1, 64, rng)
    o = rng.standard_normal((64, 3)).astype(np.float32)
    buf.add(o, rng.uniform(-1, 1, (64, 1)), rng.standard_normal(64), o[::-1], np.zeros(64))
    for i in range(1, 2 * delay + 2):
        before = {k: _params(getattr(agent, k)) for k in ("actor", "q1", "q2", "actor_t", "q1_t", "q2_t")}
        out = agent.update(buf.sample(16))
        actor_step = i % delay == 0
        assert ("actor_loss" in out) == actor_step, i
        assert not _same(before["q1"], _params(agent.q1)) and not _same(before["q2"], _params(agent.q2))
        assert _same(before["actor"], _params(agent.actor)) != actor_step, i
        for online, tgt in (("actor", "actor_t"), ("q1", "q1_t"), ("q2", "q2_t")):
            now = _params(getattr(agent, tgt))
            if actor_step:  # Polyak: target <- (1 - tau) target + tau online, online after its step
                for old, new, p in zip(before[tgt], now, _params(getattr(agent, online))):
                    torch.testing.assert_close(new, 0.9 * old + 0.1 * p, rtol=1e-6, atol=1e-7)
            else:
                assert _same(before[tgt], now), (i, tgt)
    assert agent.n_updates == 2 * delay + 1


# ------------------------------------------------------------------------ PPO rollout
def _ppo_rollout(gae_lambda):
    """One rollout of 4 steps, 2 fish: fish 0 truncated and fish 1 terminated at step 3. Rewards 1,
    gamma 0.5, critic V(o) = o[0] (steps since reset): returns what PPO hands its update."""
    env = ScriptedEnv(2, {(3, 0): "trunc", (3, 1): "term"})
    env.step_rewards = None
    agent = PPO(2, 1, PPOConfig(n_steps=4, gamma=0.5, gae_lambda=gae_lambda), seed=0)
    critic = nn.Linear(2, 1)
    with torch.no_grad():
        critic.weight.copy_(torch.tensor([[1.0, 0.0]]))
        critic.bias.zero_()
    agent.critic = critic
    seen = {}
    agent._update = lambda O, A, LP, ADV, RET: seen.update(O=O, A=A, LP=LP, ADV=ADV, RET=RET)

    def unit_rewards(actions, _step=env.step):
        obs, rew, term, trunc, info = _step(actions)
        return obs, np.ones_like(rew), term, trunc, info
    env.step = unit_rewards
    agent.learn(env, total_steps=8)
    return agent, env, seen


@pytest.mark.parametrize("lam, adv0, adv1", [
    # fish 0 (truncated at step 3: reward 1 + gamma V(final obs [3, 0]) = 2.5), fish 1 (terminated: 1)
    (1.0, [2.125, 1.25, 0.5, 1.5], [1.75, 0.5, -1.0, 1.5]),
    (0.5, [1.78125, 1.125, 0.5, 1.5], [1.6875, 0.75, -1.0, 1.5]),
])
def test_ppo_truncation_bootstraps_and_termination_does_not(lam, adv0, adv1):
    agent, env, seen = _ppo_rollout(lam)
    V = np.array([[0, 0], [1, 1], [2, 2], [0, 0]], float)  # V of the observation each step started from
    adv = seen["ADV"].reshape(4, 2)
    np.testing.assert_allclose(adv[:, 0], adv0, atol=1e-6)
    np.testing.assert_allclose(adv[:, 1], adv1, atol=1e-6)
    np.testing.assert_allclose(seen["RET"].reshape(4, 2), adv + V, atol=1e-6)


def test_ppo_rollout_storage_order_and_log_probs():
    agent, env, seen = _ppo_rollout(0.95)
    O = seen["O"].reshape(4, 2, 2)
    np.testing.assert_array_equal(O[:, :, 0], [[0, 0], [1, 1], [2, 2], [0, 0]])  # reset after step 3
    np.testing.assert_array_equal(O[:, :, 1], [[0, 1]] * 4)
    A = seen["A"].reshape(4, 2, 1)
    for k in range(4):  # the env got the sampled actions clipped; the rollout keeps them unclipped
        np.testing.assert_array_equal(env.actions[k], np.clip(A[k], -1.0, 1.0))
    with torch.no_grad():
        lp = agent._dist(torch.as_tensor(seen["O"])).log_prob(torch.as_tensor(seen["A"])).sum(-1).numpy()
    np.testing.assert_allclose(seen["LP"], lp, atol=1e-5)


# ------------------------------------------------------------------------ n-step returns
def _nstep_expected(n_fish, T, ends, n, gamma):
    """Every n-step transition of a ScriptedEnv stream, written from the definition: for each fish and
    each start step j, the rewards of steps j .. min(j + n - 1, episode end), discounted from j; done only
    when the episode ended there by termination. Keys (fish, obs count k at j, steps m); values (R, done,
    next obs count)."""
    out = {}
    for i in range(n_fish):
        end_steps = sorted(t for (t, f) in ends if f == i)
        k = 0
        for j in range(1, T + 1):  # step j takes the obs with count k to the next
            e = next((t for t in end_steps if t >= j), None)
            last = j + n - 1
            m = n
            if e is not None and e <= last:
                last, m = e, e - j + 1
            elif last > T:
                k = 0 if (e == j) else k + 1
                continue
            R = sum(gamma ** q * (10.0 * (j + q) + i) for q in range(m))
            done = float(e == last and ends.get((e, i)) == "term")
            out[(i, j)] = (k, m, R, done, k + m)
            k = 0 if e == j else k + 1
    return out


def test_td3_n_step_transitions_sum_discounted_rewards_and_stop_at_episode_ends():
    ends = {(2, 0): "trunc", (3, 1): "term", (7, 0): "term", (8, 1): "trunc", (9, 0): "trunc"}
    n, gamma, T = 3, 0.5, 12
    env = ScriptedEnv(2, ends)
    agent = TD3(2, 1, TD3Config(learning_starts=10 ** 6, buffer_size=64, n_step=n, gamma=gamma), seed=0)
    agent.learn(env, total_steps=2 * T)
    b = agent.buffer
    want = _nstep_expected(2, T, ends, n, gamma)
    got = {}
    for row in range(len(b)):
        i, k = int(b.obs[row, 1]), int(b.obs[row, 0])
        got.setdefault(i, []).append((k, int(b.horizon[row]), round(float(b.rew[row]), 3), float(b.done[row]),
                                      int(b.nxt[row, 0])))
    for i in (0, 1):
        exp = sorted((k, m, round(R, 3), d, k2) for (f, _), (k, m, R, d, k2) in want.items() if f == i)
        assert sorted(got[i]) == exp
    # one n-step transition per one-step transition, except the last n - 1 starts still open
    assert len(b) == len(want) == 2 * T - sum(1 for i in (0, 1) for j in range(T - n + 2, T + 1)
                                               if not any((t, i) in ends for t in range(j, T + 1)))


def test_td3_n_step_target_bootstraps_with_gamma_to_the_horizon():
    torch.manual_seed(0)
    c = TD3Config(gamma=0.9, n_step=3, policy_noise=0.0, noise_clip=0.0)
    agent = TD3(2, 1, c, seed=0)
    B = 8
    o, a, o2 = torch.randn(B, 2), torch.rand(B, 1) * 2 - 1, torch.randn(B, 2)
    r, d = torch.randn(B), torch.zeros(B)
    m = torch.tensor([1.0, 2.0, 3.0, 3.0, 3.0, 1.0, 2.0, 3.0])
    with torch.no_grad():
        x2 = torch.cat([o2, agent.actor_t(o2)], 1)
        qn = torch.min(agent.q1_t(x2), agent.q2_t(x2))[:, 0]
        y = r + 0.9 ** m * qn
        x = torch.cat([o, a], 1)
        want = float(((agent.q1(x)[:, 0] - y) ** 2).mean() + ((agent.q2(x)[:, 0] - y) ** 2).mean())
        y1 = r + 0.9 * qn  # the one-step target: what a dropped horizon would give
        one = float(((agent.q1(x)[:, 0] - y1) ** 2).mean() + ((agent.q2(x)[:, 0] - y1) ** 2).mean())
    out = agent.update((o, a, r, o2, d, m))
    assert out["critic_loss"] == pytest.approx(want, rel=1e-5) and abs(want - one) > 1e-3
