r"""Rewards (paper eqs. 32-35) and the obstacle task's event bookkeeping as pure functions.

:class:`~robofish_ros.core.tasks.BatchTask` calls these with its arrays; nothing here keeps
state. Where a term needs memory (the clearance of the previous step, which obstacles have been
passed), the state goes in as an argument and the new state comes out. Arrays have a leading
batch axis (N fish); obstacle slots are (N, K) with K = MAX_CIRCLES + MAX_RECTS, circles first
(:func:`obstacle_slots`).

The safety terms of eq. 33 that the paper names but does not define (SPEC 5), with c the hull
clearance (m, ``BIG`` when the fish has no obstacle) and weights/ranges from
``config/tasks.yaml: reward_obstacle``:

==========  ============================  =================================================================
term        function                      definition
==========  ============================  =================================================================
e_free      :func:`free_space_error`      heading error to d_free = g/|g| + sum_i beta / (max(sd_i, 0) + eps)^2
                                          (p - c_i)/|p - c_i| (eq. 34; sd_i: CoM signed distance to obstacle i)
e_obs       :func:`obstacle_bearing`      bearing of the nearest obstacle surface point from the CoM, minus psi
rho_k       :func:`proximity`             max(0, 1 - c / proximity_range)
eta_k       :func:`nearness`              max(0, 1 - c / near_range)^2
Dd_min+     :func:`clearance_recovery`    max(0, c_k - c_{k-1}) while c_k < proximity_range, else 0
C_k         :func:`safe_pass_events`      obstacle i falls behind the fish along the start-target line
                                          (s_fish > s_i + extent_i) for the first time, with the episode's
                                          minimum clearance > safe_pass_clearance; fires once per obstacle
collision   (observation.episode_events)  c <= collision_clearance, R_coll added by the task
==========  ============================  =================================================================
"""

from __future__ import annotations

import numpy as np

from .obstacles import nearest_direction, pass_extent
from .observation import obstacle_sdf, wrap


def target_reward(w, d_prev, d, e_psi, v_p, v, r, lam, lam_prev, ydot, success):
    """Eq. 32: w_d (d_{k-1} - d_k) + w_h cos e + w_v v_p - w_s v^2 - w_r r^2 - w_lambda lambda^2
    - w_dlambda (Delta lambda)^2 - w_e y_dot^2 - w_t + R_g I(d <= r_g)."""
    return (w["w_d"] * (d_prev - d) + w["w_h"] * np.cos(e_psi) + w["w_v"] * v_p - w["w_s"] * v ** 2
            - w["w_r"] * r ** 2 - w["w_lambda"] * lam ** 2 - w["w_dlambda"] * (lam - lam_prev) ** 2
            - w["w_e"] * ydot ** 2 - w["w_t"] + w["R_g"] * success)


def safety_reward(w, e_free, e_obs, rho, eta, recovery, safe_passes):
    """Eq. 33's additions (without the collision term): w_f cos e_free - w_0 max(cos e_obs, 0) rho
    - w_n eta + w_c Dd_min+ + R_cp C_k."""
    return (w["w_f"] * np.cos(e_free) - w["w_0"] * np.maximum(np.cos(e_obs), 0.0) * rho - w["w_n"] * eta
            + w["w_c"] * recovery + w["R_cp"] * safe_passes)


def station_reward(w, d_prev, d, inside, speed_sq, r, ydot):
    """Eq. 35: w_app (d_{k-1} - d_k) - w_dist d + w_st I(d <= r_sk) - w_v |v_ground|^2 - w_r r^2
    - w_e y_dot^2 - w_t."""
    return (w["w_app"] * (d_prev - d) - w["w_dist"] * d + w["w_st"] * inside - w["w_v"] * speed_sq
            - w["w_r"] * r ** 2 - w["w_e"] * ydot ** 2 - w["w_t"])


def world_velocity(psi, ground_velocity):
    """Body-frame velocity over ground (N, 2) -> world frame (vx, vy)."""
    c, s = np.cos(psi), np.sin(psi)
    ug = ground_velocity
    return c * ug[:, 0] - s * ug[:, 1], s * ug[:, 0] + c * ug[:, 1]


