"""PPO (Schulman et al. 2017): clipped surrogate objective, GAE(lambda), batched rollouts.

Read top to bottom like CleanRL's ``ppo_continuous_action.py``: a Gaussian policy with a
state-independent log-std, a separate value network, rollouts of ``n_steps`` per fish from the
vector env, then ``epochs`` passes of minibatch updates. Truncated episodes bootstrap from the
value of their final observation (``infos['final_obs']``). Same shape as :class:`~.td3.TD3`:
``learn``, ``predict``, ``save``, ``load``; files are written by :mod:`.io` (policies as safetensors).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch import nn

from . import io
from .config import PPOConfig
from .td3 import mlp


class PPO:
    def __init__(self, obs_dim: int, act_dim: int, cfg: PPOConfig | None = None, seed: int = 0, device: str = "cpu",
                 meta: dict | None = None):
        self.cfg = c = cfg or PPOConfig()
        self.obs_dim, self.act_dim, self.seed, self.device = obs_dim, act_dim, seed, torch.device(device)
        self.meta = dict(meta or {})
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.actor = mlp(obs_dim, act_dim, c.hidden).to(self.device)
        self.critic = mlp(obs_dim, 1, c.hidden).to(self.device)
        self.log_std = nn.Parameter(torch.full((act_dim,), c.init_log_std, device=self.device))
        self.opt = torch.optim.Adam([*self.actor.parameters(), *self.critic.parameters(), self.log_std], lr=c.lr, eps=1e-5)
        self.n_updates = 0

    def _t(self, x):
        return torch.as_tensor(np.asarray(x, np.float32), device=self.device)

    @torch.no_grad()
    def predict(self, obs: np.ndarray, noise: float = 0.0) -> np.ndarray:
        mean = self.actor(self._t(obs).reshape(-1, self.obs_dim)).cpu().numpy()
        return np.clip(mean, -1.0, 1.0)

    def _dist(self, o):
        return torch.distributions.Normal(self.actor(o), self.log_std.exp())

    def learn(self, env, total_steps: int, callback=None, env_seed: int | list[int] | None = None) -> "PPO":
        c = self.cfg
        if isinstance(env_seed, list):  # the Agent protocol's per-seed list: one seed here
            (env_seed,) = env_seed
        n = env.num_envs
        obs, _ = env.reset(seed=self.seed if env_seed is None else env_seed)
        steps = 0
        shape = (c.n_steps, n)
        while steps < total_steps:
            O = np.zeros((*shape, self.obs_dim), np.float32)
            A = np.zeros((*shape, self.act_dim), np.float32)
            LP, R, V = np.zeros(shape, np.float32), np.zeros(shape, np.float32), np.zeros(shape, np.float32)
            D = np.zeros(shape, np.float32)  # episode ended after this step (term or trunc)
            stop = False
            for k in range(c.n_steps):
                with torch.no_grad():
                    o = self._t(obs)
                    dist = self._dist(o)
                    a = dist.sample()
                    LP[k] = dist.log_prob(a).sum(-1).cpu().numpy()
                    V[k] = self.critic(o)[:, 0].cpu().numpy()
                a = a.cpu().numpy()
                nxt, rew, term, trunc, info = env.step(np.clip(a, -1.0, 1.0))
                rew = np.asarray(rew, np.float32).copy()
                if np.any(trunc & ~term) and "final_obs" in info:
                    # time limit is not failure: bootstrap the cut-off return from the critic
                    m = np.flatnonzero(trunc & ~term)
                    with torch.no_grad():
                        vf = self.critic(self._t(np.stack(info["final_obs"][m])))[:, 0].cpu().numpy()
                    rew[m] += c.gamma * vf
                O[k], A[k], R[k], D[k] = obs, a, rew, (term | trunc)
                obs = nxt
                steps += n
                if callback is not None and callback(self, steps, rew, term, trunc, info) is False:
                    stop = True
                    break
            if stop:
                break
            with torch.no_grad():
                v_last = self.critic(self._t(obs))[:, 0].cpu().numpy()
            adv = np.zeros(shape, np.float32)
            last = np.zeros(n, np.float32)
            for k in reversed(range(c.n_steps)):
                v_next = v_last if k == c.n_steps - 1 else V[k + 1]
                nonterm = 1.0 - D[k]
                delta = R[k] + c.gamma * v_next * nonterm - V[k]
                last = delta + c.gamma * c.gae_lambda * nonterm * last
                adv[k] = last
            self._update(O.reshape(-1, self.obs_dim), A.reshape(-1, self.act_dim), LP.reshape(-1),
                         adv.reshape(-1), (adv + V).reshape(-1))
        return self

    def _update(self, O, A, LP, ADV, RET):
        c = self.cfg
        O, A, LP, ADV, RET = (self._t(x) for x in (O, A, LP, ADV, RET))
        N = len(O)
        for _ in range(c.epochs):
            perm = torch.as_tensor(self.rng.permutation(N))
            for s in range(0, N, c.minibatch_size):
                j = perm[s:s + c.minibatch_size]
                dist = self._dist(O[j])
                lp = dist.log_prob(A[j]).sum(-1)
                ratio = (lp - LP[j]).exp()
                adv = ADV[j]
                if c.norm_adv and len(j) > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                pg = torch.max(-adv * ratio, -adv * ratio.clamp(1 - c.clip, 1 + c.clip)).mean()
                vloss = 0.5 * ((self.critic(O[j])[:, 0] - RET[j]) ** 2).mean()
                ent = dist.entropy().sum(-1).mean()
                loss = pg + c.vf_coef * vloss - c.ent_coef * ent
                self.opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_([*self.actor.parameters(), *self.critic.parameters(), self.log_std],
                                         c.max_grad_norm)
                self.opt.step()
                self.n_updates += 1

    # ------------------------------------------------------------ persistence
    @property
    def seeds(self) -> list[int]:
        return [self.seed]  # one seed per agent (Agent protocol: k = 0 only)

    def deploy_actor(self, k: int = 0) -> nn.Sequential:
        """The actor that is validated and shipped: the policy's mean."""
        self._one_seed(k)
        return self.actor

    def _one_seed(self, k: int) -> None:
        if k != 0:
            raise ValueError(f"a PPO agent trains one seed (k = 0), not k = {k}")

    def sidecar(self, k: int = 0) -> dict:
        self._one_seed(k)
        return {"algo": "ppo", "obs_dim": self.obs_dim, "act_dim": self.act_dim, "seed": self.seed,
                "config": asdict(self.cfg), **self.meta}

    def _state(self) -> dict:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(), "log_std": self.log_std.data}

    def policy_state(self, k: int = 0) -> dict:
        """What the policy file holds: actor, critic and log-std (views of the live tensors)."""
        self._one_seed(k)
        return self._state()

    def save(self, path: str | Path, k: int = 0, meta: dict | None = None) -> Path:
        """The policy file: :meth:`policy_state`, safetensors + sidecar (``meta`` added to it)."""
        return io.save(path, self.policy_state(k), {**self.sidecar(k), **(meta or {})})

    def save_checkpoint(self, path: str | Path, extra: dict | None = None) -> Path:
        state = {**self._state(), "opt": self.opt.state_dict(), "torch_rng": torch.get_rng_state()}
        side = {**self.sidecar(), "n_updates": self.n_updates, "np_rng": self.rng.bit_generator.state, **(extra or {})}
        return io.save_torch(path, state, side)

    @classmethod
    def load(cls, path: str | Path, obs_dim: int | None = None, act_dim: int | None = None,
             task: str | None = None, checkpoint: bool = False) -> "PPO":
        side = io.read_sidecar(path, obs_dim, act_dim, task, algo=("ppo",))
        known = PPOConfig.__dataclass_fields__
        cfg = PPOConfig(**{k: v for k, v in side.get("config", {}).items() if k in known})
        skip = ("obs_dim", "act_dim", "seed", "config", "algo", "n_updates", "np_rng")
        agent = cls(side["obs_dim"], side["act_dim"], cfg, seed=side.get("seed", 0),
                    meta={k: v for k, v in side.items() if k not in skip})
        state = io.load_state(path)
        try:
            agent.actor.load_state_dict(state["actor"])
            agent.critic.load_state_dict(state["critic"])
            agent.log_std.data.copy_(state["log_std"])
            if checkpoint:
                agent.opt.load_state_dict(state["opt"])
                torch.set_rng_state(state["torch_rng"])
                agent.n_updates = int(side["n_updates"])
                agent.rng.bit_generator.state = side["np_rng"]
        except (KeyError, RuntimeError, ValueError) as e:
            raise ValueError(f"{path}: weights do not match the sidecar's network ({type(e).__name__}: {e})") from None
        return agent
