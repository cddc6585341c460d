"""``robofish train``: train a policy on the batched environment, with logs, evaluation and checkpoints.

Layout of ``--out DIR``::

    train.csv          one row per finished batch of episodes (return, success, steps/s, updates)
    eval.csv           one row per periodic evaluation (validation protocols, never the report's seeds)
    policy.safetensors(.json)  the policy with the best validation score so far  <- what gets shipped
    last.safetensors(.json)    the policy at the end of training
    checkpoint.pt(...)         everything --resume needs (nets, optimisers, generators, replay buffer; torch)
    tb/                        TensorBoard events, when tensorboard is installed
    summary.json               the run's result (strict JSON; ``policy`` is null until a validation saved one)
    .robofish-run.json         the manifest: this folder belongs to a training run (command, start, status)
    .robofish.lock             held (flock) while the run writes here; a second command is refused

The folder is claimed first (:mod:`robofish_ros.files.rundir`): another run's folder, an
evaluation's or one with foreign files is refused unless ``--force``, which removes only what
robofish wrote. ``--resume`` continues with the saved run's settings; a given flag that differs
(``--seed``, ``--num-fish``, ...) is refused, ``--episodes`` must exceed what was done.
SIGINT/SIGTERM stop after the current step, the checkpoint and ``last`` are written, and the
command exits 130/143.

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
import os
import pickle
import signal
import threading
import time
from collections import deque
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch

from ..files import rundir
from ..files.atomic import atomic_write, json_safe
from ..core import config as _config
from ..envs import RoboFishVectorEnv
from . import io
from .agent import agent_class
from .config import (ALGOS, DEPLOY, RANGES, RESUME_MAY_CHANGE, RUN_FIELDS, TRAIN_LR, TRAIN_N_STEP, PPOConfig,
                     TD3Config, TrainArgs)
from .policies import from_agent

POLICY_FILE = "policy.safetensors"
LAST_FILE = "last.safetensors"


#: the settings that may be None (then a default applies), so their range is checked only when given
OPTIONAL = tuple(name for name in RANGES if getattr(TrainArgs(), name) is None)


def td3_config(a: TrainArgs) -> TD3Config:
    """The TD3/DDPG hyperparameters of a run: TD3Config's defaults plus the run's --learning-starts, --utd, --lr
    and --n-step."""
    lr = TRAIN_LR if a.lr is None else a.lr
    kw = dict(learning_starts=a.learning_starts, updates_per_step=a.utd, actor_lr=lr, critic_lr=lr, deploy=a.deploy,
              n_step=TRAIN_N_STEP if a.n_step is None else a.n_step)
    return TD3Config.ddpg(**kw) if a.algo == "ddpg" else TD3Config(**kw)


def make_agent(a: TrainArgs, obs_dim: int, act_dim: int, meta: dict):
    """A fresh agent of the run's algorithm (:func:`.agent.agent_class`) with its hyperparameters."""
    cls = agent_class(a.algo)
    if a.algo == "ppo":
        return cls(obs_dim, act_dim, PPOConfig(), seed=a.seed, device=a.device, meta=meta)
    return cls(obs_dim, act_dim, td3_config(a), seed=a.seed, device=a.device, meta=meta,
               seeds=list(a.seeds) if a.seeds else None)


def check_device(device: str) -> None:
    """``cpu``, ``cuda`` or ``cuda:N`` (with a CUDA device present); anything else is refused in one line."""
    import re
    if not isinstance(device, str) or not re.fullmatch(r"cpu|cuda(:\d+)?", device):
        raise ValueError(f"--device {device!r}: choose cpu, or cuda (cuda:N for the N-th GPU)")
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ValueError(f"--device {device}: no CUDA device is available to this torch build (use --device cpu)")
        idx = int(device.split(":")[1]) if ":" in device else 0
        if idx >= torch.cuda.device_count():
            raise ValueError(f"--device {device}: this machine has {torch.cuda.device_count()} CUDA device(s) "
                             f"(cuda:0 to cuda:{torch.cuda.device_count() - 1})")


def validate(a: TrainArgs) -> None:
    from ..core.tasks import TASKS
    if a.task not in TASKS:
        raise ValueError(f"--task must be one of {', '.join(TASKS)}, got {a.task!r}")
    if a.algo not in ALGOS:
        raise ValueError(f"--algo must be one of {', '.join(ALGOS)}, got {a.algo!r}")
    for name, allowed in RANGES.items():  # the command line's ranges, declared once in learning.config
        if getattr(a, name) is not None or name not in OPTIONAL:
            allowed.check(getattr(a, name))
    if a.resume and a.force:
        raise ValueError(f"--resume and --force contradict each other: --resume continues the run in {a.out}, "
                         "--force replaces it; give one")
    if a.seeds is not None:
        if a.algo == "ppo":
            raise ValueError("--seeds trains several seeds as one batched computation for td3, ddpg, td3-nocpg and "
                             "td3-kappa; "
                             "for ppo run one seed at a time (robofish sweep runs many)")
        if len(a.seeds) < 1 or len(set(a.seeds)) != len(a.seeds) or min(a.seeds) < 0:
            raise ValueError(f"--seeds must be distinct non-negative integers, got {list(a.seeds)}")
        if a.resume and len(a.seeds) > 1:
            raise ValueError("--resume continues one-seed runs; a K-seed run (--seeds) does not resume: its "
                             "seeds' policy files and logs are in OUT/seed-S/")
    if a.algo == "td3-kappa" and a.task == "station":
        raise ValueError("--algo td3-kappa adds the frequency (kappa, eq. 28) to the target and obstacle tasks' "
                         "action; station keeping's td3 modulates it already: use --algo td3")
    if a.train_currents is not None:
        from ..core.scenarios import TRAIN_CURRENT_TASKS, TRAIN_CURRENTS
        if a.train_currents not in TRAIN_CURRENTS:
            raise ValueError(f"--train-currents must be one of {', '.join(TRAIN_CURRENTS)} (config/currents.yaml: "
                             f"train_NAME), got {a.train_currents!r}")
        if a.task not in TRAIN_CURRENT_TASKS:
            raise ValueError(f"--train-currents applies to the tasks {', '.join(TRAIN_CURRENT_TASKS)}; --task {a.task}'s "
                             "training scenarios have currents of their own")
    check_device(a.device)
    if a.deploy not in DEPLOY:
        raise ValueError(f"--deploy must be one of {', '.join(DEPLOY)}, got {a.deploy!r}")
    if a.lr is not None and a.algo == "ppo":
        raise ValueError(f"--lr sets TD3/DDPG's learning rate; PPO's is PPOConfig.lr ({PPOConfig.lr}), got --lr {a.lr}")
    if a.n_step is not None and a.algo == "ppo":
        raise ValueError(f"--n-step sets TD3/DDPG's return horizon; PPO uses GAE (PPOConfig.gae_lambda), got "
                         f"--n-step {a.n_step}")


