r"""The three tasks over a batch of fish: observation (eqs. 30-31), reward (32-35), termination.

:class:`BatchTask` owns N independent episodes. Each has its own random generator (scenario
draws and sensor noise), so an episode is exactly reproducible from (seed, actions) whatever
else runs in the batch. One control step = modulation (eqs. 26-28) -> ``n_sub`` RK4 physics
steps of the coupled fish + CPG -> observation and reward.

Observation (eq. 30, each entry divided by its scale in ``config/tasks.yaml``)::

    [u, v, r, cos psi, sin psi, cos e_psi, sin e_psi, d, f_hat, A_hat, y_dot_tail, lambda_{k-1}]

u, v are the body-frame velocity *over ground*; e_psi = wrap(bearing to target - psi). The
obstacle task appends (eq. 31) 11 beams / range, then d_bar_min (hull clearance capped at the
sensor range, divided by the range: eq. 31's d_min and d_bar_min are one quantity in two scalings,
counted once to give the paper's 27), Delta_LR = mean(left beams) - mean(right beams), cos e_obs,
sin e_obs (e_obs: bearing of the shortest beam; pi when nothing is seen): 12 + 11 + 4 = 27 values.
In direct-drive mode (the TD3-without-CPG baseline) the lambda_{k-1} slot carries the previous
first joint command / joint limit.

Rewards (eqs. 32, 33, 35) and the safety terms the paper names but does not define (v_p, e_free,
e_obs, rho_k, eta_k, Dd_min+, C_k, d_coll; SPEC 5) are pure functions in :mod:`.rewards`, with their
definitions; this class holds their bookkeeping state per episode (previous clearance, minimum
clearance, obstacles passed) and hands it in and out.
"""

from __future__ import annotations


import numpy as np

from . import config as _config
from . import layout
from . import params
from . import observation
from . import rewards
from .currents import velocities
from .joint_meter import JOINT_STATS_DIM
from .modulation import modulate
from .task_names import TASKS
from .obstacles import BIG
from .observation import BASE_OBS_DIM, wrap
from .rewards import safety_reward, station_reward, target_reward
from .scenarios import MAX_CIRCLES, MAX_RECTS, SAMPLERS, TRAIN_CURRENT_TASKS, TRAIN_CURRENTS, Scenario, add_training_current
from .sensor import RangeSensor
from .sim import FishModel

__all__ = ["BASE_OBS_DIM", "TASKS", "BatchTask", "control_timing", "safety_reward", "station_reward", "target_reward",
           "wrap"]


def control_timing(cfg: _config.Config, dt: float, episode_time: float | None = None) -> tuple[int, float, int]:
    """(physics steps per control period, control period in s, control steps per episode).
    ``episode_time``: a protocol's own limit (s) instead of ``tasks.control.episode_time``."""
    period = cfg.num("tasks.control.period")
    n_sub = int(round(period / dt))
    if abs(n_sub * dt - period) > 1e-9:
        raise _config.ConfigError("tasks.control.period must be a whole number of fish.integration.dt steps")
    control_period = n_sub * dt
    limit = cfg.num("tasks.control.episode_time") if episode_time is None else float(episode_time)
    if not limit >= period:
        raise _config.ConfigError(f"an episode time limit of {limit!r} s is shorter than one control period ({period} s)")
    return n_sub, control_period, int(round(limit / control_period))


def _advance_fish(model, S, T, INP, CP, n_sub: int, joint_stats, active) -> None:
    """One control period of the fish ``active`` selects (None: all), in place; each fish's joints measured
    into ``joint_stats`` when it is given (core.joint_meter)."""
    if active is None or active.all():
        if joint_stats is None:
            model.advance(S, T, INP, CP, n_sub)
        else:
            model.advance_measured(S, T, INP, CP, n_sub, joint_stats)
        return
    idx = np.flatnonzero(active)
    s, t = S[idx], T[idx]
    if joint_stats is None:
        model.advance(s, t, INP[idx], CP[idx], n_sub)
    else:
        J = joint_stats[idx]
        model.advance_measured(s, t, INP[idx], CP[idx], n_sub, J)
        joint_stats[idx] = J
    S[idx], T[idx] = s, t


