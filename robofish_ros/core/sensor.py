"""11-beam range sensor: beams evenly over the field of view ahead of the nose, exact ray casts.

Beam k points at psi + (-fov/2 + k fov/(B-1)): beam 0 looks right (starboard), the last left.
Readings get additive Gaussian noise from the caller's generator, are clipped to [0, range] and
rounded to float32: a reading is what ``sensor_msgs/LaserScan`` (float32 ranges) carries, so the
policy sees the same numbers in-process and behind the ROS range_sensor node.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import config as _config
from .obstacles import raycast


@dataclass(frozen=True)
class RangeSensor:
    beams: int
    fov: float  # rad
    max_range: float  # m
    noise_std: float  # m
    mount_forward: float  # m ahead of the CoM

    @classmethod
    def from_config(cls, cfg: _config.Config | None = None) -> "RangeSensor":
        c = cfg if cfg is not None else _config.default()
        beams = int(c.num("sensor.range_sensor.beams"))
        return cls(beams=beams, fov=math.radians(c.num("sensor.range_sensor.field_of_view")),
                   max_range=c.num("sensor.range_sensor.max_range"),
                   noise_std=c.num("sensor.range_sensor.noise_std"),
                   mount_forward=c.num("sensor.range_sensor.mount_forward"))

    @cached_property
    def offsets(self) -> np.ndarray:
        """The beams' angles from the heading, rad (computed once: a sensor node reads every period)."""
        out = np.linspace(-0.5 * self.fov, 0.5 * self.fov, self.beams)
        out.flags.writeable = False
        return out

    def origin(self, x, y, psi):
        return x + self.mount_forward * np.cos(psi), y + self.mount_forward * np.sin(psi)

    def true_ranges(self, x, y, psi, circles, cmask, rects, rmask) -> np.ndarray:
        ox, oy = self.origin(x, y, psi)
        return raycast(ox, oy, psi[:, None] + self.offsets[None, :], circles, cmask, rects, rmask, self.max_range)

    def read(self, x, y, psi, circles, cmask, rects, rmask, noise: np.ndarray | None) -> np.ndarray:
        """(N, B) ranges in m; ``noise`` is standard-normal (N, B) drawn by the caller, or None."""
        d = self.true_ranges(x, y, psi, circles, cmask, rects, rmask)
        if noise is not None and self.noise_std > 0.0:
            d = d + self.noise_std * noise
        return np.clip(d, 0.0, self.max_range).astype(np.float32).astype(np.float64)