class _CSV:
    """A CSV log, opened at its first row (a run that logs nothing leaves no file)."""

    def __init__(self, path: Path, fields: list[str], append: bool):
        self.path, self.fields, self.append = path, fields, append
        self.f = self.w = None

    def row(self, d: dict) -> None:
        if self.f is None:
            header = None
            if self.append and self.path.is_file():  # a resumed run goes on under the file's own columns (one
                with open(self.path, newline="") as f:  # saved before a column existed keeps its layout)
                    header = next(csv.reader(f), None)
            new = not header  # no file, or an empty one: a header first
            self.fields = header or self.fields
            self.f = open(self.path, "w" if new else "a", newline="")
            self.w = csv.DictWriter(self.f, fieldnames=self.fields, extrasaction="ignore")
            if new:
                self.w.writeheader()
        self.w.writerow(d)
        self.f.flush()

    def close(self) -> None:
        if self.f is not None:
            self.f.close()


def saved_run(out: Path) -> tuple[dict, dict]:
    """(checkpoint sidecar, its train_args) of the run in ``out``, or a clear error."""
    ckpt = out / "checkpoint.pt"
    side_path = Path(str(ckpt) + ".json")
    if not ckpt.is_file() or not side_path.is_file():
        raise FileNotFoundError(f"--resume: no checkpoint at {ckpt} (the run in {out} stopped before its first "
                                "checkpoint); start it afresh with --force")
    try:
        side = json.loads(side_path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"--resume: {side_path} is not readable JSON ({e})") from None
    if not isinstance(side, dict) or not isinstance(side.get("train_state"), dict):
        raise ValueError(f"--resume: {side_path} is not a training checkpoint's sidecar (no train_state)")
    saved = dict(side.get("train_args") or {})
    saved.setdefault("algo", side.get("train_algo"))
    return side, saved


def resume_args(a: TrainArgs, out: Path) -> tuple[TrainArgs, dict, list[str]]:
    """The arguments of a resumed run: the saved run's, plus what may change; refuses what conflicts.

    Returns (args, checkpoint sidecar, lines saying what is resumed).
    """
    side, saved = saved_run(out)
    given = set(asdict(a)) if a.given is None else set(a.given)
    known = {f.name for f in fields(TrainArgs)}
    conflicts = []
    for k, flag in RUN_FIELDS.items():
        if k not in saved:
            continue
        if k in given and getattr(a, k) != saved[k]:
            shown = (lambda v: "on" if v else "off") if k == "early_stop" else repr
            conflicts.append(f"{flag if k != 'early_stop' else 'early stop'} {shown(getattr(a, k))} "
                             f"(the run has {shown(saved[k])})")
    if conflicts:
        raise ValueError(f"--resume: {out} holds a run with other settings: " + "; ".join(conflicts)
                         + ". Drop these flags to continue it as it was, or start a new run in another --out")
    kw = {k: v for k, v in asdict(a).items()}
    for k, v in saved.items():
        if k in known and k not in RESUME_MAY_CHANGE + ("out", "resume", "force", "given") and k not in given:
            kw[k] = v
    for k in ("episodes", "stop_score", "stop_aims"):
        if k not in given and k in saved:
            kw[k] = saved[k]
    # a run saved before --lr and --deploy existed trained with the paper's learning rate and shipped
    # the online actor: it goes on so (its checkpoint's TD3Config says the same)
    if "deploy" not in saved and "deploy" not in given:
        kw["deploy"] = "online"
    if "lr" not in saved and "lr" not in given and kw["algo"] != "ppo":
        kw["lr"] = TD3Config.actor_lr
    # and one before --n-step existed used one-step returns
    if "n_step" not in saved and "n_step" not in given and kw["algo"] != "ppo":
        kw["n_step"] = 1
    # and one before the selection rule judged checkpoints on the first validation draw alone
    if "confirm" not in saved and "confirm" not in given:
        kw["confirm"] = False
    b = TrainArgs(**kw)
    st = side["train_state"]
    done = int(st.get("episodes", 0))
    if b.episodes <= done:
        if "episodes" in given:
            raise ValueError(f"--resume: the run in {out} has done {done} episodes, so --episodes {b.episodes} leaves "
                             f"nothing to do; pass --episodes N with N > {done} to train on")
        raise ValueError(f"--resume: the run in {out} is complete ({done} episodes done, it asked for {b.episodes}; "
                         f"stopped: {st.get('stop_reason', 'episodes')}); pass --episodes N with N > {done} to train on")
    best = st.get("best_score")
    lines = [f"resuming {out}: {b.algo} on {b.task}, seed {b.seed}, {b.num_fish} fish; {done} of {b.episodes} "
             f"episodes done ({int(st.get('env_steps', 0)):,} transitions, {int(side.get('n_updates', 0)):,} updates, "
             f"{float(st.get('wall_s', 0.0)):.0f} s), best validation score "
             f"{'none yet' if best is None or not math.isfinite(best) else f'{best:.3f}'}; "
             f"resume {int(st.get('resumes', 0)) + 1}"]
    return b, side, lines


