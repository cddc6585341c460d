"""State estimation for a fish the graph does not simulate (plant in the loop: docs/hardware.md).

A real fish reports what a lab can measure: its pose (motion capture, geometry_msgs/PoseStamped)
and its joints (the servos' ``joint_states``). The policy observes more: the body's velocities
and the tail filters f_hat, A_hat, y_dot_tail. This module makes those from the measurements,
ROS-free, so the plant interface node and the tests share it:

* :class:`PoseEstimator`: the body-frame velocity over ground (u, v) and the yaw rate r, by a
  least-squares line through the poses of the last ``window`` seconds, and the path length;
* :func:`tail_filters_update`: the tail filters of ``core.integrator.body_rhs`` (the same time
  constants, the same tail geometry) advanced over a joint sample by their exact solution for a
  held input, so a sample rate far below the model's RK4 stages stays stable.

A simulated fish's own filters integrate the same ODE within RK4; the two agree to the sampling
error (test/test_plant.py), not to the bit: a plant in the loop is not expected to equal lockstep.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from . import layout
from . import params
from .dynamics import tail_points, tip_lateral_velocity

def tail_filters_update(s: np.ndarray, th1: float, th2: float, dth1: float, dth2: float, dt: float,
                        P: np.ndarray) -> None:
    """In place on the filter entries of state s (``layout.FILTER_SIDE``): dt seconds with the measured joint angles
    and speeds (rad, rad/s) held. Each first-order filter x' = (u - x) / tau moves by the exact factor
    1 - exp(-dt / tau); the energy integral adds y_dot_lp^2 dt."""
    if not dt > 0.0:
        return
    ytip = tail_points(th1, th2, P)[5]
    vtip = tip_lateral_velocity(th1, th2, dth1, dth2, P)

    def gain(tau):
        return -math.expm1(-dt / tau)

    ge = gain(P[params.P_TAU_EST])
    dev = ytip - s[layout.TIP_MEAN]
    var, tipv = s[layout.TIP_VAR], s[layout.TIPV_SQ]
    s[layout.YDOT_LP] += gain(P[params.P_TAU_YDOT]) * (vtip - s[layout.YDOT_LP])
    s[layout.TIP_MEAN] += gain(P[params.P_TAU_MEAN]) * dev
    s[layout.TIP_VAR] += ge * (dev * dev - var)
    s[layout.TIPV_SQ] += ge * (vtip * vtip - tipv)
    s[layout.TIP_VAR2] += ge * (var - s[layout.TIP_VAR2])
    s[layout.TIPV_SQ2] += ge * (tipv - s[layout.TIPV_SQ2])
    s[layout.ENERGY] += s[layout.YDOT_LP] ** 2 * dt


class PoseEstimator:
    """Velocities from timed poses: ``add(t, x, y, psi)`` (t in s on any clock, psi in rad), then
    ``velocity()`` -> (u, v, r): body-frame velocity over ground (m/s) and yaw rate (rad/s) from a
    least-squares line through the poses of the last ``window`` s (at least two samples; zeros before).
    The heading is unwrapped across samples; ``path`` is the length of the polyline through them."""

    def __init__(self, window: float, jump_speed: float = math.inf):
        if not window > 0.0:
            raise ValueError(f"estimator window must be > 0 s, got {window!r}")
        self.window = float(window)
        #: m/s: a pose this far from the last one (a fish placed by hand, a tracker that swapped bodies)
        #: starts the estimate afresh instead of making a velocity of the jump
        self.jump_speed = float(jump_speed)
        self.jumps = 0
        self.samples: deque[tuple[float, float, float, float]] = deque()
        self.path = 0.0

    def clear(self) -> None:
        """No pose yet, no path (a new episode)."""
        self.samples.clear()
        self.path = 0.0

    def reset(self, t: float, x: float, y: float, psi: float) -> None:
        """Start afresh at this pose."""
        self.clear()
        self.samples.append((float(t), float(x), float(y), float(psi)))

    @property
    def last(self) -> tuple[float, float, float, float] | None:
        """(t, x, y, psi unwrapped) of the newest pose, or None."""
        return self.samples[-1] if self.samples else None

    def add(self, t: float, x: float, y: float, psi: float) -> bool:
        """Take a pose; a pose no newer than the last one is refused (False): a link that reorders."""
        if self.samples:
            t0, x0, y0, p0 = self.samples[-1]
            if not t > t0:
                return False
            step = math.hypot(x - x0, y - y0)
            if step > self.jump_speed * (t - t0):
                self.jumps += 1
                path = self.path
                self.reset(t, x, y, psi)
                self.path = path
                return True
            psi = p0 + math.remainder(psi - p0, 2.0 * math.pi)
            self.path += step
        self.samples.append((float(t), float(x), float(y), float(psi)))
        while len(self.samples) > 2 and self.samples[-1][0] - self.samples[0][0] > self.window:
            self.samples.popleft()
        return True

    def velocity(self) -> tuple[float, float, float]:
        if len(self.samples) < 2:
            return 0.0, 0.0, 0.0
        a = np.asarray(self.samples)
        t = a[:, 0] - a[:, 0].mean()
        den = float(t @ t)
        vx, vy, r = (float(t @ (a[:, i] - a[:, i].mean())) / den for i in (1, 2, 3))
        psi = a[-1, 3]
        c, s = math.cos(psi), math.sin(psi)
        return c * vx + s * vy, -s * vx + c * vy, r