def _check_task(task: str, n: int, direct: bool, frequency: bool, train_currents: str | None) -> None:
    """Refuse a task, batch size, action set or training water that :class:`BatchTask` cannot run."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; choose one of {TASKS}")
    if frequency and (direct or task == "station"):
        raise ValueError("frequency modulation (kappa, eq. 28) is for CPG policies on the target and obstacle "
                         f"tasks (station keeping has it already); got task {task!r}, direct={bool(direct)}")
    if n < 1:
        raise ValueError(f"number of fish must be >= 1, got {n}")
    if train_currents is not None and (train_currents not in TRAIN_CURRENTS or task not in TRAIN_CURRENT_TASKS):
        raise ValueError(f"train_currents {train_currents!r}: choose one of {', '.join(TRAIN_CURRENTS)}, for the "
                         f"tasks {', '.join(TRAIN_CURRENT_TASKS)} (got task {task!r})")


class BatchTask:
    """N episodes of one task. All arrays have a leading batch axis."""

    def __init__(self, task: str, n: int = 1, cfg: _config.Config | None = None, direct: bool = False,
                 early_stop: bool = False, episode_time: float | None = None, measure_joints: bool = False,
                 train_currents: str | None = None, frequency: bool = False):
        _check_task(task, n, direct, frequency, train_currents)
        self.task, self.n, self.direct, self.early_stop = task, int(n), bool(direct), bool(early_stop)
        #: the policy also sets kappa (eq. 28) on a target or obstacle task: a second action
        self.frequency = bool(frequency)
        #: the training scenario whose water the drawn (not the given) scenarios get; None: the task's own
        self.train_currents = train_currents
        self.cfg = c = cfg if cfg is not None else _config.default()
        self.model = FishModel.from_config(c)
        self.sensor = RangeSensor.from_config(c)
        self.n_sub, self.control_period, self.max_steps = control_timing(c, self.model.dt, episode_time)
        m = "tasks.modulation."
        self.lam_max = c.num(m + f"lambda_max_{task}")
        self.dlam_max = c.num(m + "dlambda_max")
        self.k_f = c.num(m + "k_f")
        self.w = dict(c[f"tasks.reward_{task}"])
        self.scales = observation.Scales.from_config(c)
        self.goal_radius = c.num("tasks.success.goal_radius")
        self.station_radius = c.num("tasks.success.station_radius")
        self.es_window = c.num("tasks.early_stop.window")
        self.es_progress = c.num("tasks.early_stop.min_progress")
        self.es_station = c.num("tasks.early_stop.station_max_distance")
        self.half_width = c.num("fish.geometry.body_half_width")
        self.obs_dim = BASE_OBS_DIM + (self.sensor.beams + 4 if task == "obstacle" else 0)
        self.act_dim = 2 if (direct or task == "station" or frequency) else 1
        N = self.n
        self.S = self.model.initial_state(N)
        self.T = np.zeros(N)
        self.INP = self.model.inputs(N, mode=layout.MODE_DIRECT if direct else layout.MODE_CPG)
        self.CP = np.zeros((N, layout.CURRENT_DIM))
        self.target = np.zeros((N, 2))
        self.start = np.zeros((N, 3))
        self.circles = np.zeros((N, MAX_CIRCLES, 3))
        self.cmask = np.zeros((N, MAX_CIRCLES), bool)
        self.rects = np.zeros((N, MAX_RECTS, 5))
        self.rmask = np.zeros((N, MAX_RECTS), bool)
        self.lam = np.zeros(N)
        self.steps = np.zeros(N, int)
        self.d_prev = np.zeros(N)
        self.best_d = np.zeros(N)
        self.t_best = np.zeros(N)
        self.clear_prev = np.full(N, BIG)
        self.min_clear = np.full(N, BIG)
        self.passed = np.zeros((N, MAX_CIRCLES + MAX_RECTS), bool)
        self.rngs = [np.random.default_rng(i) for i in range(N)]
        # the joints' rates, torques and power per episode (core.joint_meter), for evaluations
        self.joint_stats = np.zeros((N, JOINT_STATS_DIM)) if measure_joints else None

    # ------------------------------------------------------------ scenarios
    def sample_scenario(self, i: int) -> Scenario:
        sc = SAMPLERS[self.task](self.rngs[i], self.cfg)
        if self.train_currents is not None:
            sc = add_training_current(self.rngs[i], sc, self.cfg, self.train_currents)
        return sc

    def reset_one(self, i: int, seed: int | None = None, scenario: Scenario | None = None) -> None:
        if seed is not None:
            self.rngs[i] = np.random.default_rng(seed)
        sc = (scenario if scenario is not None else self.sample_scenario(i)).validate()
        x0, y0, psi0 = sc.start
        self.S[i] = self.model.initial_state(1, x0, y0, psi0)[0]
        self.T[i] = 0.0
        self.start[i] = sc.start
        self.target[i] = sc.target
        self.circles[i] = 0.0
        self.cmask[i] = False
        self.circles[i, : len(sc.circles)] = sc.circles
        self.cmask[i, : len(sc.circles)] = True
        self.rects[i] = 0.0
        self.rmask[i] = False
        self.rects[i, : len(sc.rects)] = sc.rects
        self.rmask[i, : len(sc.rects)] = True
        self.CP[i] = sc.current
        self.lam[i] = 0.0
        self.INP[i, layout.IN_LAMBDA] = 0.0
        self.INP[i, layout.IN_KAPPA] = 1.0
        self.INP[i, layout.IN_CMD1] = self.INP[i, layout.IN_CMD2] = 0.0
        self.steps[i] = 0
        if self.joint_stats is not None:
            self.joint_stats[i] = 0.0
        d = float(np.hypot(*(self.target[i] - self.S[i, :2])))
        self.d_prev[i] = self.best_d[i] = d
        self.t_best[i] = 0.0
        self.passed[i] = False
        c = self.clearance(np.array([i]))[0]
        self.clear_prev[i] = self.min_clear[i] = c

    def scenario_of(self, i: int) -> Scenario:
        return Scenario(start=tuple(self.start[i]), target=tuple(self.target[i]),
                        circles=self.circles[i, self.cmask[i]].copy(), rects=self.rects[i, self.rmask[i]].copy(),
                        current=self.CP[i].copy())

    # ------------------------------------------------------------- geometry
    def clearance(self, idx: np.ndarray) -> np.ndarray:
        """Hull clearance: min signed distance of the hull points minus the half width (BIG if free)."""
        if self.task != "obstacle":
            return np.full(len(idx), BIG)
        S = self.S[idx]
        return observation.hull_clearance(S[:, layout.X], S[:, layout.Y], S[:, layout.PSI],
                                          self.model.joint_angles(S, self.INP[idx]), self.circles[idx], self.cmask[idx],
                                          self.rects[idx], self.rmask[idx], self.model.P, self.half_width)

    def com_clearance(self, idx: np.ndarray) -> np.ndarray:
        """Centre-of-mass clearance (BIG if free): reported beside the hull clearance."""
        S = self.S[idx]
        return observation.com_clearance(S[:, layout.X], S[:, layout.Y], self.circles[idx], self.cmask[idx],
                                         self.rects[idx], self.rmask[idx])

    # ---------------------------------------------------------- observation
    def observe(self, idx: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
        idx = np.arange(self.n) if idx is None else np.asarray(idx)
        S = self.S[idx]
        cur = velocities(self.CP[idx], self.T[idx], self.model.P)
        ug = self.model.ground_velocity_body(S, cur)
        d, e = observation.target_geometry(S[:, layout.X], S[:, layout.Y], S[:, layout.PSI], self.target[idx])
        f_hat = self.model.beat_frequency(S)
        a_hat = self.model.beat_amplitude(S)
        lam_slot = observation.lambda_slot(self.direct, self.lam[idx], self.INP[idx, layout.IN_CMD1], self.lam_max,
                                 self.model.P[params.P_SERVO_LIMIT])
        obs = observation.base_observation(ug, S[:, layout.R], S[:, layout.PSI], d, e, f_hat, a_hat,
                                           S[:, layout.YDOT_LP], lam_slot,
                                 self.scales)
        # computed once per step here; step() and info() reuse them (the hull clearance is the costly part)
        clear = self.clearance(idx)
        extra = {"distance": d, "heading_error": e, "ground_velocity": ug, "f_hat": f_hat, "A_hat": a_hat,
                 "current": cur, "clearance": clear}
        if self.task == "obstacle":
            noise = np.stack([self.rngs[i].standard_normal(self.sensor.beams) for i in idx])
            beams = self.sensor.read(S[:, layout.X], S[:, layout.Y], S[:, layout.PSI], self.circles[idx],
                                     self.cmask[idx],
                                     self.rects[idx], self.rmask[idx], noise)
            obs = np.concatenate([obs,
                                  observation.obstacle_features(beams, clear, self.sensor.offsets,
                                                                self.sensor.max_range)],
                                 axis=1)
            extra["beams"] = beams
        return obs, extra

    # ----------------------------------------------------------------- step
    def apply_action(self, actions: np.ndarray) -> np.ndarray:
        """Map actions to the CPG (or joint) inputs; returns lambda_{k-1} for the rate penalty."""
        a = np.asarray(actions, dtype=np.float64).reshape(self.n, self.act_dim)
        if not np.all(np.isfinite(a)):
            raise ValueError("actions must be finite")
        lam_prev = self.lam.copy()
        lam, kappa, cmd1, cmd2 = modulate(self.task, self.direct, a, lam_prev, self.lam_max, self.dlam_max, self.k_f,
                                          self.model.P[params.P_SERVO_LIMIT], self.frequency)
        if self.direct:
            self.INP[:, layout.IN_CMD1] = cmd1
            self.INP[:, layout.IN_CMD2] = cmd2
        elif self.task == "station" or self.frequency:
            self.INP[:, layout.IN_KAPPA] = kappa
        self.lam = lam
        self.INP[:, layout.IN_LAMBDA] = self.lam
        return lam_prev

    def step(self, actions: np.ndarray, active: np.ndarray | None = None):
        """Advance every episode one control period. Returns obs, reward, terminated, truncated, info.

        ``active`` (bool, (N,)): integrate only these fish; the others keep their state (an evaluation
        passes the episodes still running, so finished ones cost nothing; their outputs are not used)."""
        lam_prev = self.apply_action(actions)
        _advance_fish(self.model, self.S, self.T, self.INP, self.CP, self.n_sub, self.joint_stats, active)
        self.steps += 1
        idx = np.arange(self.n)
        obs, ex = self.observe(idx)
        S = self.S
        d = ex["distance"]
        r = S[:, layout.R]
        ydot = S[:, layout.YDOT_LP]
        gx = self.target[:, 0] - S[:, layout.X]
        gy = self.target[:, 1] - S[:, layout.Y]
        vwx, vwy = rewards.world_velocity(S[:, layout.PSI], ex["ground_velocity"])
        w = self.w
        clear = ex["clearance"]
        in_station = d <= self.station_radius
        success, collision, timeout = observation.episode_end(self.task, self.steps, self.max_steps, d, clear,
                                                              self.goal_radius,
                                                    w.get("collision_clearance", 0.0))
        if self.task == "station":
            rew = station_reward(w, self.d_prev, d, in_station, vwx ** 2 + vwy ** 2, r, ydot)
        else:
            vp = rewards.progress_speed(vwx, vwy, gx, gy, d)
            rew = target_reward(w, self.d_prev, d, ex["heading_error"], vp, S[:, layout.V], r, self.lam, lam_prev, ydot,
                                d <= self.goal_radius)
            if self.task == "obstacle":
                rew = rew + self._safety_reward(clear)
                rew = rew + w["R_coll"] * collision
        self.min_clear = np.minimum(self.min_clear, clear)
        self.d_prev = d
        improved = d < self.best_d - self.es_progress
        self.best_d = np.where(improved, d, self.best_d)
        self.t_best = np.where(improved, self.T, self.t_best)
        terminated = success | collision
        early = np.zeros(self.n, bool)
        if self.early_stop:
            if self.task == "station":
                early = d > self.es_station
            else:
                early = (self.T - self.t_best) > self.es_window
            early &= ~terminated & ~timeout
        truncated = timeout | early
        info = self.info(idx, ex)
        info.update(success=success, collision=collision, timeout=timeout, early_stop=early,
                    in_station=in_station, reward=rew)
        return obs, rew.astype(np.float64), terminated, truncated, info

    def _safety_reward(self, clear):
        """Eq. 33's extra terms for the obstacle task (:mod:`.rewards`); carries the bookkeeping
        (previous clearance, obstacles passed) to the next step."""
        w = self.w
        x, y, psi = self.S[:, layout.X], self.S[:, layout.Y], self.S[:, layout.PSI]
        obs = self.circles, self.cmask, self.rects, self.rmask
        e_free = rewards.free_space_error(x, y, psi, self.target, *obs, w["repulsion_gain"], w["repulsion_eps"])
        e_obs = rewards.obstacle_bearing(x, y, psi, *obs)
        rho = rewards.proximity(clear, w["proximity_range"])
        eta = rewards.nearness(clear, w["near_range"])
        recovery, self.clear_prev = rewards.clearance_recovery(clear, self.clear_prev, w["proximity_range"])
        centres, valid, extent = rewards.obstacle_slots(*obs)
        safe, self.passed = rewards.safe_pass_events(x, y, self.start, self.target, centres, valid, extent, self.passed,
                                                np.minimum(self.min_clear, clear), w["safe_pass_clearance"])
        return safety_reward(w, e_free, e_obs, rho, eta, recovery, safe.sum(axis=1))

    def info(self, idx, ex) -> dict:
        S = self.S[idx]
        th = self.model.joint_angles(S, self.INP[idx])
        clear = ex["clearance"]
        return {
            "t": self.T[idx].copy(), "x": S[:, layout.X].copy(), "y": S[:, layout.Y].copy(),
            "psi": S[:, layout.PSI].copy(),
            "u": S[:, layout.U].copy(), "v": S[:, layout.V].copy(), "r": S[:, layout.R].copy(),
            "lambda": self.INP[idx, layout.IN_LAMBDA].copy(), "kappa": self.INP[idx, layout.IN_KAPPA].copy(),
            "theta1": th[:, 0], "theta2": th[:, 1], "distance": ex["distance"],
            "heading_error": ex["heading_error"], "clearance": _inf(clear),
            "com_clearance": _inf(self.com_clearance(idx)),
            "min_clearance": _inf(np.minimum(self.min_clear[idx], clear)), "ydot_tail": S[:, layout.YDOT_LP].copy(),
            "energy": S[:, layout.ENERGY].copy(), "path_length": S[:, layout.PATH].copy(),
            "f_hat": ex["f_hat"], "A_hat": ex["A_hat"], "current": ex["current"], "target": self.target[idx].copy(),
        }

    def reset_obs(self, idx):
        """Observation and info right after reset (one sensor draw, as at every step)."""
        obs, ex = self.observe(idx)
        return obs, self.info(idx, ex)


def _inf(c):
    """Report 'no obstacle' as +inf to users (BIG stays internal)."""
    return np.where(c >= BIG / 2, np.inf, c)