class _Stop:
    """SIGINT / SIGTERM while training: the first asks the loop to stop after its current step (then the
    checkpoint is written); a second one stops at once. While the last files are written, signals wait."""

    def __init__(self, say):
        self.signum = None
        self.final = False
        self.say = say
        self.prev = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self.prev[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self.prev.items():
            signal.signal(s, h)
        return False

    def _handler(self, signum, frame):
        name = signal.Signals(signum).name
        if self.final:
            self.say(f"{name}: still writing the checkpoint and the summary; a moment")
        elif self.signum is None:
            self.signum = signum
            self.say(f"{name}: stopping after this step, then writing the checkpoint (send it again to stop at once)")
        else:
            raise KeyboardInterrupt

    @property
    def name(self):
        return signal.Signals(self.signum).name if self.signum is not None else None


def _max_transitions(a: TrainArgs, cfg) -> int:
    """The most transitions ``a.episodes`` episodes can give: each lasts at most episode_time / period steps."""
    steps = int(round(cfg.num("tasks.control.episode_time") / cfg.num("tasks.control.period")))
    return a.episodes * steps


def train(a: TrainArgs, cfg: _config.Config | None = None, make_validator=None) -> dict:
    """Train, validating every ``a.eval_every`` episodes with ``make_validator(task, seed, cfg)`` (see the module doc).

    The run folder is claimed first (:func:`robofish_ros.files.rundir.claim`: one run per folder,
    refused if it holds another run or foreign files unless ``force``). SIGINT/SIGTERM stop the
    loop after its current step; the checkpoint and ``last`` are written and the summary says
    ``interrupted`` (the command exits non-zero). Nothing is written when nothing was done.
    """
    validate(a)
    if make_validator is None:
        raise TypeError("train() needs make_validator(task, seed, cfg) for its periodic validation; "
                        "robofish_ros.apps.train.train passes the evaluation layer's")
    out = Path(a.out)
    lines: list[str] = []
    side = None
    if a.resume:
        rundir.inspect(out)  # a file is refused as such
        if not out.is_dir():
            raise FileNotFoundError(f"--resume: {out} does not exist; nothing to resume (start a run with --out {out})")
        a, side, lines = resume_args(a, out)
    cfg = cfg if cfg is not None else _config.default()  # a bad config stops here, before any folder is made
    if a.algo != "ppo" and _max_transitions(a, cfg) < a.learning_starts:
        lines.append(f"note: {a.episodes} episodes give at most {_max_transitions(a, cfg):,} transitions, fewer than "
                     f"--learning-starts {a.learning_starts:,}: this run will make no gradient updates")
    validator = make_validator(a.task, a.eval_seed, cfg, **_wet(a))
    aims = parse_aims(a.stop_aims, getattr(validator, "lower_keys", {}), a.task)  # refused before the folder is claimed
    with rundir.claim(out, "train", force=a.force, resume=a.resume) as rd, _Stop(lambda m: print(m, flush=True)) as stop:
        for ln in lines + rd.notes:
            print(ln, flush=True)
        summary = _Trainer(a, cfg, make_validator, out, side, stop, validator, aims).run()
        summary["start_notes"] = lines + rd.notes
        rd.status = "interrupted" if summary["interrupted"] else "finished"
    return summary


def _wet(a: TrainArgs) -> dict:
    """The validators' keywords: a run trained with currents is validated on target-current too."""
    return {"currents": True} if a.train_currents is not None else {}


class _SeedRun:
    """One seed's bookkeeping in a run: its folder, counters, logs, best policy and summary.

    A one-seed run writes into the run folder itself; a K-seed run (``--seeds``) gives each seed
    ``seed-S/`` inside it, with the same files (no checkpoint: the run's is one file for all seeds).
    """

    def __init__(self, a: TrainArgs, seed: int, out: Path, n_fish: int, resume_state: dict | None):
        self.a, self.seed, self.out = a, seed, out
        self.state = {"episodes": 0, "env_steps": 0, "wall_s": 0.0, "best_score": -math.inf, "resumes": 0,
                      "first_time_to": {}}
        if resume_state is not None:
            self.state.update(resume_state)
            if self.state["best_score"] is None:  # strict JSON keeps "no score yet" as null
                self.state["best_score"] = -math.inf
            if self.state.get("best_tiebreak", 0.0) is None:
                self.state["best_tiebreak"] = math.inf
            self.state["resumes"] += 1
        self.ret = np.zeros(n_fish)
        self.recent_ret: list[float] = []
        self.recent_succ: list[bool] = []
        self.n0_steps, self.n0_episodes = self.state["env_steps"], self.state["episodes"]
        self.next_eval = (self.state["episodes"] // a.eval_every + 1) * a.eval_every
        self.last_log = [time.time(), self.state["env_steps"]]
        self.stop_reason = "episodes"
        self.done = False  # reached its stop score or its episodes (it no longer learns)
        self.reached = False  # a validation met the stop rule (--stop-score, --stop-aims)
        self.log = self.elog = None
        self.tb = [None, False]  # TensorBoard writer, made at the first scalar

    def open_logs(self, eval_fields: list[str], lower_keys: dict | None = None) -> None:
        self.out.mkdir(exist_ok=True)
        self.log = _CSV(self.out / "train.csv", ["wall_s", "env_steps", "episodes", "updates", "return_mean",
                                                 "success_rate", "steps_per_s"], self.a.resume)
        self.elog = _CSV(self.out / "eval.csv", ["wall_s", "env_steps", "episodes", "updates", "score", *eval_fields,
                                                 "confirm_score", "selected_score"]
                         + [f"selected_{key}" for key in (lower_keys or {}).values()], self.a.resume)

    def scalar(self, key, v, step):
        if not self.tb[1]:
            self.tb[0], self.tb[1] = _tensorboard(self.out / "tb"), True
        if self.tb[0] is not None:
            self.tb[0].add_scalar(key, v, step)

    def close(self) -> None:
        for f in (self.log, self.elog):
            if f is not None:
                f.close()
        if self.tb[0] is not None:
            self.tb[0].close()


class _Checkpoint:
    """What ``--resume`` needs, written after every validation and at the end: the agent's checkpoint with
    the run's counters (one-seed runs; a K-seed run does not resume, so it writes none)."""

    def __init__(self, agent, runs: list[_SeedRun], path: Path, algo: str, t0: float):
        self.agent, self.runs, self.path, self.algo, self.t0 = agent, runs, path, algo, t0

    def __call__(self) -> None:
        for r in self.runs:
            r.state["wall_s"] = time.time() - self.t0
        if len(self.runs) == 1:
            self.agent.save_checkpoint(self.path, {"train_state": self.runs[0].state, "train_algo": self.algo})


#: the second validation draw's seed is the validation seed plus this (far from the report's seeds 0 and 1)
CONFIRM_SEED_OFFSET = 1000


class Selection:
    """The selection rule: which validation makes a checkpoint the best one (``policy.safetensors``) and
    counts towards ``--stop-score``.

    One validation draw of 100-odd episodes can pass a policy by luck (the obstacle task's score went
    0.99 -> 0.40 -> 1.00 between checkpoints). So a checkpoint is judged on its *confirmed* score: the
    lower of its score on the validation draw (``eval_seed``) and on a second, independent draw
    (``eval_seed + CONFIRM_SEED_OFFSET``); the tiebreak is the mean of the two. The second draw runs
    only when the first score is at least the best confirmed score so far -- below it, the confirmed
    score (never above the first) cannot win, so skipping it changes no choice. ``confirm`` False: the
    first draw alone (the rule before the confirming draw).
    """

    def __init__(self, second_validator=None, lower_keys: dict | None = None):
        self.second = second_validator  # None: no confirmation
        #: protocol -> the result column of its figure's lower confidence bound (the validator's ``lower_keys``)
        self.lower_keys = dict(lower_keys or {})

    def __call__(self, policy, ev: dict, best: tuple[float, float], second=None) -> dict:
        """``ev``: the first draw's result; ``best``: (score, tiebreak) of the best checkpoint so far;
        ``second``: where the second draw's result comes from instead of ``second_validator(policy)``
        (a validation already run in the background: ``second(policy)`` returns it).

        Returns ``{"score", "tiebreak", "confirm_score", "confirmed", "lower"}``: what the checkpoint is
        judged on (the confirmed score, or the first score when no second draw ran: then it cannot beat
        ``best``), the second draw's score (None when it did not run), and per protocol the lower of the
        draws' lower confidence bounds (``--stop-aims``; of the first draw alone without confirmation)."""
        if self.second is None or ev["score"] < best[0]:
            return {"score": ev["score"], "tiebreak": ev["tiebreak"], "confirm_score": None,
                    "confirmed": self.second is None, "lower": self._lower(ev)}
        ev2 = (second or self.second)(policy)
        ties = [t for t in (ev["tiebreak"], ev2["tiebreak"]) if math.isfinite(t)]
        return {"score": min(ev["score"], ev2["score"]), "tiebreak": float(np.mean(ties)) if ties else math.inf,
                "confirm_score": ev2["score"], "confirmed": True, "lower": self._lower(ev, ev2)}

    def _lower(self, *draws: dict) -> dict:
        return {p: min(d[key] for d in draws) for p, key in self.lower_keys.items()}


@dataclass
class _Snapshot:
    """A checkpoint to validate: its counters and copies of its policy (the actor validated, and the
    tensors of its policy file), so that training may go on while it is scored."""
    episodes: int
    env_steps: int
    updates: int
    k: int
    policy: object  # control-layer NetPolicy (its own float32 copies)
    state: dict  # the policy file's state dicts, cloned
    started: float  # when it was taken (time.time())
    jobs: tuple = ()  # background job numbers, one per draw


class _Validation:
    """Every ``eval_every`` episodes of a seed: score its deployed actor with the validator, judge it by
    the selection rule (:class:`Selection`), log the row (eval.csv, TensorBoard), keep the best policy as
    ``policy.safetensors`` (ties: the lower tiebreak), then write the checkpoint.

    With ``background`` (a :class:`.background.BackgroundValidator`; one-seed runs) :meth:`submit` hands a
    copy of the checkpoint to the validation process and training goes on; :meth:`ready` records the
    results that have arrived, in the order the checkpoints were taken, so the choices are those of a
    run that validates in its own process (:meth:`__call__`). Both draws of the selection rule are
    asked for at once; the second is used only where the rule runs it. A row's ``wall_s`` is when its
    score was known (what a stop waits for), its counters are the checkpoint's."""

    def __init__(self, trainer: "_Trainer", validator, selection: Selection, background=None):
        """``background``: makes the :class:`.background.BackgroundValidator` (at the first :meth:`submit`);
        None: every validation runs in this process."""
        self.t, self.validator, self.selection = trainer, validator, selection
        self.make_background, self.background = background, None
        self.pending: deque[tuple[_SeedRun, _Snapshot]] = deque()
        #: where this run's validations ran (the summary says it)
        self.where = "in the training process"

    @property
    def in_background(self) -> bool:
        return self.make_background is not None

    def due(self, r: _SeedRun) -> bool:
        """Whether seed r has reached its next validation (and schedules the one after)."""
        if r.state["episodes"] >= r.next_eval and self.t.stop.signum is None:
            r.next_eval += self.t.a.eval_every
            return True
        return False

    def _snapshot(self, r: _SeedRun) -> _Snapshot:
        agent, k = self.t.agent, self.t.position(r)
        state = {net: {n: v.detach().clone() for n, v in sd.items()} if isinstance(sd, dict) else sd.detach().clone()
                 for net, sd in agent.policy_state(k).items()}
        return _Snapshot(r.state["episodes"], r.state["env_steps"], agent.n_updates, k,
                         from_agent(agent, "training", k), state, time.time())

    def __call__(self, r: _SeedRun) -> dict:
        """Validate seed r's checkpoint now, in this process; returns it as judged."""
        snap = self._snapshot(r)
        return self._record(r, snap, self.validator(snap.policy))

    def submit(self, r: _SeedRun) -> None:
        """Queue seed r's checkpoint for the validation process (or validate it now without one)."""
        from .background import BackgroundFailed
        snap = self._snapshot(r)
        try:
            if self.background is None:
                self.background = self.make_background()
                self.where = "in a second process"
            snap.jobs = tuple(self.background.submit(snap.policy, draw)
                              for draw in range(2 if self.selection.second is not None else 1))
        except Exception as e:  # no second process (cannot start one, or it is gone): validate here
            self._without_background(e if isinstance(e, BackgroundFailed) else
                                     BackgroundFailed(f"no validation process: {type(e).__name__}: {e}"))
        self.pending.append((r, snap))

    def ready(self, wait: bool = False) -> None:
        """Record the queued checkpoints whose results have arrived (``wait``: all of them), in the order
        they were taken, each handed to the trainer's ``judged`` as it is recorded (a checkpoint that
        stops its run drops those queued after it, as a run validating in its own process never takes them)."""
        from .background import BackgroundFailed
        while self.pending:
            r, snap = self.pending[0]
            bg = self.background
            if bg is not None and not wait and not all(bg.ready(j) for j in snap.jobs):
                return
            try:
                if bg is None:  # no validation process (any more): validate here
                    judged = self._record(r, snap, self.validator(snap.policy))
                else:
                    ev = bg.result(snap.jobs[0])
                    second = (lambda _policy, job=snap.jobs[1]: bg.result(job)) if len(snap.jobs) > 1 else None
                    judged = self._record(r, snap, ev, second)
            except BackgroundFailed as e:
                self._without_background(e)
                continue
            self.pending.popleft()
            self.t.judged(r, judged)

    def drop(self) -> int:
        """Forget the queued checkpoints (a stopped run needs none of them); returns how many."""
        n = len(self.pending)
        self.pending.clear()
        return n

    def _without_background(self, e: Exception) -> None:
        self.t.say(f"background validation stopped ({e}); validating in the training process from now on")
        why = str(e).splitlines()[0]
        self.where = (f"in the training process ({why})" if self.where == "in the training process" else
                      f"in a second process, then in the training process ({why})")
        self.close(wait=False)
        self.make_background = None

    def close(self, wait: bool = True) -> None:
        """Stop the validation process, if one runs."""
        if self.background is not None:
            self.background.close(wait=wait)
            self.background = None

    def _record(self, r: _SeedRun, snap: _Snapshot, ev: dict, second=None) -> dict:
        """Judge a scored checkpoint, log it, keep it if it is the best so far, write the checkpoint."""
        t, a, agent, k = self.t, self.t.a, self.t.agent, snap.k
        st = r.state
        judged = self.selection(snap.policy, ev, (st["best_score"], st.get("best_tiebreak", math.inf)), second)
        torch.set_num_threads(max(1, a.threads))  # guard: nothing in evaluation may widen torch's pool
        st["last_eval_episodes"] = snap.episodes
        st["wall_s"] = time.time() - t.t0
        row = {"wall_s": round(st["wall_s"], 2), "env_steps": snap.env_steps, "episodes": snap.episodes,
               "updates": snap.updates, **ev, "confirm_score": judged["confirm_score"],
               "selected_score": judged["score"] if judged["confirmed"] else None,
               # what --stop-aims judged: per protocol the lower of the two draws' bounds
               **{f"selected_{key}": judged["lower"][p] if judged["confirmed"] else None
                  for p, key in self.selection.lower_keys.items()}}
        r.elog.row(row)
        for key, v in ev.items():
            r.scalar(f"eval/{key}", v, snap.env_steps)
        if judged["confirm_score"] is not None:
            r.scalar("eval/confirm_score", judged["confirm_score"], snap.env_steps)
        thresholds = (0.90, 0.95, 0.99, 1.0) + ((a.stop_score,) if a.stop_score is not None else ())
        for thr in thresholds:
            if judged["confirmed"] and judged["score"] >= thr and str(thr) not in st["first_time_to"]:
                st["first_time_to"][str(thr)] = row["wall_s"]
        judged["kept"] = (judged["score"], -judged["tiebreak"]) > (st["best_score"], -st.get("best_tiebreak", math.inf))
        if t.stop_rule.key and t.stop_rule.reason(judged) is not None:  # the whole rule (a score bar, aims, or both)
            st.setdefault("first_time_to_stop", {}).setdefault(t.stop_rule.key, row["wall_s"])
        if judged["kept"]:
            st["best_score"], st["best_tiebreak"] = judged["score"], judged["tiebreak"]
            validation = {"seed": a.eval_seed, **ev, "episodes": snap.episodes, "wall_s": row["wall_s"]}
            if judged["confirm_score"] is not None:
                validation.update(confirm_seed=a.eval_seed + CONFIRM_SEED_OFFSET, confirm_score=judged["confirm_score"],
                                  selected_score=judged["score"])
                if judged["lower"]:
                    validation["selected_lower"] = judged["lower"]
            if t.K == 1:  # a one-seed agent's last file and checkpoint carry it too
                agent.meta["validation"] = validation
            io.save(r.out / POLICY_FILE, snap.state, {**agent.sidecar(k), "validation": validation})
        t.checkpoint()
        confirm = "" if judged["confirm_score"] is None else f"  confirm {judged['confirm_score']:.3f}"
        t.say(f"[eval]{f' seed {r.seed}' if t.K > 1 else ''} episodes {snap.episodes}  wall {row['wall_s']:.0f} s  "
              f"score {ev['score']:.3f}{confirm}  best {st['best_score']:.3f}  ({time.time() - snap.started:.1f} s)  "
              + "  ".join(f"{key} {v:.3f}" for key, v in ev.items() if key not in ("score", "tiebreak")))
        return judged


def parse_aims(text: str | None, lower_keys: dict, task: str = "") -> dict[str, float]:
    """``--stop-aims PROTOCOL=AIM[,PROTOCOL=AIM...]`` -> {protocol: aim}; ``lower_keys``: the validator's
    (the protocols whose lower confidence bound it states). None -> {}."""
    if text is None:
        return {}
    if not lower_keys:
        raise ValueError(f"--stop-aims {text!r}: the {task + ' task' if task else 'run'}'s validation states no lower confidence bound "
                         "to judge an aim on (the station task's does: its stay ratios')")
    want = f"PROTOCOL=AIM[,PROTOCOL=AIM...] with PROTOCOL one of {', '.join(lower_keys)} and AIM in [0, 1]"
    aims: dict[str, float] = {}
    for part in text.split(","):
        name, sep, value = part.strip().partition("=")
        try:
            aim = float(value)
        except ValueError:
            aim = math.nan
        if not sep or name not in lower_keys or name in aims or not 0.0 <= aim <= 1.0:
            raise ValueError(f"--stop-aims {text!r}: {part.strip()!r} is not an aim; want {want}, each protocol once")
        aims[name] = aim
    return aims


class _StopRule:
    """A seed stops learning once a judged validation reaches ``--stop-score`` and meets every aim of
    ``--stop-aims`` (each protocol's lower confidence bound at least its aim, on both draws, or on the one
    with ``--no-confirm``); an unconfirmed validation never stops a seed, and neither flag given never does.
    With aims, only a checkpoint that is kept (``judged["kept"]``: it became ``policy.safetensors``) stops
    the seed, so the policy a run stops with is the one that met them (an earlier best that did not meet
    them is not what it ends with)."""

    def __init__(self, score: float | None, aims: dict[str, float] | None = None):
        self.score, self.aims = score, dict(aims or {})
        #: the rule in words, the key of the summary's ``first_time_to_stop_s`` (a resumed run with other aims
        #: times its own)
        self.key = ", ".join(([f"score {score:g}"] if score is not None else [])
                             + [f"{p} {aim:g}" for p, aim in self.aims.items()])

    def reason(self, judged: dict) -> str | None:
        """``judged``: a validation as the selection rule judged it (:class:`Selection`), with ``kept``."""
        if not judged["confirmed"] or (self.score is None and not self.aims):
            return None
        if self.score is not None and judged["score"] < self.score:
            return None
        if self.aims and (not judged.get("kept", True) or any(judged["lower"][p] < aim for p, aim in self.aims.items())):
            return None
        confirmed = judged["confirm_score"] is not None
        parts = []
        if self.score is not None:
            parts.append(f"{'confirmed validation score' if confirmed else 'validation score'} "
                         f"{judged['score']:.3f} >= {self.score}")
        if self.aims:
            parts.append(("lower 95 % bounds on both draws " if confirmed else "lower 95 % bounds ")
                         + ", ".join(f"{p} {judged['lower'][p]:.3f} >= {aim}" for p, aim in self.aims.items()))
        return "; ".join(parts)


class _Trainer:
    """One training run, read top to bottom: :meth:`run` lets the agent learn with :meth:`on_step` as its
    callback, then writes the last files and the summary. Per seed, :meth:`on_step` counts finished
    episodes (train.csv every 5 s), validates when due (:class:`_Validation`, then :class:`_StopRule`)
    and stops the seed at its episodes; the run stops when every seed is done, on a signal, or at
    ``--minutes``."""

    def __init__(self, a: TrainArgs, cfg, make_validator, out: Path, side: dict | None, stop: _Stop, validator,
                 aims: dict[str, float]):
        """``validator``: the first draw's (``make_validator(task, eval_seed, cfg)``); ``aims``: ``--stop-aims`` read
        against it (:func:`parse_aims`)."""
        torch.set_num_threads(max(1, a.threads))  # small nets: one thread is fastest (see README)
        self.a, self.out, self.stop = a, out, stop
        self.seeds = list(a.seeds) if a.seeds else [a.seed]
        self.K = K = len(self.seeds)
        self.env = RoboFishVectorEnv(a.task, num_envs=a.num_fish * K, direct=a.algo == "td3-nocpg",
                                     early_stop=a.early_stop, cfg=cfg, groups=K, train_currents=a.train_currents,
                                     frequency=a.algo == "td3-kappa")
        self.ckpt = out / "checkpoint.pt"
        self.agent = self._agent(cfg, side)
        self.runs = [_SeedRun(a, s, out if K == 1 else out / f"seed-{s}", a.num_fish,
                              side["train_state"] if a.resume else None) for s in self.seeds]
        wet = _wet(a)
        second = make_validator(a.task, a.eval_seed + CONFIRM_SEED_OFFSET, cfg, **wet) if a.confirm else None
        lower_keys = getattr(validator, "lower_keys", {})
        self.validation = _Validation(self, validator, Selection(second, lower_keys),
                                      background=self._background(make_validator, cfg, wet))
        self.stop_rule = _StopRule(a.stop_score, aims)
        for r in self.runs:
            r.open_logs(validator.fields, lower_keys)
        self.t_session = time.time()
        self.t0 = self.t_session - self.runs[0].state["wall_s"]
        self.checkpoint = _Checkpoint(self.agent, self.runs, self.ckpt, a.algo, self.t0)
        self.n0_updates = self.agent.n_updates
        self.bar = None
        if a.progress:
            from tqdm import tqdm
            total = a.episodes * K
            self.bar = tqdm(total=total, initial=min(sum(r.state["episodes"] for r in self.runs), total), unit="ep",
                            desc=f"{a.algo} {a.task}" + (f" x{K} seeds" if K > 1 else ""), dynamic_ncols=True)
        stop.say = self.say
        self.run_stop = "episodes"
        self.active = list(self.runs)  # the seeds still learning, in the agent's order

    def _background(self, make_validator, cfg, wet: dict):
        """What makes the validation process, or None where validation stays in this process: asked not
        to, a K-seed run (its batched updates use every core), one core, or a validator the child cannot
        be handed (made in a function, as tests make theirs)."""
        import multiprocessing
        a = self.a
        if not a.background_validation or self.K > 1 or (os.cpu_count() or 1) < 2:
            return None
        if multiprocessing.current_process().daemon:  # a pool's worker may not start a process of its own
            return None
        try:
            pickle.dumps((make_validator, cfg))
        except (pickle.PicklingError, AttributeError, TypeError):
            return None
        from .background import BackgroundValidator
        seeds = [a.eval_seed] + ([a.eval_seed + CONFIRM_SEED_OFFSET] if a.confirm else [])
        return lambda: BackgroundValidator(make_validator, a.task, seeds, cfg, wet)

    def _agent(self, cfg, side: dict | None):
        a, env = self.a, self.env
        obs_dim, act_dim = env.single_observation_space.shape[0], env.single_action_space.shape[0]
        train_args = {k: v for k, v in asdict(a).items() if k not in ("progress", "force", "given")}
        if a.resume:
            agent = agent_class(a.algo).load(self.ckpt, obs_dim, act_dim, a.task, checkpoint=True)
            if side.get("train_algo") != a.algo:
                raise ValueError(f"--resume: {self.ckpt} was trained with --algo {side.get('train_algo')}, not {a.algo}")
            agent.meta["train_args"] = train_args
            return agent
        meta = {"task": a.task, "direct": a.algo == "td3-nocpg", "name": f"{a.algo}-{a.task}",
                **({"frequency": True} if a.algo == "td3-kappa" else {}),
                "normalisation": {"observation_scales": dict(cfg["tasks.observation"]),
                                  "note": "fixed scales of config/tasks.yaml, applied inside the env"},
                "config_hash": cfg_hash(cfg), "command": io.command_line(), "code_version": io.code_version(),
                "train_args": train_args}
        return make_agent(a, obs_dim, act_dim, meta)

    def say(self, message: str) -> None:
        if self.bar is not None:
            self.bar.write(message)
        else:
            print(message, flush=True)

    def position(self, r: _SeedRun) -> int:
        """Seed r's position in the agent (seeds that stopped are gone from it)."""
        return self.agent.seeds.index(r.seed) if self.K > 1 else 0

    # ------------------------------------------------------------------ the loop
    def run(self) -> dict:
        try:
            if self.stop.signum is None:
                resumes = self.runs[0].state["resumes"]
                env_seed = [s + 7919 * resumes for s in self.seeds]
                self.agent.learn(self.env, 10**12, callback=self.on_step,
                                 env_seed=env_seed[0] if self.K == 1 else env_seed)
        except KeyboardInterrupt:  # a second signal: stop at once
            pass
        finally:
            if self.bar is not None:
                self.bar.close()
        self.stop.final = True
        return self._finish()

    def on_step(self, agent, steps, rew, term, trunc, info) -> bool:
        """The agent's callback after every vector step; False stops learning."""
        done = term | trunc
        self.validation.ready()  # background results, as they arrive
        for r in list(self.active):
            if r.done:
                continue
            g = slice(self.seeds.index(r.seed) * self.a.num_fish, (self.seeds.index(r.seed) + 1) * self.a.num_fish)
            r.state["env_steps"] = r.n0_steps + steps
            r.ret[:] += rew[g]
            if not done[g].any():
                continue
            self._count_episodes(r, done[g], info, g)
            if self.validation.due(r):
                if self.validation.in_background:
                    self.validation.submit(r)
                elif self.judged(r, self.validation(r)):
                    continue
            if r.state["episodes"] >= self.a.episodes:
                self._finish_seed(r, "episodes")
        return self._keep_going()

    def judged(self, r: _SeedRun, judged: dict) -> bool:
        """A recorded validation of seed r: stop the seed if it met the stop rule (:class:`_StopRule`; True then); the
        checkpoints queued after it are not needed then (one-seed runs: they are all its)."""
        reason = self.stop_rule.reason(judged)
        if reason is None or r.reached:
            return False
        r.reached = True
        if self.K == 1:
            self.validation.drop()
        self._finish_seed(r, reason)
        return True

    def _count_episodes(self, r: _SeedRun, ended: np.ndarray, info: dict, g: slice) -> None:
        """Seed r's finished episodes: success and return of the last 100, the progress bar, train.csv every 5 s."""
        st = r.state
        key = "in_station" if self.a.task == "station" else "success"
        for i in np.flatnonzero(ended):
            r.recent_succ.append(bool(info["final_info"][key][g][i]))
            r.recent_ret.append(float(r.ret[i]))
            r.ret[i] = 0.0
        del r.recent_succ[:-100], r.recent_ret[:-100]
        nd = int(ended.sum())
        st["episodes"] += nd
        bar = self.bar
        if bar is not None:
            bar.update(min(nd, max(0, bar.total - bar.n)))
        now = time.time()
        if now - r.last_log[0] < 5.0:
            return
        sps = (st["env_steps"] - r.last_log[1]) / (now - r.last_log[0])
        r.last_log[:] = [now, st["env_steps"]]
        row = {"wall_s": round(now - self.t0, 2), "env_steps": st["env_steps"], "episodes": st["episodes"],
               "updates": self.agent.n_updates, "return_mean": float(np.mean(r.recent_ret)),
               "success_rate": float(np.mean(r.recent_succ)), "steps_per_s": round(sps, 1)}
        r.log.row(row)
        for name in ("return_mean", "success_rate", "steps_per_s"):
            r.scalar(f"train/{name}", row[name], st["env_steps"])
        if bar is not None and r is self.active[0]:
            bar.set_postfix(ret=f"{row['return_mean']:.1f}", succ=f"{row['success_rate']:.2f}", sps=f"{sps:.0f}",
                            upd=self.agent.n_updates)

    def _finish_seed(self, r: _SeedRun, reason: str) -> None:
        """Seed r stops learning: its last policy now; the others go on without it."""
        r.done, r.stop_reason = True, reason
        if self.K > 1:
            if r.state.get("last_eval_episodes") != r.state["episodes"]:
                self.validation(r)
            self.agent.save(r.out / LAST_FILE, k=self.position(r))
            self.active.remove(r)
            if self.active:
                self.agent.keep([self.position(x) for x in self.active])
                self.say(f"seed {r.seed}: {reason}; {len(self.active)} seed(s) go on")

    def _keep_going(self) -> bool:
        if not self.active or (self.K == 1 and self.runs[0].done):
            self.run_stop = self.runs[0].stop_reason if self.K == 1 else "every seed done"
            return False
        if self.stop.signum is not None:
            return False
        a = self.a
        if a.minutes is not None and time.time() - self.t_session >= 60.0 * a.minutes:
            self.run_stop = f"time budget {a.minutes:g} min"
            return False
        return True

    # ------------------------------------------------------------------ the end
    def _finish(self) -> dict:
        """The checkpoint, the last policies, a last validation, and the summaries (only what was done is written)."""
        a, agent, runs, K, out = self.a, self.agent, self.runs, self.K, self.out
        interrupted = self.stop.name
        if interrupted:
            self.run_stop = f"interrupted ({interrupted})"
            dropped = self.validation.drop()
            if dropped:
                self.say(f"{interrupted}: {dropped} checkpoint(s) queued for validation dropped")
        else:  # the checkpoints already taken are scored, as a run validating in its own process scores them
            self.validation.ready(wait=True)
        self.validation.close(wait=not interrupted)
        for r in runs:
            if not r.done:
                r.stop_reason = self.run_stop
            r.state["stop_reason"] = r.stop_reason
        did = any(r.state["env_steps"] > r.n0_steps for r in runs)
        if did:
            self.checkpoint()
            if K == 1:
                agent.save(out / LAST_FILE)
            for r in self.active:
                if K > 1:
                    agent.save(r.out / LAST_FILE, k=self.position(r))
                if not interrupted and not r.reached and r.state.get("last_eval_episodes") != r.state["episodes"]:
                    self.validation(r)
        for r in runs:
            r.close()
        ckpt = self.ckpt if K == 1 else None
        summaries = [_seed_summary(a, r, agent, self.n0_updates, self.t0, interrupted, ckpt) for r in runs]
        for sm in summaries:
            sm["validation"] = self.validation.where
        if K == 1:
            summary = summaries[0]
        else:
            summary = _seeds_summary(a, self.seeds, summaries, agent, self.n0_updates, self.t0, interrupted,
                                     self.run_stop, out)
        if did:
            for r, sm in zip(runs, summaries):
                if K > 1 and r.state["env_steps"] > r.n0_steps:
                    data = json.dumps(json_safe(sm), indent=2, allow_nan=False).encode()
                    atomic_write(r.out / "summary.json", lambda f, data=data: f.write(data))
            data = json.dumps(json_safe(summary), indent=2, allow_nan=False).encode()
            atomic_write(out / "summary.json", lambda f: f.write(data))
        return summary


def _seed_summary(a: TrainArgs, r: _SeedRun, agent, n0_updates: int, t0: float, interrupted, ckpt: Path | None) -> dict:
    st = r.state
    did = st["env_steps"] > r.n0_steps
    policy, last = r.out / POLICY_FILE, r.out / LAST_FILE
    notes = []
    if interrupted:
        notes.append(f"interrupted by {interrupted}: " + (
            (f"checkpoint written after {st['episodes']} episodes; continue with --resume" if ckpt else
             f"{LAST_FILE} written after {st['episodes']} episodes (a K-seed run does not resume)") if did else
            "before the first step; nothing was written"))
    if did and agent.n_updates == 0:
        why = (f"all {st['env_steps']:,} transitions came before --learning-starts {a.learning_starts:,} (random "
               "actions)" if a.algo != "ppo" else f"{st['env_steps']:,} transitions are fewer than one PPO rollout")
        notes.append(f"no gradient updates: {why}; the policy is the untrained initial network")
    if did and not policy.is_file():
        notes.append(f"no validation ran yet (the first comes after {a.eval_every} episodes), so there is no "
                     f"{POLICY_FILE}; {LAST_FILE} holds the latest weights")
    return {"task": a.task, "algo": a.algo, "out": str(r.out), "seed": r.seed, "episodes": st["episodes"],
            "episodes_this_run": st["episodes"] - r.n0_episodes, "env_steps": st["env_steps"],
            "updates": agent.n_updates, "updates_this_run": agent.n_updates - n0_updates,
            "wall_s": round(time.time() - t0, 1), "best_validation_score": st["best_score"],
            "first_time_to_score_s": st["first_time_to"], "first_time_to_stop_s": st.get("first_time_to_stop", {}),
            "stop_reason": r.stop_reason, "interrupted": interrupted,
            "policy": str(policy) if policy.is_file() else None, "last": str(last) if last.is_file() else None,
            "checkpoint": str(ckpt) if ckpt is not None and ckpt.is_file() else None, "notes": notes}


def _seeds_summary(a, seeds, summaries, agent, n0_updates, t0, interrupted, reason, out: Path) -> dict:
    """A K-seed run's summary: every seed's, and the run's totals."""
    return {"task": a.task, "algo": a.algo, "out": str(out), "seeds": seeds,
            "episodes": sum(s["episodes"] for s in summaries), "env_steps": sum(s["env_steps"] for s in summaries),
            "updates": agent.n_updates, "updates_this_run": agent.n_updates - n0_updates,
            "wall_s": round(time.time() - t0, 1),
            "best_validation_score": min((s["best_validation_score"] for s in summaries), default=None),
            "first_time_to_score_s": {}, "stop_reason": reason, "interrupted": interrupted,
            "policy": None, "last": None, "checkpoint": None,
            "notes": [f"{len(seeds)} seeds trained as one batched computation; each seed's files are in "
                      f"{out}/seed-S/ (best_validation_score is the worst seed's)"],
            "per_seed": summaries}


def cfg_hash(cfg) -> str:
    import hashlib
    return hashlib.sha1(json.dumps(cfg.values, sort_keys=True, default=str).encode()).hexdigest()[:12]


def _tensorboard(path: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception:  # tensorboard not installed: CSV only
        return None
    return SummaryWriter(str(path))
