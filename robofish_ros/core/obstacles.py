r"""Circles and (rotated) rectangles: exact signed distances, nearest directions and ray casts.

Batched over fish: circles ``(N, Kc, 3)`` = (cx, cy, r) and rectangles ``(N, Kr, 5)`` =
(cx, cy, w, h, angle) with boolean masks ``(N, K)`` for unused slots. Signed distance of a point
p is ``|p - c| - r`` for a circle and, for a rectangle in its own frame q = R(-a)(p - c) with
half sizes e, ``|max(|q| - e, 0)| + min(max_k(|q_k| - e_k), 0)``; negative inside.
"""

from __future__ import annotations

import numpy as np

BIG = 1e9


def used_slots(shapes, mask):
    """(shapes, mask) of only the slots some fish uses. An unused slot (padding) adds BIG or inf to a
    minimum that has the used slots in it, so every distance, direction and ray is the same without it;
    for a fish in a world of a few obstacles the padding was most of the work."""
    if mask.shape[1] == 0 or mask.all():
        return shapes, mask
    keep = mask.any(axis=0)
    return shapes[:, keep], mask[:, keep]


def _rect_frame(px, py, rects):
    """Point(s) in each rectangle's frame. px, py: (N, M); rects (N, K, 5) -> (N, M, K)."""
    cx, cy = rects[:, None, :, 0], rects[:, None, :, 1]
    ca, sa = np.cos(rects[:, None, :, 4]), np.sin(rects[:, None, :, 4])
    dx, dy = px[:, :, None] - cx, py[:, :, None] - cy
    return ca * dx + sa * dy, -sa * dx + ca * dy, ca, sa


def sdf_circles(px, py, circles, mask):
    """(N, M) points -> (N, M, Kc) signed distances (BIG where the slot is unused)."""
    d = np.hypot(px[:, :, None] - circles[:, None, :, 0], py[:, :, None] - circles[:, None, :, 1]) - circles[:, None, :, 2]
    return np.where(mask[:, None, :], d, BIG)


def sdf_rects(px, py, rects, mask):
    qx, qy, _, _ = _rect_frame(px, py, rects)
    ex, ey = 0.5 * rects[:, None, :, 2], 0.5 * rects[:, None, :, 3]
    dx, dy = np.abs(qx) - ex, np.abs(qy) - ey
    outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
    inside = np.minimum(np.maximum(dx, dy), 0.0)
    return np.where(mask[:, None, :], outside + inside, BIG)


def nearest_direction(px, py, circles, cmask, rects, rmask):
    """Per fish: (distance, unit vector from p toward the nearest surface point) for one point p (N,).

    Returns (d (N,), ux (N,), uy (N,)); d = BIG and u = 0 when there is no obstacle.
    """
    circles, cmask = used_slots(circles, cmask)
    rects, rmask = used_slots(rects, rmask)
    P = px[:, None], py[:, None]
    dc = sdf_circles(*P, circles, cmask)[:, 0, :]
    dr = sdf_rects(*P, rects, rmask)[:, 0, :]
    # circle: toward the centre
    vx_c = circles[:, :, 0] - px[:, None]
    vy_c = circles[:, :, 1] - py[:, None]
    # rectangle: from p to the clamped point, in world axes
    qx, qy, ca, sa = _rect_frame(*P, rects)
    qx, qy, ca, sa = qx[:, 0], qy[:, 0], ca[:, 0], sa[:, 0]
    ex, ey = 0.5 * rects[:, :, 2], 0.5 * rects[:, :, 3]
    kx, ky = np.clip(qx, -ex, ex) - qx, np.clip(qy, -ey, ey) - qy
    vx_r, vy_r = ca * kx - sa * ky, sa * kx + ca * ky
    d = np.concatenate([dc, dr], axis=1)
    vx = np.concatenate([vx_c, vx_r], axis=1)
    vy = np.concatenate([vy_c, vy_r], axis=1)
    n = d.shape[0]
    if d.shape[1] == 0:
        return np.full(n, BIG), np.zeros(n), np.zeros(n)
    k = np.argmin(d, axis=1)
    rows = np.arange(n)
    dmin, ux, uy = d[rows, k], vx[rows, k], vy[rows, k]
    norm = np.hypot(ux, uy)
    ok = (dmin < BIG) & (norm > 1e-12)
    ux = np.where(ok, ux / np.where(norm > 0, norm, 1.0), 0.0)
    uy = np.where(ok, uy / np.where(norm > 0, norm, 1.0), 0.0)
    return dmin, ux, uy


