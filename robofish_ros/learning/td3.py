"""TD3 (Fujimoto et al. 2018) with the paper's settings as defaults; DDPG is the same code with
twin critics, target smoothing and delayed actor updates switched off.

Read top to bottom like CleanRL's ``td3_continuous_action.py``; the agent has the
Stable-Baselines3 shape: ``learn``, ``predict``, ``save``, ``load``. Policy files are safetensors
plus a JSON sidecar describing what the network expects (:mod:`robofish_ros.control.policy_file`);
checkpoints are torch files loaded with ``weights_only=True``.

**K seeds in one agent.** ``TD3(..., seeds=[s0, s1, ...])`` trains K independent learners as one
batched computation: every network is a stack of K (critics: K x 2) MLPs whose layers run as one
batched matmul (``torch.baddbmm``). Each seed keeps everything of its own -- initial weights (made
exactly as a lone run makes them), torch generator (target smoothing), numpy generator
(exploration, warm-up actions, replay sampling), replay buffer, optimiser state -- so seed k of a
K-seed agent is a lone agent of seed k in distribution. It is not bit for bit: the batched matmul
of a 128 -> 1 output layer rounds differently from the lone one in the last bit (~1e-8 after a few
updates), and training amplifies that; the initial weights, the episode stream of each seed's fish
and every generator's stream are identical (``test/test_multi_seed.py``). One seed (the default)
is the same code with K = 1.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch import nn

from . import io
from .config import DEPLOY, TD3Config

__all__ = ["TD3", "TD3Config", "ReplayBuffer", "Stack", "mlp"]


def mlp(n_in, n_out, hidden, out_act=None):
    layers = [nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, n_out)]
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


class Stack(nn.Module):
    """M MLPs of one shape as stacked parameters: layer j holds ``W[j]`` (M, out, in) and ``b[j]`` (M, out).

    ``forward(x)`` takes (M, B, in) and runs every member at once (one ``baddbmm`` a layer, ReLU
    between, tanh at the end if ``squash``). :meth:`member` returns member m as an ordinary
    ``nn.Sequential`` whose tensors *are* the stack's (views, for the policy file and for tests).
    """

    def __init__(self, members: list[nn.Sequential]):
        super().__init__()
        linears = [[m for m in seq if isinstance(m, nn.Linear)] for seq in members]
        self.squash = isinstance(list(members[0])[-1], nn.Tanh)
        self.W = nn.ParameterList(nn.Parameter(torch.stack([ls[j].weight.detach() for ls in linears]))
                                  for j in range(len(linears[0])))
        self.b = nn.ParameterList(nn.Parameter(torch.stack([ls[j].bias.detach() for ls in linears]))
                                  for j in range(len(linears[0])))

    def forward(self, x: torch.Tensor, members: slice | None = None, frozen: bool = False) -> torch.Tensor:
        """``frozen``: the parameters as constants (gradients flow to ``x`` only: the actor's loss through
        the critic needs no critic weight gradients, a third of that backward pass)."""
        last = len(self.W) - 1
        for j, (W, b) in enumerate(self.layers()):
            if members is not None:
                W, b = W[members], b[members]
            if frozen:
                W, b = W.detach(), b.detach()
            x = torch.baddbmm(b[:, None, :], x, W.transpose(1, 2))
            if j < last:
                x = torch.relu(x)
        return torch.tanh(x) if self.squash else x

    def layers(self):
        """(W[j], b[j]) of every layer, from the lists' own storage: a ParameterList hands its items one
        index at a time (each a name built and looked up), about 0.2 ms of every update here."""
        return zip(self.W._parameters.values(), self.b._parameters.values())

    def member(self, m: int) -> nn.Sequential:
        """Member m as ``nn.Sequential`` (Linear, ReLU, ..., [Tanh]) sharing the stack's storage."""
        layers = []
        for j, (W, b) in enumerate(zip(self.W, self.b)):
            lin = nn.Linear(W.shape[2], W.shape[1])
            lin.weight, lin.bias = nn.Parameter(W.data[m], requires_grad=False), nn.Parameter(b.data[m],
                                                                                             requires_grad=False)
            layers += [lin, nn.ReLU()] if j < len(self.W) - 1 else [lin]
        if self.squash:
            layers.append(nn.Tanh())
        return nn.Sequential(*layers)

    def keep(self, idx: list[int]) -> None:
        """Keep only members ``idx`` (in that order)."""
        for plist in (self.W, self.b):
            for j in range(len(plist)):
                plist[j] = nn.Parameter(plist[j].data[idx].clone())