def progress_speed(vx, vy, gx, gy, d):
    """v_p of eq. 32: world velocity along the unit vector to the target (m/s); g = target - p, d = |g|."""
    return (vx * gx + vy * gy) / np.maximum(d, 1e-9)


def obstacle_slots(circles, cmask, rects, rmask):
    """Every obstacle slot, circles first: centres (N, K, 2), in-use mask (N, K), pass extent (N, K)
    (radius of a circle, half-diagonal of a rectangle)."""
    centres = np.concatenate([circles[:, :, :2], rects[:, :, :2]], axis=1)
    valid = np.concatenate([cmask, rmask], axis=1)
    extent = np.concatenate(pass_extent(circles, rects), axis=1)
    return centres, valid, extent


def free_space_error(x, y, psi, target, circles, cmask, rects, rmask, beta, eps):
    """e_free of eq. 34 (rad, wrapped): heading error to the goal direction plus the repulsion of
    every obstacle, beta / (max(sd, 0) + eps)^2 along the unit vector from its centre to the CoM."""
    gx, gy = target[:, 0] - x, target[:, 1] - y
    d = np.hypot(gx, gy)
    centres, valid, _ = obstacle_slots(circles, cmask, rects, rmask)
    sd = obstacle_sdf(x[:, None], y[:, None], circles, cmask, rects, rmask)[:, 0, :]
    rx, ry = x[:, None] - centres[:, :, 0], y[:, None] - centres[:, :, 1]
    rn = np.maximum(np.hypot(rx, ry), 1e-9)
    k = np.where(valid, beta / (np.maximum(sd, 0.0) + eps) ** 2 / rn, 0.0)
    fx = gx / np.maximum(d, 1e-9) + (k * rx).sum(axis=1)
    fy = gy / np.maximum(d, 1e-9) + (k * ry).sum(axis=1)
    return wrap(np.arctan2(fy, fx) - psi)


def obstacle_bearing(x, y, psi, circles, cmask, rects, rmask):
    """e_obs (rad, wrapped): bearing of the nearest obstacle surface point from the CoM relative to
    the heading; -psi wrapped when the fish has no obstacle (its terms then vanish with rho = 0)."""
    _, ux, uy = nearest_direction(x, y, circles, cmask, rects, rmask)
    return wrap(np.arctan2(uy, ux) - psi)


def proximity(clearance, proximity_range):
    """rho_k = max(0, 1 - c / proximity_range)."""
    return np.clip(1.0 - clearance / proximity_range, 0.0, None)


def nearness(clearance, near_range):
    """eta_k = max(0, 1 - c / near_range)^2."""
    return np.clip(1.0 - clearance / near_range, 0.0, None) ** 2


def clearance_recovery(clearance, clearance_prev, proximity_range):
    """(Dd_min+, new state): the clearance regained since the last step while within the proximity
    range, else 0; the state carried to the next step is this step's clearance."""
    recovery = np.where(clearance < proximity_range, np.maximum(clearance - clearance_prev, 0.0), 0.0)
    return recovery, clearance


def along_track(px, py, start, target):
    """Distance of points (N, ...) along the start -> target line from the start (m)."""
    g = target - start[:, :2]
    gn = np.maximum(np.hypot(g[:, 0], g[:, 1]), 1e-9)
    ux, uy = g[:, 0] / gn, g[:, 1] / gn
    shape = (-1,) + (1,) * (np.ndim(px) - 1)
    return (px - start[:, 0].reshape(shape)) * ux.reshape(shape) + (py - start[:, 1].reshape(shape)) * uy.reshape(shape)


def safe_pass_events(x, y, start, target, centres, valid, extent, passed, min_clearance, safe_clearance):
    """(C_k events (N, K) bool, new ``passed`` (N, K)).

    An obstacle is passed once its centre plus its extent falls behind the fish along the
    start-target line; the pass is safe when the episode's minimum clearance so far (this step
    included) exceeds ``safe_clearance``. Each obstacle is passed once: ``passed`` comes in as the
    state of the previous step and goes out with this step's passes added.
    """
    s_fish = along_track(x, y, start, target)
    s_obs = along_track(centres[:, :, 0], centres[:, :, 1], start, target)
    newly = valid & ~passed & (s_fish[:, None] > s_obs + extent)
    safe = newly & (min_clearance[:, None] > safe_clearance)
    return safe, passed | newly