def raycast(ox, oy, angles, circles, cmask, rects, rmask, max_range):
    """Exact first-hit distance along each ray, capped at max_range.

    ox, oy: (N,) origins; angles: (N, B) world angles -> (N, B) distances. A ray starting
    inside an obstacle reads 0.
    """
    circles, cmask = used_slots(circles, cmask)
    rects, rmask = used_slots(rects, rmask)
    best = np.full(angles.shape, float(max_range))
    if not (circles.shape[1] or rects.shape[1]):  # open water: every ray reads the range
        return best
    dx, dy = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore", invalid="ignore"):
        if circles.shape[1]:
            fx = ox[:, None, None] - circles[:, None, :, 0]
            fy = oy[:, None, None] - circles[:, None, :, 1]
            b = fx * dx[:, :, None] + fy * dy[:, :, None]
            c = fx * fx + fy * fy - circles[:, None, :, 2] ** 2
            disc = b * b - c
            t = -b - np.sqrt(np.maximum(disc, 0.0))
            t = np.where(c <= 0.0, 0.0, t)
            hit = (disc >= 0.0) & (t >= 0.0) & cmask[:, None, :]
            best = np.minimum(best, np.where(hit, t, np.inf).min(axis=2))
        if rects.shape[1]:
            ca, sa = np.cos(rects[:, None, :, 4]), np.sin(rects[:, None, :, 4])
            rx = ox[:, None, None] - rects[:, None, :, 0]
            ry = oy[:, None, None] - rects[:, None, :, 1]
            qx, qy = ca * rx + sa * ry, -sa * rx + ca * ry
            ddx = ca * dx[:, :, None] + sa * dy[:, :, None]
            ddy = -sa * dx[:, :, None] + ca * dy[:, :, None]
            ex, ey = 0.5 * rects[:, None, :, 2], 0.5 * rects[:, None, :, 3]
            t1, t2 = (-ex - qx) / ddx, (ex - qx) / ddx
            t3, t4 = (-ey - qy) / ddy, (ey - qy) / ddy
            # a ray parallel to a slab: inside the slab -> no constraint, outside -> miss
            par_x = ddx == 0.0
            par_y = ddy == 0.0
            inx = np.abs(qx) <= ex
            iny = np.abs(qy) <= ey
            lo_x = np.where(par_x, np.where(inx, -np.inf, np.inf), np.minimum(t1, t2))
            hi_x = np.where(par_x, np.where(inx, np.inf, -np.inf), np.maximum(t1, t2))
            lo_y = np.where(par_y, np.where(iny, -np.inf, np.inf), np.minimum(t3, t4))
            hi_y = np.where(par_y, np.where(iny, np.inf, -np.inf), np.maximum(t3, t4))
            tmin = np.maximum(lo_x, lo_y)
            tmax = np.minimum(hi_x, hi_y)
            hit = (tmax >= np.maximum(tmin, 0.0)) & rmask[:, None, :]
            t = np.maximum(tmin, 0.0)
            best = np.minimum(best, np.where(hit, t, np.inf).min(axis=2))
    return best


def pass_extent(circles, rects):
    """Half-extent of each obstacle along any direction bound (radius / half-diagonal)."""
    return circles[:, :, 2], 0.5 * np.hypot(rects[:, :, 2], rects[:, :, 3])