class ReplayBuffer:
    """Transitions (o, a, r, o', done) and, for n-step returns, ``horizon``: the steps m between o and o'
    (r is then the discounted sum of m rewards and the target bootstraps with gamma^m; 1 for one-step)."""

    def __init__(self, obs_dim, act_dim, size, rng):
        self.obs = np.zeros((size, obs_dim), np.float32)
        self.nxt = np.zeros((size, obs_dim), np.float32)
        self.act = np.zeros((size, act_dim), np.float32)
        self.rew = np.zeros(size, np.float32)
        self.done = np.zeros(size, np.float32)
        self.horizon = np.ones(size, np.float32)
        self.size, self.ptr, self.full, self.rng = size, 0, False, rng

    def add(self, o, a, r, o2, d, m=None):
        n = len(o)
        idx = (self.ptr + np.arange(n)) % self.size
        self.obs[idx], self.act[idx], self.rew[idx], self.nxt[idx], self.done[idx] = o, a, r, o2, d
        self.horizon[idx] = 1.0 if m is None else m
        self.full |= self.ptr + n >= self.size
        self.ptr = (self.ptr + n) % self.size

    def __len__(self):
        return self.size if self.full else self.ptr

    def save(self, path) -> None:
        k = len(self)
        io.save_arrays(path, obs=self.obs[:k], nxt=self.nxt[:k], act=self.act[:k], rew=self.rew[:k],
                       done=self.done[:k], horizon=self.horizon[:k], ptr=np.array(self.ptr), full=np.array(self.full))

    @classmethod
    def load(cls, path, size, rng) -> "ReplayBuffer":
        z = io.load_arrays(path)
        buf = cls(z["obs"].shape[1], z["act"].shape[1], size, rng)
        k = len(z["obs"])
        if k > size:
            raise ValueError(f"{path}: replay holds {k} transitions, more than the buffer size {size}")
        for name in ("obs", "nxt", "act", "rew", "done", "horizon"):
            if name in z:  # replays saved before n-step returns hold one-step transitions (horizon 1)
                getattr(buf, name)[:k] = z[name]
        buf.ptr, buf.full = int(z["ptr"]), bool(z["full"])
        return buf

    def sample(self, n, horizon: bool = False):
        """n transitions drawn uniformly: (o, a, r, o', done), plus the horizons m when ``horizon``."""
        i = self.rng.integers(0, len(self), n)
        out = (torch.as_tensor(self.obs[i]), torch.as_tensor(self.act[i]), torch.as_tensor(self.rew[i]),
               torch.as_tensor(self.nxt[i]), torch.as_tensor(self.done[i]))
        return out + (torch.as_tensor(self.horizon[i]),) if horizon else out


