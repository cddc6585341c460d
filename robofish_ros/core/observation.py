r"""Task observations (paper eqs. 30-31) and episode events as pure functions of explicit inputs.

:class:`~robofish_ros.core.tasks.BatchTask` and the ROS ``policy`` / ``episode_manager`` nodes
call these same functions, so the graph and the in-process model observe identically. Arrays
have a leading batch axis (N fish).

Observation of the target and station tasks (eq. 30), each entry divided by its scale
(``config/tasks.yaml: observation``):

=====  =================  ===========================================  ======  ===============
index  constant           meaning                                       unit    scale
=====  =================  ===========================================  ======  ===============
0      OBS_U              surge velocity over ground (body frame)       m/s     speed_scale
1      OBS_V              sway velocity over ground (body frame)        m/s     speed_scale
2      OBS_R              yaw rate                                      rad/s   yaw_rate_scale
3      OBS_COS_PSI        cos psi                                       1       1
4      OBS_SIN_PSI        sin psi                                       1       1
5      OBS_COS_E          cos e_psi, e_psi = wrap(bearing - psi)        1       1
6      OBS_SIN_E          sin e_psi                                     1       1
7      OBS_DIST           distance to the target / station centre      m       distance_scale
8      OBS_F_HAT          tail-beat frequency estimate f_hat            Hz      frequency_scale
9      OBS_A_HAT          tail-tip amplitude estimate A_hat             m       amplitude_scale
10     OBS_YDOT           low-pass lateral tail-tip speed               m/s     speed_scale
11     OBS_LAMBDA_PREV    lambda_{k-1} / lambda_max (direct drive:      1       1
                          previous joint-1 command / joint limit)
=====  =================  ===========================================  ======  ===============

The obstacle task appends (eq. 31) 15 entries:

=======  ==============  ===========================================================  ====
12-22    OBS_BEAMS       11 beam ranges / max range (beam 0 starboard ... 10 port)     1
23       OBS_CLEARANCE   hull clearance capped at the range / range                    1
24       OBS_DELTA_LR    mean(left beams) - mean(right beams) (scaled ranges)          1
25       OBS_COS_E_OBS   cos of the shortest beam's bearing (pi when nothing seen)     1
26       OBS_SIN_E_OBS   sin of it                                                     1
=======  ==============  ===========================================================  ====

Finite ranges: every scaled entry is bounded by the physics (|u| < 2 m/s, ...); the Gymnasium
spaces declare [-inf, inf] only for the velocity and distance entries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import config as _config
from . import layout
from .dynamics import hull_points_body
from .obstacles import BIG, sdf_circles, sdf_rects, used_slots

(OBS_U, OBS_V, OBS_R, OBS_COS_PSI, OBS_SIN_PSI, OBS_COS_E, OBS_SIN_E, OBS_DIST, OBS_F_HAT, OBS_A_HAT,
 OBS_YDOT, OBS_LAMBDA_PREV) = range(12)
BASE_OBS_DIM = 12
OBS_BEAMS = 12
OBS_CLEARANCE, OBS_DELTA_LR, OBS_COS_E_OBS, OBS_SIN_E_OBS = 23, 24, 25, 26


def wrap(a):
    """Angle(s) into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class Scales:
    speed: float
    yaw_rate: float
    distance: float
    frequency: float
    amplitude: float

    @classmethod
    def from_config(cls, cfg: _config.Config | None = None) -> "Scales":
        c = cfg if cfg is not None else _config.default()
        o = "tasks.observation."
        return cls(*(c.num(o + k) for k in
                     ("speed_scale", "yaw_rate_scale", "distance_scale", "frequency_scale", "amplitude_scale")))


def target_geometry(x, y, psi, target):
    """Distance to the target and heading error e_psi = wrap(bearing - psi), each (N,)."""
    dx, dy = target[:, 0] - x, target[:, 1] - y
    return np.hypot(dx, dy), wrap(np.arctan2(dy, dx) - psi)


def base_observation(ground_velocity, r, psi, d, e, f_hat, a_hat, ydot, lam_slot, sc: Scales) -> np.ndarray:
    """Eq. 30 as float32 (N, 12). ground_velocity (N, 2) body frame over ground."""
    ug = ground_velocity
    obs = np.stack([ug[:, 0] / sc.speed, ug[:, 1] / sc.speed, r / sc.yaw_rate,
                    np.cos(psi), np.sin(psi), np.cos(e), np.sin(e), d / sc.distance,
                    f_hat / sc.frequency, a_hat / sc.amplitude, ydot / sc.speed, lam_slot], axis=1)
    return obs.astype(np.float32)


