"""``robofish train``: train a policy on the batched environment, with logs, evaluation and checkpoints.

Layout of ``--out DIR``::

    train.csv          one row per finished batch of episodes (return, success, steps/s, updates)
    eval.csv           one row per periodic evaluation (validation protocols, never the report's seeds)
    policy.safetensors(.json)  the policy with the best validation score so far  <- what gets shipped
    last.safetensors(.json)    the policy at the end of training
    checkpoint.pt(...)         everything --resume needs (nets, optimisers, generators, replay buffer; torch)
    tb/                        TensorBoard events, when tensorboard is installed

Periodic validation is passed in (this layer does not import evaluation):
``make_validator(task, seed, cfg)`` returns a callable that scores a control-layer policy and
names its result columns in ``fields``. ``robofish train`` (:mod:`robofish_ros.apps.train`)
passes :class:`robofish_ros.evaluation.validation.Validator`: the task's protocols (target:
``target``; obstacle: ``circle`` + ``rect``; station: ``constant`` + ``gust``) under ``eval_seed``
-- a validation draw distinct from the seeds the report uses (0 and 1), so choosing the best
checkpoint does not tune to the test set.
"""

from __future__ import annotations

import csv
import json
import math
import signal
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from ..core import config as _config
from ..envs import RoboFishVectorEnv
from . import io
from .config import ALGOS, PPOConfig, TD3Config
from .policies import from_agent

POLICY_FILE = "policy.safetensors"
LAST_FILE = "last.safetensors"


@dataclass
class TrainArgs:
    task: str = "target"
    algo: str = "td3"
    out: str = "runs/td3-target"
    episodes: int = 1000
    minutes: float | None = None
    seed: int = 0
    num_fish: int = 8
    utd: float = 0.5  # gradient updates per transition (off-policy)
    learning_starts: int = TD3Config.learning_starts  # the one default lives in TD3Config
    eval_every: int = 200  # episodes
    eval_seed: int = 100
    stop_score: float | None = None  # stop once a validation score reaches this
    early_stop: bool = True
    device: str = "cpu"
    threads: int = 1
    resume: bool = False
    force: bool = False  # start afresh in a folder that already holds a run
    progress: bool = True


def td3_config(a: TrainArgs) -> TD3Config:
    """The TD3/DDPG hyperparameters of a run: TD3Config's defaults plus the run's --learning-starts and --utd."""
    kw = dict(learning_starts=a.learning_starts, updates_per_step=a.utd)
    return TD3Config.ddpg(**kw) if a.algo == "ddpg" else TD3Config(**kw)


def make_agent(a: TrainArgs, obs_dim: int, act_dim: int, meta: dict):
    if a.algo == "ppo":
        from .ppo import PPO
        return PPO(obs_dim, act_dim, PPOConfig(), seed=a.seed, device=a.device, meta=meta)
    from .td3 import TD3
    return TD3(obs_dim, act_dim, td3_config(a), seed=a.seed, device=a.device, meta=meta)


def _agent_class(algo):
    if algo == "ppo":
        from .ppo import PPO
        return PPO
    from .td3 import TD3
    return TD3


