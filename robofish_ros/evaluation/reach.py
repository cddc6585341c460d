r"""How long a straight swim to the target takes in a constant current, and whether it can be made at all.

A fish that swims at speed w through the water, in a uniform current c, toward a target at distance D
along the unit vector g (n: its left normal) goes fastest on the straight line (Zermelo's problem with a
uniform flow): it heads so that its water velocity cancels the current's cross component c_n = c . n
and makes good

    s = sqrt(w^2 - c_n^2) + c . g        (possible only when |c_n| <= w and s > 0),

so it needs (D - r_g) / s to enter the goal radius r_g. This is a lower bound on any real episode: the
fish also turns from its start heading and accelerates from rest. Pure functions.
"""

from __future__ import annotations

import math

from ..core import layout
#: the paper's straight-swimming speed (Table 2's arrival times rest on it; the model is calibrated to it)
NOMINAL_SPEED = 0.47


def straight_swim_time(start, target, current, speed: float, goal_radius: float = 0.0) -> float:
    """Seconds for a straight swim at ``speed`` (m/s through the water) from ``start`` (x, y, ...) to within
    ``goal_radius`` of ``target`` in the constant current of the row ``current`` (layout.CUR_*; kind none
    or constant); ``math.inf`` when the current's cross or head component is too strong for that speed."""
    if not (speed > 0 and math.isfinite(speed)):
        raise ValueError(f"speed must be a positive number of m/s, got {speed!r}")
    kind = int(current[layout.CUR_KIND])
    if kind not in (layout.CURRENT_NONE, layout.CURRENT_CONSTANT):
        raise ValueError(f"straight_swim_time: only still water or a constant current, got current kind {kind}")
    dx, dy = float(target[0]) - float(start[0]), float(target[1]) - float(start[1])
    distance = math.hypot(dx, dy)
    to_go = max(distance - goal_radius, 0.0)
    if to_go == 0.0:
        return 0.0
    gx, gy = dx / distance, dy / distance
    u = 0.0 if kind == layout.CURRENT_NONE else float(current[layout.CUR_SPEED])
    cx, cy = u * math.cos(current[layout.CUR_DIR]), u * math.sin(current[layout.CUR_DIR])
    along, across = cx * gx + cy * gy, -cx * gy + cy * gx
    if abs(across) > speed:
        return math.inf
    made_good = math.sqrt(speed * speed - across * across) + along
    return to_go / made_good if made_good > 0 else math.inf


def cross_component(start, target, current) -> tuple[float, float]:
    """(along, across) components of a constant current's velocity relative to the start-target line, m/s."""
    dx, dy = float(target[0]) - float(start[0]), float(target[1]) - float(start[1])
    d = math.hypot(dx, dy)
    gx, gy = dx / d, dy / d
    u = float(current[layout.CUR_SPEED]) if int(current[layout.CUR_KIND]) == layout.CURRENT_CONSTANT else 0.0
    cx, cy = u * math.cos(current[layout.CUR_DIR]), u * math.sin(current[layout.CUR_DIR])
    return cx * gx + cy * gy, -cx * gy + cy * gx