def obstacle_features(beams, clearance, offsets, max_range) -> np.ndarray:
    """Eq. 31's 15 extra entries as float32 (N, 15): scaled beams, clearance, Delta_LR, e_obs."""
    R = max_range
    b = beams / R
    n = beams.shape[1]
    half = n // 2
    d_lr = b[:, half + 1:].mean(axis=1) - b[:, :half].mean(axis=1)
    kmin = np.argmin(beams, axis=1)
    seen = beams[np.arange(beams.shape[0]), kmin] < R - 1e-9
    e_obs = np.where(seen, offsets[kmin], np.pi)
    return np.concatenate([b, np.stack([np.minimum(clearance, R) / R, d_lr, np.cos(e_obs), np.sin(e_obs)],
                                       axis=1)], axis=1).astype(np.float32)


def hull_points_world(x, y, psi, joints, P) -> np.ndarray:
    """World positions of nose, CoM, joint 1, joint 2 and tail tip: (N, 5, 2). joints (N, 2) rad."""
    body = hull_points_body(joints, P)
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    wx = x[:, None] + c * body[:, :, 0] - s * body[:, :, 1]
    wy = y[:, None] + s * body[:, :, 0] + c * body[:, :, 1]
    return np.stack([wx, wy], axis=-1)


def obstacle_sdf(px, py, circles, cmask, rects, rmask):
    """(N, M, K) signed distances from (N, M) points to every obstacle slot (BIG for empty slots)."""
    return np.concatenate([sdf_circles(px, py, circles, cmask), sdf_rects(px, py, rects, rmask)], axis=2)


def hull_clearance(x, y, psi, joints, circles, cmask, rects, rmask, P, half_width) -> np.ndarray:
    """Min signed distance of the hull points to any obstacle minus the half width, (N,); BIG if free."""
    if not (cmask.any() or rmask.any()):
        return np.full(len(x), BIG)
    h = hull_points_world(x, y, psi, joints, P)
    d = obstacle_sdf(h[:, :, 0], h[:, :, 1], *used_slots(circles, cmask), *used_slots(rects, rmask)).min(axis=(1, 2))
    return np.where(d < BIG / 2, d - half_width, BIG)


def com_clearance(x, y, circles, cmask, rects, rmask) -> np.ndarray:
    """Centre-of-mass clearance: signed distance of the CoM point to the nearest obstacle surface,
    (N,); BIG if free. The single-point reading of eq. 34's "clearance from p_k" (the hull
    clearance, :func:`hull_clearance`, is what decides collisions)."""
    if not (cmask.any() or rmask.any()):
        return np.full(len(x), BIG)
    d = obstacle_sdf(np.asarray(x, float)[:, None], np.asarray(y, float)[:, None], *used_slots(circles, cmask),
                     *used_slots(rects, rmask))
    return d.min(axis=(1, 2))


def episode_events(task: str, d, clearance, goal_radius: float, collision_clearance: float):
    """(success, collision) after a control step: success when d <= r_g (never for station keeping,
    which runs to its time limit), collision when the hull clearance <= d_coll (obstacle task)."""
    n = len(d)
    if task == "station":
        return np.zeros(n, bool), np.zeros(n, bool)
    success = d <= goal_radius
    collision = np.zeros(n, bool)
    if task == "obstacle":
        collision = clearance <= collision_clearance
        success = success & ~collision
    return success, collision


def episode_end(task: str, steps, max_steps, d, clearance, goal_radius: float, collision_clearance: float):
    """(success, collision, timeout) of episodes that have run ``steps`` control steps: the one
    end-of-episode rule of the tasks, the policy node and the episode manager.

    The end is checked after a step, never at the reset (``steps`` 0 ends nothing); success and
    collision as :func:`episode_events`; timeout when ``steps >= max_steps`` and neither came first
    (``max_steps`` None: no time limit, the open-ended episode of the node graph)."""
    steps = np.asarray(steps)
    stepped = np.broadcast_to(steps > 0, np.shape(d))
    success, collision = episode_events(task, d, clearance, goal_radius, collision_clearance)
    success, collision = success & stepped, collision & stepped
    timeout = np.zeros(np.shape(d), bool)
    if max_steps is not None:
        timeout = stepped & (steps >= max_steps) & ~success & ~collision
    return success, collision, timeout


OUTCOMES = ("collision", "success", "timeout")  # the order a single episode's end is named in


def outcome_of(success, collision, timeout, index: int = 0) -> str | None:
    """The name of episode ``index``'s end (``None``: still running)."""
    for name, hit in zip(OUTCOMES, (collision, success, timeout)):
        if hit[index]:
            return name
    return None


def lambda_slot(direct: bool, lam, cmd1, lam_max: float, servo_limit: float):
    """Entry 11: lambda_{k-1} / lambda_max, or in direct drive the previous joint-1 command / limit."""
    return cmd1 / servo_limit if direct else lam / max(lam_max, 1e-9)


def state_of(S):
    """Named views used by the observation: x, y, psi, r, y_dot_tail of a state batch."""
    return S[:, layout.X], S[:, layout.Y], S[:, layout.PSI], S[:, layout.R], S[:, layout.YDOT_LP]
