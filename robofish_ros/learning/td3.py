"""TD3 (Fujimoto et al. 2018) with the paper's settings as defaults; DDPG is the same code with
twin critics, target smoothing and delayed actor updates switched off.

Read top to bottom like CleanRL's ``td3_continuous_action.py``; the agent has the
Stable-Baselines3 shape: ``learn``, ``predict``, ``save``, ``load``. Policy files are safetensors
plus a JSON sidecar describing what the network expects (:mod:`robofish_ros.control.policy_file`);
checkpoints are torch files loaded with ``weights_only=True``.
"""

from __future__ import annotations

import copy
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch import nn

from . import io
from .config import TD3Config

__all__ = ["TD3", "TD3Config", "ReplayBuffer", "mlp"]


def mlp(n_in, n_out, hidden, out_act=None):
    layers = [nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, n_out)]
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


class ReplayBuffer:
    def __init__(self, obs_dim, act_dim, size, rng):
        self.obs = np.zeros((size, obs_dim), np.float32)
        self.nxt = np.zeros((size, obs_dim), np.float32)
        self.act = np.zeros((size, act_dim), np.float32)
        self.rew = np.zeros(size, np.float32)
        self.done = np.zeros(size, np.float32)
        self.size, self.ptr, self.full, self.rng = size, 0, False, rng

    def add(self, o, a, r, o2, d):
        n = len(o)
        idx = (self.ptr + np.arange(n)) % self.size
        self.obs[idx], self.act[idx], self.rew[idx], self.nxt[idx], self.done[idx] = o, a, r, o2, d
        self.full |= self.ptr + n >= self.size
        self.ptr = (self.ptr + n) % self.size

    def __len__(self):
        return self.size if self.full else self.ptr

    def save(self, path) -> None:
        k = len(self)
        io.save_arrays(path, obs=self.obs[:k], nxt=self.nxt[:k], act=self.act[:k], rew=self.rew[:k],
                       done=self.done[:k], ptr=np.array(self.ptr), full=np.array(self.full))

    @classmethod
    def load(cls, path, size, rng) -> "ReplayBuffer":
        z = io.load_arrays(path)
        buf = cls(z["obs"].shape[1], z["act"].shape[1], size, rng)
        k = len(z["obs"])
        if k > size:
            raise ValueError(f"{path}: replay holds {k} transitions, more than the buffer size {size}")
        for name in ("obs", "nxt", "act", "rew", "done"):
            getattr(buf, name)[:k] = z[name]
        buf.ptr, buf.full = int(z["ptr"]), bool(z["full"])
        return buf

    def sample(self, n):
        i = self.rng.integers(0, len(self), n)
        return (torch.as_tensor(self.obs[i]), torch.as_tensor(self.act[i]), torch.as_tensor(self.rew[i]),
                torch.as_tensor(self.nxt[i]), torch.as_tensor(self.done[i]))