class NStep:
    """n-step returns over a vector env (Sutton & Barto 7.1; as in Rainbow and D4PG): from the last n
    one-step transitions of every fish it makes (o_t, a_t, sum_i gamma^i r_{t+i}, o_{t+m}, done, m) with
    m = n, or m < n for the last starts of an episode (ended by a terminal state, done = 1, or a time
    limit, done = 0 and the target bootstraps from the final observation). Each one-step transition
    starts exactly one n-step transition, so the buffer grows as with one-step returns, n - 1 steps late.
    Not part of a checkpoint: ``learn`` starts with a reset, so a resumed run drops the last n - 1
    starts of the episodes that were running when it stopped (their one-step transitions end there too)."""

    def __init__(self, n: int, gamma: float, num_envs: int):
        self.n, self.gamma = int(n), float(gamma)
        self.hist: list[tuple] = []  # the last (up to n) steps: (obs, act, rew, alive-since-then mask)
        self.num_envs = num_envs

    def push(self, o, a, r, o2, term, ended):
        """One vector step; returns the transitions it completes as tuples of row arrays
        (o, a, R, o', done, m, the fish's rows in the vector env), one tuple per horizon m."""
        N = self.num_envs
        self.hist.append((np.array(o), np.array(a), np.array(r, float), np.ones(N, bool)))
        del self.hist[:-self.n]
        out = []
        L = len(self.hist)
        # start j = L - 1 - k steps back: its return sums the rewards from there to now
        ret = np.zeros(N)
        for k in range(L):
            ho, ha, hr, live = self.hist[L - 1 - k]
            ret = hr + self.gamma * ret
            m = k + 1
            emit = live & ((m == self.n) | ended)
            if emit.any():
                out.append((ho[emit], ha[emit], ret[emit], o2[emit], term[emit].astype(np.float32),
                            np.full(int(emit.sum()), m, np.float32), np.flatnonzero(emit)))
        for _, _, _, live in self.hist:  # an ended episode's starts are all emitted: none of them goes on
            live &= ~ended
        return out


def _adam(params, lr: float) -> torch.optim.Adam:
    # the fused kernel: one pass over each tensor instead of a dozen small ops (0.70 -> 0.25 ms a step
    # for the stacked critics here); the same Adam, rounded differently
    return torch.optim.Adam(params, lr=lr, fused=True)


def _replay_path(path: Path, k: int, n_seeds: int) -> Path:
    return Path(f"{path}.replay.npz") if n_seeds == 1 else Path(f"{path}.replay-{k}.npz")


