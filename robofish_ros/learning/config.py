"""Hyperparameters of the agents, and the training algorithms -- plain dataclasses, importable without torch
(the command line and the Stable-Baselines3 reference read them from here)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields

#: td3-kappa: TD3 with the CPG, whose target/obstacle policy also sets the frequency kappa (eq. 28; the
#: paper fixes kappa = 1 there): beyond the paper, to ask whether the CPG's speed deficit is the fixed frequency
ALGOS = ("td3", "ddpg", "ppo", "td3-nocpg", "td3-kappa")
# ``robofish train``'s defaults for what the paper leaves open, and its learning rate and return horizon
# (ours, not the paper's 3e-4 and one-step TD targets, which stay TD3Config's defaults and the
# Stable-Baselines3 reference's). Measured with ``robofish bench train --seeds 0-4`` (README, "Training
# speed"): 32 fish at 1 gradient update per 8 transitions reach 95 % on the target benchmark in about as
# many updates as 8 fish at 1 per 2, with 4x the data, so in less wall time; lr 1e-3 then cut the
# updates needed by about a fifth; 3-step returns (on the recalibrated model) cut them by more than half
# again (median 12.1 k -> 3.4 k updates over seeds 0-4; 1/4 updates per transition or 5-step returns did
# worse, 1/16 no better).
TRAIN_NUM_FISH = 32  # fish per seed
TRAIN_UTD = 0.125  # gradient updates per transition
TRAIN_LR = 1e-3  # TD3/DDPG actor and critic learning rate
MAX_N_STEP = 64  # --n-step's upper bound (a return over 6.4 s of 0.1 s control steps)
TRAIN_N_STEP = 3  # TD3/DDPG n-step returns (TD3Config.n_step; the paper's TD3 is one-step)
#: torch threads: two (a TD3 update of one seed: 6.1 ms on one thread, 4.8 ms on two, `bench train --profile` here);
#: more do not help 128-unit nets. OMP_NUM_THREADS, where set, caps it (the usual knob: two jobs side by
#: side on two cores, as the test suite's two workers, each get one -- torch's spinning threads slow
#: down many-fold when oversubscribed)
def _omp_threads() -> int:
    """OMP_NUM_THREADS as a whole number >= 1, or 2 where it is unset or not one (OpenMP's own business)."""
    text = os.environ.get("OMP_NUM_THREADS", "").strip()
    return int(text) if text.isdigit() and int(text) >= 1 else 2


TRAIN_THREADS = min(2, os.cpu_count() or 1, _omp_threads())
DEPLOY = ("target", "online")
#: the largest seed any command takes (numpy, torch and the environments all accept it)
MAX_SEED = 2**31 - 1
MAX_EPISODES = 10_000_000


def _g(x) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


@dataclass(frozen=True)
class Range:
    """The allowed values of one setting, declared once: the command line parses its flag with
    :meth:`parse` (an argparse ``type``) and :meth:`check` checks a value given in code
    (``TrainArgs`` in :func:`robofish_ros.learning.train.validate`), so both refuse the same values with
    the same message: the flag, the range and what was given."""

    flag: str
    cast: type  # int (a whole number) or float
    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False  # (lo, hi] instead of [lo, hi]
    unit: str = ""

    def allowed(self) -> str:
        lo_s = "-inf" if self.lo is None else _g(self.lo)
        hi_s = "inf" if self.hi is None else _g(self.hi)
        return (f"{'(' if self.open_lo else '['}{lo_s}, {hi_s}{']' if self.hi is not None else ')'}"
                + (f" {self.unit}" if self.unit else ""))

    def _kind(self) -> str:
        return "a whole number" if self.cast is int else "a number"

    def _in_range(self, v, shown) -> None:
        if self.cast is float and not math.isfinite(v):
            raise ValueError(f"{self.flag} must be finite, {self._kind()} in {self.allowed()}; got {shown!r}")
        lo, hi = self.lo, self.hi
        if (lo is not None and (v < lo or (self.open_lo and v == lo))) or (hi is not None and v > hi):
            raise ValueError(f"{self.flag} must be in {self.allowed()}, got {shown!r}")

    def parse(self, text: str):
        """The value of the flag's text, or a ValueError naming the flag, the range and the text."""
        try:
            v = self.cast(text)
        except ValueError:
            raise ValueError(f"{self.flag} must be {self._kind()} in {self.allowed()}, got {text!r}") from None
        self._in_range(v, text)
        return v

    def check(self, value):
        """``value`` itself if it is allowed, else the ValueError :meth:`parse` raises for its text."""
        whole = isinstance(value, int) and not isinstance(value, bool)
        if not (whole or (self.cast is float and isinstance(value, float))):
            raise ValueError(f"{self.flag} must be {self._kind()} in {self.allowed()}, got {value!r}")
        self._in_range(value, value)
        return value




@dataclass
class TD3Config:
    hidden: int = 128  # paper 3: two hidden layers of 128 ReLU units
    batch_size: int = 256
    gamma: float = 0.99
    tau: float = 5e-3
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    exploration_noise: float = 0.1  # Gaussian, in action units ([-1, 1])
    policy_noise: float = 0.2  # target-policy smoothing
    noise_clip: float = 0.5
    policy_delay: int = 2  # delayed actor updates
    twin_critics: bool = True
    buffer_size: int = 1_000_000
    learning_starts: int = 4_000  # transitions of uniform-random actions first (the one default: train, bench)
    #: n-step returns (1: TD3's one-step target, the paper's); n > 1 sums n discounted rewards before
    #: bootstrapping with gamma^n (td3.NStep)
    n_step: int = 1
    updates_per_step: float = 1.0  # gradient updates per environment step (all fish together count n)
    #: the actor that is validated and shipped: "target", the Polyak average of the online actor
    #: (tau above; the paper leaves this open) -- its validation score swings less between
    #: evaluations, so a run reaches a score sooner and keeps what it reached -- or "online", the
    #: actor the last gradient step left. Exploration always uses the online actor.
    deploy: str = "target"

    @classmethod
    def ddpg(cls, **kw) -> "TD3Config":
        """TD3 minus its three changes: one critic, no target smoothing, actor updated every step."""
        return cls(twin_critics=False, policy_noise=0.0, noise_clip=0.0, policy_delay=1, **kw)


@dataclass
class PPOConfig:
    hidden: int = 128
    lr: float = 3e-4
    n_steps: int = 256  # rollout length per fish
    gamma: float = 0.99
    gae_lambda: float = 0.95
    epochs: int = 10
    minibatch_size: int = 256
    clip: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    init_log_std: float = -0.5  # exploration std ~0.6 in action units at the start
    norm_adv: bool = True


#: how the command line reads a setting (:func:`setting`'s ``kind``)
SETTING_KINDS = ("value", "switch", "flag", "seed_list", "out_dir", "threads")


def setting(default, flag: str | None = None, *, kind: str = "value", allowed: Range | None = None,
            choices: tuple | None = None, help: str | None = None, run: bool = False, may_change: bool = False,
            **argparse_extra):
    """One field of :class:`TrainArgs` with what the command line and ``--resume`` need of it, declared once:
    its ``flag``; ``kind``: ``value`` (parsed by ``allowed``'s range, or one of ``choices``, or kept as
    text), ``switch`` (a flag that turns the field off: ``--no-early-stop``), ``flag`` (a flag that turns it
    on), ``seed_list``, ``out_dir`` or ``threads``; the flag's ``help``; ``run``: the field defines a run
    (``--resume`` compares it); ``may_change``: a resumed run may change it. ``argparse_extra`` goes to
    ``add_argument`` as it is (``metavar``, ``required``)."""
    if kind not in SETTING_KINDS:  # a misspelt kind would be read as a plain value without a word
        raise ValueError(f"setting {flag}: kind must be one of {', '.join(SETTING_KINDS)}, got {kind!r}")
    return field(default=default, metadata={"flag": flag, "kind": kind, "range": allowed, "choices": choices,
                                            "help": help, "run": run, "may_change": may_change,
                                            "argparse": argparse_extra})


def _train_currents() -> tuple[str, ...]:
    from ..core.scenarios import TRAIN_CURRENTS

    return TRAIN_CURRENTS


def _tasks() -> tuple[str, ...]:
    from ..core.task_names import TASKS

    return TASKS


@dataclass
class TrainArgs:
    """``robofish train``'s settings: one dataclass, CleanRL's ``Args``. The command line's flags (cli.py),
    their ranges (:data:`RANGES`), what defines a run and what a resumed run may change are read from its
    fields' :func:`setting` declarations."""

    task: str = setting("target", "--task", choices=_tasks(), run=True)
    algo: str = setting("td3", "--algo", choices=ALGOS, run=True)
    out: str = setting("runs/td3-target", "--out", kind="out_dir", required=True,
                       help="run folder (new or empty): logs, checkpoints, policy.safetensors")
    episodes: int = setting(1000, "--episodes", allowed=Range("--episodes", int, 1, MAX_EPISODES), may_change=True,
                            help="training episodes, all fish together")
    #: wall-time budget of this invocation (a resumed run gets a fresh one)
    minutes: float | None = setting(None, "--minutes", allowed=Range("--minutes", float, 0.0, 7 * 24 * 60.0,
                                                                     open_lo=True), may_change=True,
                                    help="wall-time budget of this invocation (stops at whichever comes first)")
    seed: int = setting(0, "--seed", allowed=Range("--seed", int, 0, MAX_SEED), run=True)
    #: K seeds trained together as one batched computation (TD3/DDPG/TD3 without CPG); None: ``seed`` alone
    seeds: tuple[int, ...] | None = setting(
        None, "--seeds", kind="seed_list", run=True,
        help="train these seeds together as one batched computation (td3, ddpg, td3-nocpg, td3-kappa): 0-4 or "
             "0,3,7; each seed's files go to OUT/seed-S/")
    #: per seed (the defaults' reasons: above)
    num_fish: int = setting(TRAIN_NUM_FISH, "--num-fish", allowed=Range("--num-fish", int, 1, 4096), run=True,
                            help=f"fish simulated in parallel per seed (1-4096; default {TRAIN_NUM_FISH})")
    #: gradient updates per transition (off-policy)
    utd: float = setting(TRAIN_UTD, "--utd", allowed=Range("--utd", float, 0.0, 64.0, open_lo=True), run=True,
                         help=f"gradient updates per transition (TD3/DDPG; default {TRAIN_UTD})")
    #: TD3/DDPG actor and critic learning rate; None: TRAIN_LR (ours; the paper's is 3e-4)
    lr: float | None = setting(None, "--lr", allowed=Range("--lr", float, 0.0, 1.0, open_lo=True), run=True,
                               help=f"actor and critic learning rate (TD3/DDPG; default {TRAIN_LR}, the paper's 3e-4)")
    #: TD3/DDPG n-step returns; None: TRAIN_N_STEP (ours; the paper's TD3 is one-step, n = 1)
    n_step: int | None = setting(None, "--n-step", allowed=Range("--n-step", int, 1, MAX_N_STEP), run=True,
                                 help=f"n-step returns, 1 to {MAX_N_STEP} (TD3/DDPG; default {TRAIN_N_STEP}; the "
                                      "paper's TD3 is 1)")
    #: the actor validated and shipped (TD3Config.deploy): "target" or "online"
    deploy: str = setting("target", "--deploy", choices=DEPLOY, run=True,
                          help="TD3/DDPG: the actor validated and shipped, the Polyak-averaged target actor (default) "
                               "or the online one")
    #: the one default lives in TD3Config
    learning_starts: int = setting(TD3Config.learning_starts, "--learning-starts",
                                   allowed=Range("--learning-starts", int, 0, TD3Config.buffer_size), run=True,
                                   help="random-action transitions before learning (TD3/DDPG; default "
                                        f"{TD3Config.learning_starts})")
    eval_every: int = setting(200, "--eval-every", allowed=Range("--eval-every", int, 1, MAX_EPISODES), run=True,
                              help="episodes between evaluations")  # episodes
    eval_seed: int = setting(100, "--eval-seed", allowed=Range("--eval-seed", int, 0, MAX_SEED), run=True,
                             help="validation protocol seed (the report uses 0 and 1)")
    #: stop once a (confirmed) validation score reaches this
    stop_score: float | None = setting(None, "--stop-score", allowed=Range("--stop-score", float, 0.0, 1.0),
                                       may_change=True, help="stop once the validation score reaches this")
    #: stop once each named validation protocol's lower 95 % confidence bound reaches its aim on both draws
    #: ("constant=0.97,gust=0.99"); with stop_score both must hold
    stop_aims: str | None = setting(
        None, "--stop-aims", may_change=True, metavar="PROTOCOL=AIM,...",
        help="stop once, on both validation draws (the one with --no-confirm), each named protocol's lower 95 %% "
             "confidence bound reaches its aim (station: the stay ratio's bootstrap over the draw's episodes), at a "
             "checkpoint that becomes the best so far, e.g. gust=0.99; with --stop-score both must hold")
    early_stop: bool = setting(True, "--no-early-stop", kind="switch", run=True,
                               help="train without the no-progress early stop")
    #: a training scenario with water (core.scenarios.TRAIN_CURRENTS, config/currents.yaml's train_NAME)
    #: whose currents every drawn training episode gets; it also adds target-current to the validation
    #: of the target task. None: the task's own scenarios (still water for target and obstacle)
    train_currents: str | None = setting(
        None, "--train-currents", choices=_train_currents(), run=True, metavar="NAME",
        help=f"draw each training episode's water from config/currents.yaml's train_NAME "
             f"({', '.join(_train_currents())}; target and obstacle tasks) and validate the target task on "
             "target-current too (default: still water)")
    #: the selection rule (:class:`Selection`): a checkpoint counts (best policy, stop score) on the lower of
    #: its validation score and a second, independent validation draw's; False: the first score alone
    confirm: bool = setting(True, "--no-confirm", kind="switch", run=True,
                            help="judge checkpoints on the validation draw alone (default: the lower of it and a "
                                 "second, independent draw's score, so a checkpoint that passes once by luck is not "
                                 "selected)")
    #: validate in a second process while training goes on (one-seed runs on a machine with a second core;
    #: the same checkpoints are chosen either way: :mod:`.background`); False: in the training process
    background_validation: bool = setting(
        True, "--foreground-validation", kind="switch", may_change=True,
        help="validate in the training process, which then waits (default: in a second process while training "
             "goes on, on a machine with two cores or more; the same checkpoints are chosen)")
    device: str = setting("cpu", "--device", may_change=True, help="torch device: cpu, cuda or cuda:N")
    threads: int = setting(TRAIN_THREADS, "--threads", kind="threads", may_change=True,
                           help=f"torch threads, up to this machine's CPU count (default {TRAIN_THREADS}: more do not "
                                "help 128-unit nets)")
    resume: bool = setting(False, "--resume", kind="flag",
                           help="continue the run in OUT (its settings; --episodes, --minutes, --stop-score, --stop-aims, --device, "
                                "--threads, --foreground-validation may change)")
    #: start afresh in a folder that already holds a run
    force: bool = setting(False, "--force", kind="flag",
                          help="replace what robofish wrote in OUT (other files are kept)")
    progress: bool = setting(True, may_change=True)  # the shared --no-progress flag (cli._finish)
    #: the fields the user set (the command line's explicit flags); None = all of them. On --resume
    #: the others come from the saved run, and a given one that differs from it is refused.
    given: tuple[str, ...] | None = None


def _declared(key: str) -> dict:
    return {f.name: f.metadata[key] for f in fields(TrainArgs) if f.metadata.get(key)}


#: the ranges of ``robofish train``'s settings (TrainArgs' fields); sweep and bench train take the same
RANGES: dict[str, Range] = _declared("range")
#: the flag of every setting the command line sets
FLAGS: dict[str, str] = _declared("flag")
#: the fields that define a run (what --resume compares), with their flags
RUN_FIELDS: dict[str, str] = {name: FLAGS[name] for name in _declared("run")}
#: what a resumed run may change; every other field must match the saved run
RESUME_MAY_CHANGE: tuple[str, ...] = tuple(_declared("may_change"))