class TD3:
    def __init__(self, obs_dim: int, act_dim: int, cfg: TD3Config | None = None, seed: int = 0, device: str = "cpu",
                 meta: dict | None = None):
        self.cfg = c = cfg or TD3Config()
        self.obs_dim, self.act_dim, self.seed, self.device = obs_dim, act_dim, seed, torch.device(device)
        self.meta = dict(meta or {})
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.actor = mlp(obs_dim, act_dim, c.hidden, nn.Tanh()).to(self.device)
        self.q1 = mlp(obs_dim + act_dim, 1, c.hidden).to(self.device)
        self.q2 = mlp(obs_dim + act_dim, 1, c.hidden).to(self.device) if c.twin_critics else None
        self.actor_t = copy.deepcopy(self.actor)
        self.q1_t = copy.deepcopy(self.q1)
        self.q2_t = copy.deepcopy(self.q2) if self.q2 is not None else None
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=c.actor_lr)
        critic_params = list(self.q1.parameters()) + (list(self.q2.parameters()) if self.q2 is not None else [])
        self.critic_opt = torch.optim.Adam(critic_params, lr=c.critic_lr)
        self.n_updates = 0

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def predict(self, obs: np.ndarray, noise: float = 0.0) -> np.ndarray:
        o = torch.as_tensor(np.asarray(obs, np.float32).reshape(-1, self.obs_dim), device=self.device)
        a = self.actor(o).cpu().numpy()
        if noise > 0:
            a = a + noise * self.rng.standard_normal(a.shape)
        return np.clip(a, -1.0, 1.0)

    # ---------------------------------------------------------------- learning
    def update(self, batch) -> dict:
        c = self.cfg
        o, a, r, o2, d = (t.to(self.device) for t in batch)
        with torch.no_grad():
            a2 = self.actor_t(o2)
            if c.policy_noise > 0:
                eps = (torch.randn_like(a2) * c.policy_noise).clamp(-c.noise_clip, c.noise_clip)
                a2 = (a2 + eps).clamp(-1.0, 1.0)
            x2 = torch.cat([o2, a2], 1)
            q_next = self.q1_t(x2)
            if self.q2_t is not None:
                q_next = torch.min(q_next, self.q2_t(x2))
            y = r[:, None] + c.gamma * (1.0 - d[:, None]) * q_next  # eq. 36
        x = torch.cat([o, a], 1)
        loss = ((self.q1(x) - y) ** 2).mean()  # eq. 37
        if self.q2 is not None:
            loss = loss + ((self.q2(x) - y) ** 2).mean()
        self.critic_opt.zero_grad()
        loss.backward()
        self.critic_opt.step()
        self.n_updates += 1
        out = {"critic_loss": loss.item()}
        if self.n_updates % c.policy_delay == 0:
            actor_loss = -self.q1(torch.cat([o, self.actor(o)], 1)).mean()  # eq. 38
            self.actor_opt.zero_grad()
            actor_loss.backward()
            self.actor_opt.step()
            with torch.no_grad():
                for net, tgt in ((self.actor, self.actor_t), (self.q1, self.q1_t), (self.q2, self.q2_t)):
                    if net is None:
                        continue
                    for p, pt in zip(net.parameters(), tgt.parameters()):
                        pt.mul_(1.0 - c.tau).add_(c.tau * p)
            out["actor_loss"] = actor_loss.item()
        return out

    def learn(self, env, total_steps: int, callback=None, env_seed: int | None = None) -> "TD3":
        """Off-policy loop over a vector env with same-step autoreset (``infos['final_obs']``).

        ``callback(agent, steps, rew, term, trunc, info)`` runs after every vector step; returning
        False stops. ``steps`` counts transitions (all fish) within this call.
        """
        c = self.cfg
        n = env.num_envs
        buf = getattr(self, "buffer", None) or ReplayBuffer(self.obs_dim, self.act_dim, c.buffer_size, self.rng)
        self.buffer = buf
        obs, _ = env.reset(seed=self.seed if env_seed is None else env_seed)
        steps = 0
        debt = 0.0
        while steps < total_steps:
            if len(buf) < c.learning_starts:
                act = self.rng.uniform(-1, 1, (n, self.act_dim))
            else:
                act = self.predict(obs, c.exploration_noise)
            nxt, rew, term, trunc, info = env.step(act)
            real_next = nxt.copy()
            if "final_obs" in info:
                m = np.asarray(info["_final_obs"], bool)
                if m.any():  # Gymnasium's own vector envs hand an object array of observations
                    real_next[m] = np.stack(list(info["final_obs"][m]))
            buf.add(obs, act, rew, real_next, term.astype(np.float32))  # truncation bootstraps
            obs = nxt
            steps += n
            if len(buf) >= max(c.learning_starts, c.batch_size):
                debt += c.updates_per_step * n
                while debt >= 1.0:
                    self.update(buf.sample(c.batch_size))
                    debt -= 1.0
            if callback is not None and callback(self, steps, rew, term, trunc, info) is False:
                break
        return self

    # ------------------------------------------------------------ persistence
    def sidecar(self) -> dict:
        return {"algo": "td3" if self.cfg.twin_critics else "ddpg", "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                "seed": self.seed, "config": asdict(self.cfg), **self.meta}

    def _nets(self) -> dict:
        nets = {"actor": self.actor, "q1": self.q1, "actor_t": self.actor_t, "q1_t": self.q1_t}
        if self.q2 is not None:
            nets.update(q2=self.q2, q2_t=self.q2_t)
        return nets

    def save(self, path: str | Path) -> Path:
        """The policy file: actor and critics, safetensors + sidecar (atomic, see :mod:`.io`)."""
        state = {k: v.state_dict() for k, v in self._nets().items() if not k.endswith("_t")}
        return io.save(path, state, self.sidecar())

    def save_checkpoint(self, path: str | Path, extra: dict | None = None) -> Path:
        """Everything needed to resume: nets, targets, optimisers, counters, generators, replay buffer."""
        path = Path(path)
        state = {k: v.state_dict() for k, v in self._nets().items()}
        state.update(actor_opt=self.actor_opt.state_dict(), critic_opt=self.critic_opt.state_dict(),
                     torch_rng=torch.get_rng_state())
        buf = getattr(self, "buffer", None)
        if buf is not None:
            buf.save(Path(str(path) + ".replay.npz"))
        side = {**self.sidecar(), "n_updates": self.n_updates, "np_rng": self.rng.bit_generator.state,
                "replay": buf is not None, **(extra or {})}
        return io.save_torch(path, state, side)

    @classmethod
    def load(cls, path: str | Path, obs_dim: int | None = None, act_dim: int | None = None,
             task: str | None = None, checkpoint: bool = False) -> "TD3":
        side = io.read_sidecar(path, obs_dim, act_dim, task, algo=("td3", "ddpg"))
        known = TD3Config.__dataclass_fields__
        cfg = TD3Config(**{k: v for k, v in side.get("config", {}).items() if k in known})
        skip = ("obs_dim", "act_dim", "seed", "config", "algo", "n_updates", "np_rng", "replay")
        agent = cls(side["obs_dim"], side["act_dim"], cfg, seed=side.get("seed", 0),
                    meta={k: v for k, v in side.items() if k not in skip})
        state = io.load_state(path)
        try:
            for k, net in agent._nets().items():
                if k in state:
                    net.load_state_dict(state[k])
                elif not k.endswith("_t"):
                    raise KeyError(k)
            if not checkpoint:
                for k in ("actor", "q1", "q2"):
                    if k in agent._nets():
                        agent._nets()[k + "_t"].load_state_dict(agent._nets()[k].state_dict())
            else:
                agent.actor_opt.load_state_dict(state["actor_opt"])
                agent.critic_opt.load_state_dict(state["critic_opt"])
                torch.set_rng_state(state["torch_rng"])
                agent.n_updates = int(side["n_updates"])
                agent.rng.bit_generator.state = side["np_rng"]
                if side.get("replay"):
                    agent.buffer = ReplayBuffer.load(Path(str(path) + ".replay.npz"), cfg.buffer_size, agent.rng)
        except (KeyError, RuntimeError, ValueError) as e:
            raise ValueError(f"{path}: weights do not match the sidecar's network ({type(e).__name__}: {e})") from None
        return agent