class TD3:
    def __init__(self, obs_dim: int, act_dim: int, cfg: TD3Config | None = None, seed: int = 0, device: str = "cpu",
                 meta: dict | None = None, seeds: list[int] | None = None):
        self.cfg = c = cfg or TD3Config()
        self.seeds = [int(seed)] if seeds is None else [int(s) for s in seeds]
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct and at least one, got {self.seeds}")
        self.obs_dim, self.act_dim, self.seed, self.device = obs_dim, act_dim, self.seeds[0], torch.device(device)
        self.meta = dict(meta or {})
        if c.deploy not in DEPLOY:
            raise ValueError(f"TD3Config.deploy must be one of {', '.join(DEPLOY)}, got {c.deploy!r}")
        self.n_critics = 2 if c.twin_critics else 1
        # every seed's nets are made as a lone run makes them: torch.manual_seed(seed), actor, q1, q2; its
        # torch generator then continues from there (target smoothing noise)
        actors, critics, self.gens = [], [], []
        for s in self.seeds:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(s)
                actors.append(mlp(obs_dim, act_dim, c.hidden, nn.Tanh()))
                critics += [mlp(obs_dim + act_dim, 1, c.hidden) for _ in range(self.n_critics)]
                g = torch.Generator()
                g.set_state(torch.get_rng_state())
                self.gens.append(g)
        self.rngs = [np.random.default_rng(s) for s in self.seeds]
        self.actor_s, self.critic_s = Stack(actors).to(self.device), Stack(critics).to(self.device)
        self.actor_ts, self.critic_ts = Stack(actors).to(self.device), Stack(critics).to(self.device)
        self.actor_opt = _adam(self.actor_s.parameters(), c.actor_lr)
        self.critic_opt = _adam(self.critic_s.parameters(), c.critic_lr)
        self.n_updates = 0
        self.buffers: list[ReplayBuffer] | None = None
        self.env_groups = list(range(len(self.seeds)))  # the env's fish group each seed acts for

    def keep(self, idx: list[int]) -> None:
        """Go on with seeds ``idx`` only (positions in ``self.seeds``); the others stop learning and acting
        (their fish in the env then idle). Every kept seed's nets, optimiser moments, generators and
        buffer are kept as they are, so it trains on exactly as it would have."""
        idx = list(idx)
        C = self.n_critics
        cidx = [k * C + c for k in idx for c in range(C)]
        for stack, members in ((self.actor_s, idx), (self.actor_ts, idx), (self.critic_s, cidx),
                               (self.critic_ts, cidx)):
            stack.keep(members)
        for opt_name, stack, members in (("actor_opt", self.actor_s, idx), ("critic_opt", self.critic_s, cidx)):
            setattr(self, opt_name, _kept_adam(getattr(self, opt_name), stack, members))
        for name in ("seeds", "gens", "rngs", "env_groups"):
            setattr(self, name, [getattr(self, name)[k] for k in idx])
        if self.buffers is not None:
            self.buffers = [self.buffers[k] for k in idx]
        self.seed = self.seeds[0]

    @property
    def n_seeds(self) -> int:
        return len(self.seeds)

    @property
    def rng(self) -> np.random.Generator:
        return self.rngs[0]

    # the nets of seed 0 as nn.Sequential views (one-seed agents: tests, the policy of an agent in memory)
    actor = property(lambda self: self.actor_s.member(0))
    actor_t = property(lambda self: self.actor_ts.member(0))
    q1 = property(lambda self: self.critic_s.member(0))
    q1_t = property(lambda self: self.critic_ts.member(0))
    q2 = property(lambda self: self.critic_s.member(1) if self.n_critics == 2 else None)
    q2_t = property(lambda self: self.critic_ts.member(1) if self.n_critics == 2 else None)

    @property
    def buffer(self) -> ReplayBuffer | None:
        """Seed 0's replay buffer (the only one of a one-seed agent)."""
        return None if self.buffers is None else self.buffers[0]

    @buffer.setter
    def buffer(self, b: ReplayBuffer) -> None:
        self.buffers = [b] + (self.buffers or [])[1:]

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def predict(self, obs: np.ndarray, noise: float = 0.0) -> np.ndarray:
        """Actions for (K x n, obs_dim) observations, seed k acting for rows k*n .. (k+1)*n - 1."""
        K = self.n_seeds
        o = torch.as_tensor(np.asarray(obs, np.float32).reshape(K, -1, self.obs_dim), device=self.device)
        a = self.actor_s(o).cpu().numpy()
        if noise > 0:
            a = np.stack([a[k] + noise * self.rngs[k].standard_normal(a[k].shape) for k in range(K)])
        return np.clip(a, -1.0, 1.0).reshape(-1, self.act_dim)

    # ---------------------------------------------------------------- learning
    def _critics(self, stack: Stack, x: torch.Tensor) -> torch.Tensor:
        """(K, C, B, 1) values of every seed's C critics for (K, B, in) inputs."""
        K, C = self.n_seeds, self.n_critics
        xm = x[:, None].expand(K, C, *x.shape[1:]).reshape(K * C, *x.shape[1:])
        return stack(xm).view(K, C, x.shape[1], 1)

    def update(self, batch) -> dict:
        """One gradient step of every seed; ``batch`` = (obs, act, rew, next obs, done), each (K, B, ...) or (B, ...)."""
        c, K, C = self.cfg, self.n_seeds, self.n_critics
        batch = tuple(t.to(self.device) for t in batch)
        if batch[0].dim() == 2:  # one seed's batch
            batch = tuple(t[None] for t in batch)
        o, a, r, o2, d = batch[:5]
        # n-step transitions bootstrap with gamma^m (m: their horizon); one-step ones with gamma
        discount = c.gamma if len(batch) == 5 else (c.gamma ** batch[5])[..., None]
        with torch.no_grad():
            a2 = self.actor_ts(o2)
            if c.policy_noise > 0:
                eps = torch.stack([torch.randn(a2.shape[1:], generator=g) for g in self.gens]).to(self.device)
                a2 = (a2 + (eps * c.policy_noise).clamp(-c.noise_clip, c.noise_clip)).clamp(-1.0, 1.0)
            q_next = self._critics(self.critic_ts, torch.cat([o2, a2], 2))
            q_next = q_next[:, 0] if C == 1 else torch.min(q_next[:, 0], q_next[:, 1])
            y = r[..., None] + discount * (1.0 - d[..., None]) * q_next  # eq. 36
        q = self._critics(self.critic_s, torch.cat([o, a], 2))
        losses = ((q - y[:, None]) ** 2).mean(dim=(2, 3))  # eq. 37, (K, C)
        self.critic_opt.zero_grad()
        losses.sum().backward()  # seeds' losses add: each seed's parameters get its own gradient only
        self.critic_opt.step()
        self.n_updates += 1
        per_seed = losses.detach().sum(1)
        out = {"critic_loss": per_seed[0].item(), "critic_losses": per_seed.tolist()}
        if self.n_updates % c.policy_delay == 0:
            x = torch.cat([o, self.actor_s(o)], 2)
            q1 = self.critic_s(x, members=slice(0, K * C, C), frozen=True)  # every seed's first critic
            actor_losses = -q1.mean(dim=(1, 2))  # eq. 38, (K,)
            self.actor_opt.zero_grad()
            actor_losses.sum().backward()
            self.actor_opt.step()
            with torch.no_grad():
                for net, tgt in ((self.actor_s, self.actor_ts), (self.critic_s, self.critic_ts)):
                    # Polyak averaging: target += tau (online - target), every tensor in one call
                    torch._foreach_lerp_(list(tgt.parameters()), list(net.parameters()), c.tau)
            out["actor_loss"] = actor_losses[0].item()
            out["actor_losses"] = actor_losses.detach().tolist()
        return out

    def sample(self, n: int):
        """A batch of n transitions from every seed's buffer, stacked (K, n, ...)."""
        parts = [b.sample(n, horizon=self.cfg.n_step > 1) for b in self.buffers]
        return tuple(torch.stack(x) for x in zip(*parts))

    def learn(self, env, total_steps: int, callback=None, env_seed: int | list[int] | None = None) -> "TD3":
        """Off-policy loop over a vector env with same-step autoreset (``infos['final_obs']``).

        With K seeds the env holds K groups of n fish (``env.num_envs == K * n``; a
        :class:`~robofish_ros.envs.RoboFishVectorEnv` made with ``groups=K``), group k acting for
        seed k and filling seed k's buffer. ``callback(agent, steps, rew, term, trunc, info)`` runs
        after every vector step; returning False stops. ``steps`` counts one seed's transitions
        (its n fish) within this call. A seed dropped by :meth:`keep` (from the callback) stops;
        its fish then idle (zero action) and their transitions are not stored.
        """
        c, K = self.cfg, self.n_seeds
        if env.num_envs % K:
            raise ValueError(f"{env.num_envs} fish do not split into {K} seeds' groups")
        n = env.num_envs // K
        if self.buffers is None:
            self.buffers = [ReplayBuffer(self.obs_dim, self.act_dim, c.buffer_size, r) for r in self.rngs]
        seeds = self.seeds if env_seed is None else env_seed
        nstep = NStep(c.n_step, c.gamma, env.num_envs) if c.n_step > 1 else None
        obs, _ = env.reset(seed=seeds[0] if K == 1 and isinstance(seeds, list) else seeds)
        steps = 0
        debt = 0.0
        while steps < total_steps and self.seeds:
            rows = [slice(g * n, (g + 1) * n) for g in self.env_groups]
            act = np.zeros((env.num_envs, self.act_dim))
            if len(self.buffers[0]) < c.learning_starts:
                for r, g in zip(self.rngs, rows):
                    act[g] = r.uniform(-1, 1, (n, self.act_dim))
            else:
                mine = obs if len(rows) * n == env.num_envs else np.concatenate([obs[g] for g in rows])
                a = self.predict(mine, c.exploration_noise)
                for j, g in enumerate(rows):
                    act[g] = a[j * n:(j + 1) * n]
            nxt, rew, term, trunc, info = env.step(act)
            real_next = nxt.copy()
            if "final_obs" in info:
                m = np.asarray(info["_final_obs"], bool)
                if m.any():  # Gymnasium's own vector envs hand an object array of observations
                    real_next[m] = np.stack(list(info["final_obs"][m]))
            done = term.astype(np.float32)  # truncation bootstraps
            if nstep is None:
                for b, g in zip(self.buffers, rows):
                    b.add(obs[g], act[g], rew[g], real_next[g], done[g])
            else:
                for o_, a_, r_, o2_, d_, m_, fish in nstep.push(obs, act, rew, real_next, term, term | trunc):
                    for b, g in zip(self.buffers, rows):
                        sel = (fish >= g.start) & (fish < g.stop)
                        if sel.any():
                            b.add(o_[sel], a_[sel], r_[sel], o2_[sel], d_[sel], m_[sel])
            obs = nxt
            steps += n
            if len(self.buffers[0]) >= max(c.learning_starts, c.batch_size):
                debt += c.updates_per_step * n
                while debt >= 1.0:
                    self.update(self.sample(c.batch_size))
                    debt -= 1.0
            if callback is not None and callback(self, steps, rew, term, trunc, info) is False:
                break
        return self

    # ------------------------------------------------------------ persistence
    def sidecar(self, k: int = 0) -> dict:
        return {"algo": "td3" if self.cfg.twin_critics else "ddpg", "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                "seed": self.seeds[k], "config": asdict(self.cfg), **self.meta}

    def seed_nets(self, k: int = 0) -> dict[str, nn.Sequential]:
        """Seed k's nets as nn.Sequential views: actor, q1 (, q2) and their targets."""
        C = self.n_critics
        nets = {"actor": self.actor_s.member(k), "q1": self.critic_s.member(k * C),
                "actor_t": self.actor_ts.member(k), "q1_t": self.critic_ts.member(k * C)}
        if C == 2:
            nets.update(q2=self.critic_s.member(k * C + 1), q2_t=self.critic_ts.member(k * C + 1))
        return nets

    def deploy_actor(self, k: int = 0) -> nn.Sequential:
        """Seed k's actor that is validated and shipped (``cfg.deploy``: the Polyak-averaged target or the online one)."""
        return (self.actor_ts if self.cfg.deploy == "target" else self.actor_s).member(k)

    def policy_state(self, k: int = 0) -> dict:
        """What seed k's policy file holds: its deployed actor (:meth:`deploy_actor`) and critics, as state
        dicts (views of the live tensors)."""
        state = {name: v.state_dict() for name, v in self.seed_nets(k).items() if not name.endswith("_t")}
        state["actor"] = self.deploy_actor(k).state_dict()
        return state

    def save(self, path: str | Path, k: int = 0, meta: dict | None = None) -> Path:
        """Seed k's policy file: :meth:`policy_state`, safetensors + sidecar (atomic, see :mod:`.io`)."""
        return io.save(path, self.policy_state(k), {**self.sidecar(k), **(meta or {})})

    def save_checkpoint(self, path: str | Path, extra: dict | None = None) -> Path:
        """Everything needed to resume: stacked nets and targets, optimisers, counters, every seed's
        generators and replay buffer."""
        path = Path(path)
        state = {name: getattr(self, name).state_dict() for name in CHECKPOINT_PARTS}
        state["torch_rngs"] = [g.get_state() for g in self.gens]
        if self.buffers is not None:
            for k, b in enumerate(self.buffers):
                b.save(_replay_path(path, k, self.n_seeds))
        side = {**self.sidecar(), "seeds": self.seeds, "n_updates": self.n_updates,
                "np_rngs": [r.bit_generator.state for r in self.rngs], "replay": self.buffers is not None,
                **(extra or {})}
        return io.save_torch(path, state, side)

    @classmethod
    def load(cls, path: str | Path, obs_dim: int | None = None, act_dim: int | None = None,
             task: str | None = None, checkpoint: bool = False) -> "TD3":
        side = io.read_sidecar(path, obs_dim, act_dim, task, algo=("td3", "ddpg"))
        agent = _agent_of(cls, side)
        try:
            (_restore_checkpoint if checkpoint else _restore_policy)(agent, io.load_state(path), side, Path(path))
        except (KeyError, RuntimeError, ValueError) as e:
            raise ValueError(f"{path}: weights do not match the sidecar's network ({type(e).__name__}: {e})") from None
        return agent


# the sidecar's keys that describe the file, not the run (everything else is kept as the agent's meta)
_SIDECAR_OWN = ("obs_dim", "act_dim", "seed", "seeds", "config", "algo", "n_updates", "np_rng", "np_rngs", "replay")


def _agent_of(cls, side: dict) -> TD3:
    """A fresh agent of the sidecar's shape, settings, seeds and meta (its weights still to be loaded)."""
    # files written before TD3Config.deploy existed validated and shipped the online actor
    saved_cfg = {"deploy": "online", **side.get("config", {})}
    cfg = TD3Config(**{k: v for k, v in saved_cfg.items() if k in TD3Config.__dataclass_fields__})
    return cls(side["obs_dim"], side["act_dim"], cfg, seed=side.get("seed", 0), seeds=side.get("seeds"),
               meta={k: v for k, v in side.items() if k not in _SIDECAR_OWN})


#: what a checkpoint holds of an agent besides its generators, counters and buffers
CHECKPOINT_PARTS = ("actor_s", "critic_s", "actor_ts", "critic_ts", "actor_opt", "critic_opt")


def _restore_checkpoint(agent: TD3, state: dict, side: dict, path: Path) -> None:
    """A checkpoint's stacked nets, targets, optimisers, generators, counters and buffers into ``agent``."""
    if "actor_s" not in state:
        raise KeyError("actor_s (a checkpoint written before K-seed agents; start the run afresh)")
    for name in CHECKPOINT_PARTS:
        getattr(agent, name).load_state_dict(state[name])
    for g, s in zip(agent.gens, state["torch_rngs"]):
        g.set_state(s)
    agent.n_updates = int(side["n_updates"])
    for r, s in zip(agent.rngs, side["np_rngs"]):
        r.bit_generator.state = s
    if side.get("replay"):
        agent.buffers = [ReplayBuffer.load(_replay_path(path, k, agent.n_seeds), agent.cfg.buffer_size, r)
                         for k, r in enumerate(agent.rngs)]


def _restore_policy(agent: TD3, state: dict, side: dict, path: Path) -> None:
    """A policy file's one seed's nets into ``agent``; the targets start equal to them."""
    for name, net in agent.seed_nets(0).items():
        src = state.get(name[:-2] if name.endswith("_t") else name)
        if src is None:
            raise KeyError(name)
        net.load_state_dict(src)


def _kept_adam(old: torch.optim.Optimizer, stack: Stack, members: list[int]) -> torch.optim.Optimizer:
    """A new Adam over ``stack``'s parameters (after Stack.keep) with ``old``'s moments of the kept ``members``."""
    new = _adam(stack.parameters(), old.param_groups[0]["lr"])
    old_states = [old.state.get(p, {}) for p in old.param_groups[0]["params"]]
    for p, st in zip(new.param_groups[0]["params"], old_states):
        if st:
            new.state[p] = {k: (v[members].clone() if torch.is_tensor(v) and v.dim() > 0 else v) for k, v in st.items()}
    return new