def validate(a: TrainArgs) -> None:
    from ..core.tasks import TASKS
    if a.task not in TASKS:
        raise ValueError(f"--task must be one of {', '.join(TASKS)}, got {a.task!r}")
    if a.algo not in ALGOS:
        raise ValueError(f"--algo must be one of {', '.join(ALGOS)}, got {a.algo!r}")
    if a.num_fish < 1 or a.episodes < 1 or a.eval_every < 1:
        raise ValueError("--num-fish, --episodes and --eval-every must be >= 1")
    try:
        dev = torch.device(a.device)
    except RuntimeError as e:
        raise ValueError(f"--device {a.device!r}: {e}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"--device {a.device}: no CUDA device is available to this torch build (use --device cpu)")
    if a.utd <= 0 or not math.isfinite(a.utd):
        raise ValueError(f"--utd must be a finite number > 0, got {a.utd}")


class _CSV:
    def __init__(self, path: Path, fields: list[str], append: bool):
        new = not (append and path.is_file())
        self.f = open(path, "a" if not new else "w", newline="")
        self.w = csv.DictWriter(self.f, fieldnames=fields, extrasaction="ignore")
        if new:
            self.w.writeheader()

    def row(self, d: dict) -> None:
        self.w.writerow(d)
        self.f.flush()

    def close(self) -> None:
        self.f.close()


def train(a: TrainArgs, cfg: _config.Config | None = None, make_validator=None) -> dict:
    """Train, validating every ``a.eval_every`` episodes with ``make_validator(task, seed, cfg)`` (see the module doc)."""
    validate(a)
    if make_validator is None:
        raise TypeError("train() needs make_validator(task, seed, cfg) for its periodic validation; "
                        "robofish_ros.apps.train.train passes the evaluation layer's")
    cfg = cfg if cfg is not None else _config.default()
    torch.set_num_threads(max(1, a.threads))  # small nets: one thread is fastest (see README)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    direct = a.algo == "td3-nocpg"
    env = RoboFishVectorEnv(a.task, num_envs=a.num_fish, direct=direct, early_stop=a.early_stop, cfg=cfg)
    obs_dim, act_dim = env.single_observation_space.shape[0], env.single_action_space.shape[0]
    ckpt = out / "checkpoint.pt"
    state = {"episodes": 0, "env_steps": 0, "wall_s": 0.0, "best_score": -math.inf, "resumes": 0,
             "first_time_to": {}}
    if not a.resume and not a.force and any((out / f).is_file() for f in ("checkpoint.pt", POLICY_FILE, "policy.pt")):
        raise ValueError(f"{out} already holds a training run; continue it with --resume, or start afresh with "
                         "--force (its logs and policies are overwritten)")
    if a.resume:
        if not ckpt.is_file():
            raise FileNotFoundError(f"--resume: no checkpoint at {ckpt}")
        agent = _agent_class(a.algo).load(ckpt, obs_dim, act_dim, a.task, checkpoint=True)
        side = json.loads(Path(str(ckpt) + ".json").read_text())
        if side.get("train_algo") != a.algo:
            raise ValueError(f"--resume: {ckpt} was trained with --algo {side.get('train_algo')}, not {a.algo}")
        state.update(side["train_state"])
        state["resumes"] += 1
    else:
        meta = {"task": a.task, "direct": direct, "name": f"{a.algo}-{a.task}",
                "normalisation": {"observation_scales": dict(cfg["tasks.observation"]),
                                  "note": "fixed scales of config/tasks.yaml, applied inside the env"},
                "config_hash": cfg_hash(cfg), "command": io.command_line(), "code_version": io.code_version(),
                "train_args": {k: v for k, v in asdict(a).items() if k not in ("progress", "force")}}
        agent = make_agent(a, obs_dim, act_dim, meta)
    validator = make_validator(a.task, a.eval_seed, cfg)
    log = _CSV(out / "train.csv", ["wall_s", "env_steps", "episodes", "updates", "return_mean", "success_rate",
                                   "steps_per_s"], a.resume)
    eval_fields = ["wall_s", "env_steps", "episodes", "updates", "score", *validator.fields]
    elog = _CSV(out / "eval.csv", eval_fields, a.resume)
    tb = _tensorboard(out / "tb")
    ret = np.zeros(a.num_fish)
    recent_ret, recent_succ = [], []
    t0 = time.time() - state["wall_s"]
    n0_steps = state["env_steps"]
    last_log = [time.time(), state["env_steps"]]
    next_eval = [(state["episodes"] // a.eval_every + 1) * a.eval_every]
    bar = None
    if a.progress:
        from tqdm import tqdm
        bar = tqdm(total=a.episodes, initial=min(state["episodes"], a.episodes), unit="ep",
                   desc=f"{a.algo} {a.task}", dynamic_ncols=True)
    stop_reason = ["episodes"]

    def checkpoint():
        state["wall_s"] = time.time() - t0
        agent.save_checkpoint(ckpt, {"train_state": state, "train_algo": a.algo})

    def evaluate():
        te = time.time()
        ev = validator(from_agent(agent, "training"))
        torch.set_num_threads(max(1, a.threads))  # guard: nothing in evaluation may widen torch's pool
        state["last_eval_episodes"] = state["episodes"]
        state["wall_s"] = time.time() - t0
        row = {"wall_s": round(state["wall_s"], 2), "env_steps": state["env_steps"], "episodes": state["episodes"],
               "updates": agent.n_updates, **ev}
        elog.row(row)
        if tb is not None:
            for k, v in ev.items():
                tb.add_scalar(f"eval/{k}", v, state["env_steps"])
        for thr in (0.90, 0.95, 0.99, 1.0):
            if ev["score"] >= thr and str(thr) not in state["first_time_to"]:
                state["first_time_to"][str(thr)] = row["wall_s"]
        if (ev["score"], -ev["tiebreak"]) > (state["best_score"], -state.get("best_tiebreak", math.inf)):
            state["best_score"], state["best_tiebreak"] = ev["score"], ev["tiebreak"]
            agent.meta["validation"] = {"seed": a.eval_seed, **ev, "episodes": state["episodes"],
                                        "wall_s": row["wall_s"]}
            agent.save(out / POLICY_FILE)
        checkpoint()
        msg = (f"[eval] episodes {state['episodes']}  wall {row['wall_s']:.0f} s  score {ev['score']:.3f}  "
               f"best {state['best_score']:.3f}  ({time.time() - te:.1f} s)  "
               + "  ".join(f"{k} {v:.3f}" for k, v in ev.items() if k not in ("score", "tiebreak")))
        bar.write(msg) if bar is not None else print(msg, flush=True)
        return ev

    def callback(ag, steps, rew, term, trunc, info):
        state["env_steps"] = n0_steps + steps
        ret[:] += rew  # in place: the closure never rebinds ret
        done = term | trunc
        if done.any():
            fi = info["final_info"]
            for i in np.flatnonzero(done):
                ok = bool(fi["in_station"][i]) if a.task == "station" else bool(fi["success"][i])
                recent_succ.append(ok)
                recent_ret.append(float(ret[i]))
                ret[i] = 0.0
            del recent_succ[:-100], recent_ret[:-100]
            k = int(done.sum())
            state["episodes"] += k
            if bar is not None:
                bar.update(min(k, max(0, a.episodes - bar.n)))
            now = time.time()
            if now - last_log[0] >= 5.0:
                sps = (state["env_steps"] - last_log[1]) / (now - last_log[0])
                last_log[:] = [now, state["env_steps"]]
                row = {"wall_s": round(now - t0, 2), "env_steps": state["env_steps"], "episodes": state["episodes"],
                       "updates": ag.n_updates, "return_mean": float(np.mean(recent_ret)),
                       "success_rate": float(np.mean(recent_succ)), "steps_per_s": round(sps, 1)}
                log.row(row)
                if tb is not None:
                    for key in ("return_mean", "success_rate", "steps_per_s"):
                        tb.add_scalar(f"train/{key}", row[key], state["env_steps"])
                if bar is not None:
                    bar.set_postfix(ret=f"{row['return_mean']:.1f}", succ=f"{row['success_rate']:.2f}",
                                    sps=f"{sps:.0f}", upd=ag.n_updates)
            if state["episodes"] >= next_eval[0]:
                next_eval[0] += a.eval_every
                ev = evaluate()
                if a.stop_score is not None and ev["score"] >= a.stop_score:
                    stop_reason[0] = f"validation score {ev['score']:.3f} >= {a.stop_score}"
                    return False
            if state["episodes"] >= a.episodes:
                return False
        if a.minutes is not None and time.time() - t0 >= 60.0 * a.minutes:
            stop_reason[0] = f"time budget {a.minutes} min"
            return False
        return True

    def _term(signum, frame):  # SIGTERM (kill, CI timeouts) stops like Ctrl-C: checkpoint first
        raise KeyboardInterrupt
    prev_term = signal.signal(signal.SIGTERM, _term) if threading.current_thread() is threading.main_thread() else None
    try:
        if state["episodes"] < a.episodes:
            agent.learn(env, 10**12, callback=callback, env_seed=a.seed + 7919 * state["resumes"])
        stopped_by_user = False
    except KeyboardInterrupt:
        stopped_by_user = True
        stop_reason[0] = "interrupted (Ctrl-C / SIGTERM); checkpoint written, continue with --resume"
    finally:
        if bar is not None:
            bar.close()
        if prev_term is not None:
            signal.signal(signal.SIGTERM, prev_term)
    checkpoint()
    agent.save(out / LAST_FILE)
    if not stopped_by_user and state.get("last_eval_episodes") != state["episodes"]:
        evaluate()
    log.close()
    elog.close()
    if tb is not None:
        tb.close()
    summary = {"task": a.task, "algo": a.algo, "out": str(out), "episodes": state["episodes"],
               "env_steps": state["env_steps"], "updates": agent.n_updates, "wall_s": round(time.time() - t0, 1),
               "best_validation_score": state["best_score"], "first_time_to_score_s": state["first_time_to"],
               "stop_reason": stop_reason[0], "policy": str(out / POLICY_FILE)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def cfg_hash(cfg) -> str:
    import hashlib
    return hashlib.sha1(json.dumps(cfg.values, sort_keys=True, default=str).encode()).hexdigest()[:12]


def _tensorboard(path: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception:  # tensorboard not installed: CSV only
        return None
    return SummaryWriter(str(path))
