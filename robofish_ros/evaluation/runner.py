"""Run a policy over a protocol's episodes, all at once in one batched task, and measure them.

One :class:`~robofish_ros.core.tasks.BatchTask` holds every episode of the protocol (each with
its scenario and its own sensor-noise seed), so 100 episodes cost about as much as a few. No
early stop: an episode ends on success, collision or the 30 s limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core import config as _config
from ..core import params
from ..core import layout
from ..core import observation
from ..core.joint_meter import JOINT_STATS_DIM
from ..core.obstacles import BIG
from ..core.scenarios import MAX_CIRCLES, MAX_RECTS
from ..core.sim import FishModel
from ..core.tasks import BatchTask, control_timing
from . import metrics
from . import stats
from ..core.protocols import Protocol

TRACE_KEYS = ("t", "x", "y", "psi", "lambda", "kappa", "theta1", "theta2", "f_hat", "distance", "clearance",
              "com_clearance", "in_station", "u", "v")


@dataclass
class EvalResult:
    protocol: Protocol
    policy: str
    episodes: list[dict]  # one dict of metrics per episode
    traces: dict[str, np.ndarray]  # (steps, episodes), NaN after an episode ended
    control_period: float


def run(policy, protocol: Protocol, cfg: _config.Config | None = None, progress: bool = False,
        measure_joints: bool = True) -> EvalResult:
    """``measure_joints`` False: no joint figures (NaN; the states are the same to the bit), a fifth
    faster -- what validation during training wants, which scores success only."""
    cfg = cfg if cfg is not None else _config.default()
    n = len(protocol)
    task = BatchTask(protocol.task, n, cfg=cfg, direct=policy.direct, episode_time=protocol.time_limit,
                     frequency=bool(getattr(policy, "frequency", False)),
                     measure_joints=measure_joints)
    if policy.obs_dim is not None and policy.obs_dim != task.obs_dim:
        raise ValueError(f"policy {policy.name} expects {policy.obs_dim} observations; task {protocol.task} gives "
                         f"{task.obs_dim}")
    for i, (sc, seed) in enumerate(zip(protocol.scenarios, protocol.noise_seeds)):
        task.reset_one(i, seed=seed, scenario=sc)
    idx = np.arange(n)
    obs, info = task.reset_obs(idx)
    d0 = info["distance"].copy()
    policy.reset(n)
    alive = np.ones(n, bool)
    end = {k: np.full(n, np.nan) for k in ("t", "path", "energy", "min_clear")}
    success = np.zeros(n, bool)
    collision = np.zeros(n, bool)
    tr = {k: [] for k in TRACE_KEYS}
    alive_tr = []
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=task.max_steps, desc=f"{protocol.name} x{n}", unit="step", leave=False)
    for _ in range(task.max_steps):
        a = np.asarray(policy.act(obs, info), dtype=np.float64).reshape(n, task.act_dim)
        obs, _, term, trunc, info = task.step(a, active=alive)
        alive_tr.append(alive.copy())
        for k in TRACE_KEYS:
            tr[k].append(np.where(alive, np.asarray(info[k], float), np.nan))
        fin = (term | trunc) & alive
        success |= fin & info["success"]
        collision |= fin & info["collision"]
        end["t"][fin] = info["t"][fin]
        end["path"][fin] = info["path_length"][fin]
        end["energy"][fin] = info["energy"][fin]
        end["min_clear"][fin] = info["min_clearance"][fin]
        alive &= ~(term | trunc)
        if bar is not None:
            bar.update(1)
        if not alive.any():
            break
    if bar is not None:
        bar.close()
    traces = {k: np.array(v) for k, v in tr.items()}
    live = np.array(alive_tr)
    return EvalResult(protocol, policy.name, episode_metrics(protocol, task.control_period, task.direct, traces, live,
                                                             end, success, collision, d0, cfg, task.joint_stats,
                                                             model=task.model),
                      traces, task.control_period)


def _recorded_clearances(task: str, sc, S, th, model: FishModel, half: float):
    """(hull, centre-of-mass) clearance at each recorded state (BIG where the task has no obstacles)."""
    m = len(S)
    if task != "obstacle":
        return np.full(m, BIG), np.full(m, BIG)
    c = np.asarray(sc.circles, float).reshape(-1, 3)
    r = np.asarray(sc.rects, float).reshape(-1, 5)
    circles = np.zeros((m, MAX_CIRCLES, 3))
    rects = np.zeros((m, MAX_RECTS, 5))
    cm = np.zeros((m, MAX_CIRCLES), bool)
    rm = np.zeros((m, MAX_RECTS), bool)
    circles[:, :len(c)], cm[:, :len(c)] = c, True
    rects[:, :len(r)], rm[:, :len(r)] = r, True
    clear = observation.hull_clearance(S[:, layout.X], S[:, layout.Y], S[:, layout.PSI], th, circles, cm,
                                       rects, rm, model.P, half)
    return clear, observation.com_clearance(S[:, layout.X], S[:, layout.Y], circles, cm, rects, rm)


def result_from_states(protocol: Protocol, policy: str, episodes: list[dict], cfg: _config.Config | None = None,
                       direct: bool = False, model: FishModel | None = None) -> EvalResult:
    """The same metrics from recorded states instead of a live task (``robofish bag-eval``).

    ``episodes[i]``: ``t`` (K+1,), ``S`` (K+1, STATE_DIM) and ``INP`` (K+1, INPUT_DIM), the state at
    the reset and after each of K control steps with the inputs of the step that led there, and
    optionally ``ended`` (the episode ended at its last state for another reason: it diverged). The
    read-outs are the ones :meth:`BatchTask.info` computes, through the same functions. The joint
    figures (sampled at every RK4 step, finer than the recording) come from replaying each recorded
    control period from its recorded start state with its inputs and the scenario's current. ``model``: the run's model of
    ``cfg`` (made here if not given).
    """
    cfg = cfg if cfg is not None else _config.default()
    model = model if model is not None else FishModel.from_config(cfg)
    n_sub, period, max_steps = control_timing(cfg, model.dt, protocol.time_limit)
    n = len(protocol)
    K = max([len(e["t"]) - 1 for e in episodes] + [1])
    tr = {k: np.full((K, n), np.nan) for k in TRACE_KEYS}
    live = np.zeros((K, n), bool)
    end = {k: np.full(n, np.nan) for k in ("t", "path", "energy", "min_clear")}
    success = np.zeros(n, bool)
    collision = np.zeros(n, bool)
    d0 = np.full(n, np.nan)
    joint_stats = np.zeros((n, JOINT_STATS_DIM))
    goal = cfg.num("tasks.success.goal_radius")
    station_r = cfg.num("tasks.success.station_radius")
    coll = cfg.num("tasks.reward_obstacle.collision_clearance")
    half = cfg.num("fish.geometry.body_half_width")
    for i, (sc, e) in enumerate(zip(protocol.scenarios, episodes)):
        S, INP = np.asarray(e["S"], float), np.asarray(e["INP"], float)
        m = len(S)
        target = np.repeat(np.asarray(sc.target, float).reshape(1, 2), m, axis=0)
        d, _ = observation.target_geometry(S[:, layout.X], S[:, layout.Y], S[:, layout.PSI], target)
        th = model.joint_angles(S, INP)
        clear, com_clear = _recorded_clearances(protocol.task, sc, S, th, model, half)
        ok, hit = observation.episode_events(protocol.task, d, clear, goal, coll)
        d0[i] = d[0]
        steps = m - 1
        _replay_joints(model, S, INP, np.asarray(e["t"], float), np.asarray(sc.current, float), n_sub,
                       joint_stats[i:i + 1])
        live[:steps, i] = True
        vals = {"t": np.asarray(e["t"], float), "x": S[:, layout.X], "y": S[:, layout.Y], "psi": S[:, layout.PSI],
                "lambda": INP[:, layout.IN_LAMBDA], "kappa": INP[:, layout.IN_KAPPA], "theta1": th[:, 0],
                "theta2": th[:, 1], "f_hat": model.beat_frequency(S), "distance": d,
                "clearance": np.where(clear >= BIG / 2, np.inf, clear),
                "com_clearance": np.where(com_clear >= BIG / 2, np.inf, com_clear),
                "in_station": (d <= station_r).astype(float), "u": S[:, layout.U], "v": S[:, layout.V]}
        for k in TRACE_KEYS:
            tr[k][:steps, i] = vals[k][1:]
        if steps >= 1 and (ok[-1] or hit[-1] or steps >= max_steps or e.get("ended")):
            success[i], collision[i] = ok[-1], hit[-1]
            end["t"][i] = vals["t"][-1]
            end["path"][i] = S[-1, layout.PATH]
            end["energy"][i] = S[-1, layout.ENERGY]
            mc = clear.min()
            end["min_clear"][i] = np.inf if mc >= BIG / 2 else mc
    return EvalResult(protocol, policy, episode_metrics(protocol, period, direct, tr, live, end, success, collision,
                                                        d0, cfg, joint_stats, model=model), tr, period)


def _replay_joints(model, S, INP, t, current, n_sub, J):
    """Accumulate into J (1, JOINT_STATS_DIM) the joint figures of every recorded period k -> k + 1,
    integrated again from the recorded state S[k] at t[k] with the inputs INP[k + 1] that drove it."""
    cp = current.reshape(1, layout.CURRENT_DIM)
    for k in range(len(S) - 1):
        s = np.array(S[k], dtype=np.float64).reshape(1, layout.STATE_DIM)
        model.advance_measured(s, np.array([t[k]]), np.ascontiguousarray(INP[k + 1].reshape(1, -1)), cp, n_sub, J)


def episode_metrics(protocol, control_period, direct, tr, live, end, success, collision, d0, cfg, joint_stats=None,
                    model: FishModel | None = None):
    """Per-episode metrics (SPEC 7) from the traces of a run, live or recorded. ``joint_stats``
    (N, ``joint_meter.JOINT_STATS_DIM``), measured at every RK4 step: the joint figures
    (:func:`metrics.joint_figures`); NaN without them. ``model``: the run's model of ``cfg`` (made
    here if not given)."""
    dt = control_period
    model = model if model is not None else FishModel.from_config(cfg)
    lim = model.P[params.P_SERVO_LIMIT]
    step = cfg.num("fish.integration.dt")  # the joint meter samples once an RK4 step
    sat_f = cfg.num("protocols.metrics.saturation_fraction")
    safe_c = cfg.num("tasks.reward_obstacle.safe_pass_clearance")
    stay_ok = cfg.num("protocols.metrics.station_success_stay_ratio")
    in_st = metrics.masked_mean(np.nan_to_num(tr["in_station"]), live)
    dist_mean = metrics.masked_mean(np.nan_to_num(tr["distance"]), live)
    lam_abs = metrics.masked_mean(np.abs(np.nan_to_num(tr["lambda"])), live)
    f_mean = metrics.masked_mean(np.nan_to_num(tr["f_hat"]), live)
    station = protocol.task == "station"
    # over the control steps an episode was live (the same samples as the hull clearance's minimum)
    com_min = np.where(live, np.nan_to_num(tr["com_clearance"], nan=np.inf, posinf=np.inf), np.inf).min(axis=0)
    th_max = np.degrees(np.where(live[..., None], np.abs(np.stack([tr["theta1"], tr["theta2"]], axis=-1)),
                                 0.0).max(axis=(0, 2)))
    out = []
    for i in range(len(protocol)):
        sc = protocol.scenarios[i]
        ok = bool(in_st[i] >= stay_ok) if station else bool(success[i])
        m = {
            "episode": i, "group": protocol.groups[i], "start_x": sc.start[0], "start_y": sc.start[1],
            "start_psi_deg": math.degrees(sc.start[2]), "target_x": sc.target[0], "target_y": sc.target[1],
            "success": ok, "collision": bool(collision[i]), "timeout": bool(not ok and not collision[i]),
            "end_time_s": end["t"][i],
            "arrival_time_s": end["t"][i] if success[i] else math.nan,
            "initial_distance_m": d0[i], "path_length_m": end["path"][i],
            "path_stretch": end["path"][i] / d0[i] if d0[i] > 1e-9 else math.nan,
            "energy_proxy_m2ps": end["energy"][i],
            "min_clearance_m": end["min_clear"][i] if np.isfinite(end["min_clear"][i]) else math.nan,
            "min_com_clearance_m": float(com_min[i]) if np.isfinite(com_min[i]) else math.nan,
            "max_abs_theta_deg": float(th_max[i]),
            "mean_speed_mps": end["path"][i] / end["t"][i] if end["t"][i] > 0 else math.nan,
            "mean_abs_lambda": lam_abs[i], "frequency_mean_hz": f_mean[i],
            "stay_ratio": in_st[i], "distance_mean_m": dist_mean[i],
        }
        if protocol.task == "obstacle":
            m["safe_pass"] = bool(success[i] and m["min_clearance_m"] > safe_c)
        m.update(metrics.joint_figures(None if joint_stats is None else joint_stats[i], step))
        # cost of transport: the servos' positive work per metre of path travelled
        m["cost_of_transport_jpm"] = (m["positive_work_j"] / m["path_length_m"] if m["path_length_m"] > 1e-9
                                      else math.nan)
        if direct:
            th1, th2 = tr["theta1"][live[:, i], i], tr["theta2"][live[:, i], i]
            m.update(r2_theta1=metrics.sine_fit_r2(th1, dt), r2_theta2=metrics.sine_fit_r2(th2, dt),
                     saturation_theta1=metrics.saturation_ratio(th1, lim, sat_f),
                     saturation_theta2=metrics.saturation_ratio(th2, lim, sat_f))
        out.append(m)
    return out


def _mean_std(vals):
    v = np.asarray([x for x in vals if x is not None and np.isfinite(x)], float)
    return (float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0) if len(v) else (math.nan, math.nan)


def summarize(result: EvalResult, cfg: _config.Config | None = None) -> dict:
    """Protocol-level figures: rates with Wilson CIs, means over successful episodes (as the paper)."""
    cfg = cfg if cfg is not None else _config.default()
    eps = result.episodes
    n = len(eps)
    k = sum(e["success"] for e in eps)
    kc = sum(e["collision"] for e in eps)
    succ = [e for e in eps if e["success"]]
    out = {"protocol": result.protocol.name, "seed": result.protocol.seed, "policy": result.policy,
           "episodes": n, "successes": k, "success_rate": k / n, "wilson_ci": list(stats.wilson(k, n)),
           "collisions": kc, "collision_rate": kc / n, "collision_wilson_ci": list(stats.wilson(kc, n)),
           "timeouts": sum(e["timeout"] for e in eps)}
    for key, name in (("arrival_time_s", "arrival_time"), ("path_stretch", "path_stretch"),
                      ("path_length_m", "path_length"), ("energy_proxy_m2ps", "energy_proxy"),
                      ("mean_speed_mps", "mean_speed"), ("mean_abs_lambda", "mean_abs_lambda")):
        m, s = _mean_std(e[key] for e in succ)
        unit = {"arrival_time": "_s", "path_length": "_m", "mean_speed": "_mps"}.get(name, "")
        out[f"{name}_mean{unit}"], out[f"{name}_std{unit}"] = m, s
    m, s = _mean_std(e["min_clearance_m"] for e in eps)
    out["min_clearance_mean_m"], out["min_clearance_std_m"] = m, s
    m, s = _mean_std(e["min_com_clearance_m"] for e in eps)
    out["min_com_clearance_mean_m"], out["min_com_clearance_std_m"] = m, s
    out["max_abs_theta_deg"] = max(e["max_abs_theta_deg"] for e in eps)
    if result.protocol.task == "obstacle":
        ks = sum(e["safe_pass"] for e in eps)
        out.update(safe_passes=ks, safe_pass_rate=ks / n, safe_pass_wilson_ci=list(stats.wilson(ks, n)))
    if result.protocol.task == "station":
        out.update(_station_figures(eps, cfg, result.protocol.seed))
    out.update(_joint_figures(eps, succ, cfg))
    out["groups"] = _group_figures(eps, result.protocol.task)
    return out


def _station_figures(eps: list[dict], cfg: _config.Config, seed: int) -> dict:
    """The stay ratio with its bootstrap CI, and the means over every episode."""
    out: dict = {}
    res = int(cfg.num("protocols.metrics.bootstrap_resamples"))
    sr = [e["stay_ratio"] for e in eps]
    m, lo, hi = stats.bootstrap_mean(sr, res, seed=seed)
    out.update(stay_ratio_mean=m, stay_ratio_std=_mean_std(sr)[1], stay_ratio_bootstrap_ci=[lo, hi])
    for key in ("distance_mean_m", "mean_speed_mps", "mean_abs_lambda", "frequency_mean_hz"):
        mm, ss = _mean_std(e[key] for e in eps)
        out[f"{key}_all"] = mm
        out[f"{key}_all_std"] = ss
    out["distance_mean_m"] = out["distance_mean_m_all"]
    return out


def _joint_figures(eps: list[dict], succ: list[dict], cfg: _config.Config) -> dict:
    """The joints' figures, work and cost of transport, and the sine fits' (where measured)."""
    out: dict = {}
    for key in metrics.JOINT_KEYS + ("cost_of_transport_jpm",):
        vals = [e[key] for e in eps]
        out[f"{key}_mean"] = _mean_std(vals)[0]
        fin = [v for v in vals if np.isfinite(v)]
        if key.startswith("peak_"):
            out[f"{key}_max"] = max(fin) if fin else math.nan
    # the work and cost of transport also over the successful episodes only (like the paper's means)
    for key in ("work_j", "positive_work_j", "cost_of_transport_jpm"):
        out[f"{key}_mean_success"] = _mean_std(e[key] for e in succ)[0]
    if "r2_theta1" in eps[0]:
        thr = cfg.num("protocols.metrics.sine_r2_threshold")
        for key in ("r2_theta1", "r2_theta2", "saturation_theta1", "saturation_theta2"):
            out[f"{key}_mean"], out[f"{key}_std"] = _mean_std(e[key] for e in eps)
        out["biomimetic_rate"] = float(np.mean([e["r2_theta1"] >= thr and e["r2_theta2"] >= thr for e in eps]))
    return out


def _group_figures(eps: list[dict], task: str) -> dict:
    """Per group of the protocol (a sector, a scenario): success, arrival and clearances."""
    groups = {}
    for g in dict.fromkeys(e["group"] for e in eps):
        ge = [e for e in eps if e["group"] == g]
        kg = sum(e["success"] for e in ge)
        at = [e["arrival_time_s"] for e in ge if e["success"]]
        groups[g] = {"episodes": len(ge), "successes": kg, "success_rate": kg / len(ge),
                     "wilson_ci": list(stats.wilson(kg, len(ge))),
                     "collisions": sum(e["collision"] for e in ge),
                     "arrival_time_mean_s": _mean_std(at)[0], "arrival_time_std_s": _mean_std(at)[1],
                     "arrival_time_p50_s": float(np.percentile(at, 50)) if at else math.nan,
                     "arrival_time_p90_s": float(np.percentile(at, 90)) if at else math.nan,
                     "min_clearance_mean_m": _mean_std(e["min_clearance_m"] for e in ge)[0],
                     "min_com_clearance_mean_m": _mean_std(e["min_com_clearance_m"] for e in ge)[0]}
        if task == "station":
            groups[g]["stay_ratio_mean"] = _mean_std(e["stay_ratio"] for e in ge)[0]
    return groups
