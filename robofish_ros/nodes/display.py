"""What the episode manager draws for a person watching (RViz, Foxglove): markers and paths.

Nothing here feeds back into the model. Every marker is in the shared ``world`` frame, so the
fish of several namespaces appear in one scene; a fish's markers carry its namespace in the
marker ``ns`` so a viewer can tell them apart.
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..core import observation as observation_functions

WORLD_FRAME = "world"
OBSTACLE_COLOR = ColorRGBA(r=0.5, g=0.5, b=0.55, a=0.9)


def obstacle_markers(scenario: dict, stamp, ns: str = "obstacles") -> MarkerArray:
    """The episode's obstacles (CYLINDER circles, CUBE rectangles) after a DELETEALL of the last ones."""
    clear = Marker(ns=ns, action=Marker.DELETEALL)
    out = [clear]
    for i, (cx, cy, r) in enumerate(scenario.get("circles", [])):
        m = Marker(ns=ns, id=i, type=Marker.CYLINDER, action=Marker.ADD, color=OBSTACLE_COLOR)
        m.pose.position.x, m.pose.position.y = float(cx), float(cy)
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = 2.0 * float(r)
        m.scale.z = 0.1
        out.append(m)
    for i, (cx, cy, w, h, ang) in enumerate(scenario.get("rects", [])):
        m = Marker(ns=ns, id=100 + i, type=Marker.CUBE, action=Marker.ADD, color=OBSTACLE_COLOR)
        m.pose.position.x, m.pose.position.y = float(cx), float(cy)
        m.pose.orientation.z, m.pose.orientation.w = math.sin(0.5 * ang), math.cos(0.5 * ang)
        m.scale.x, m.scale.y, m.scale.z = float(w), float(h), 0.1
        out.append(m)
    for m in out:
        m.header.frame_id = WORLD_FRAME
        m.header.stamp = stamp
    return MarkerArray(markers=out)


def pose_stamped(x: float, y: float, psi: float, stamp) -> PoseStamped:
    ps = PoseStamped()
    ps.header.frame_id = WORLD_FRAME
    ps.header.stamp = stamp
    ps.pose.position.x, ps.pose.position.y = float(x), float(y)
    ps.pose.orientation.z, ps.pose.orientation.w = math.sin(0.5 * psi), math.cos(0.5 * psi)
    return ps


class FishDisplay:
    """One fish's markers (body and tail, target, beams) and its path, built once per episode and
    updated in place every period (building and serializing a fresh MarkerArray costs ~0.5 ms in
    rclpy)."""

    def __init__(self, model, sensor, half_width: float, goal_radius: float, label: str = ""):
        self.model, self.sensor = model, sensor
        self.half_width, self.goal_radius = half_width, goal_radius
        self.prefix = f"{label}/" if label else ""
        self.path = Path()
        self.path.header.frame_id = WORLD_FRAME
        self.reset()

    def _marker(self, ns, kind, color, n_points=0) -> Marker:
        m = Marker(ns=self.prefix + ns, id=0, type=kind, action=Marker.ADD, color=color)
        m.header.frame_id = WORLD_FRAME
        m.pose.orientation.w = 1.0
        m.points = [Point() for _ in range(n_points)]
        return m

    def reset(self) -> None:
        """A new episode: fresh markers, an empty path."""
        body = self._marker("fish", Marker.LINE_STRIP, ColorRGBA(r=1.0, g=0.45, b=0.1, a=1.0), 4)
        body.scale.x = 2 * self.half_width
        target = self._marker("target", Marker.CYLINDER, ColorRGBA(r=0.1, g=0.8, b=0.2, a=0.8))
        target.scale.x = target.scale.y = 2 * self.goal_radius
        target.scale.z = 0.05
        beams = self._marker("beams", Marker.LINE_LIST, ColorRGBA(r=0.2, g=0.5, b=1.0, a=0.6), 2 * self.sensor.beams)
        beams.scale.x = 0.005
        self.markers = MarkerArray(markers=[body, target, beams])
        self.path.poses = []

    def update(self, pose, target, ranges, stamp) -> MarkerArray:
        """The markers at ``pose`` = (x, y, psi, joint angles) (arrays of one fish), the target
        (1, 2) and the scan's ranges of this period (or None)."""
        x, y, psi, joints = pose
        body, tgt, beams = self.markers.markers
        hull = observation_functions.hull_points_world(x, y, psi, joints, self.model.P)[0]  # nose, CoM, j1, j2, tip
        for pt, (px, py) in zip(body.points, hull[[0, 2, 3, 4]].tolist()):
            pt.x, pt.y = px, py
        tgt.pose.position.x, tgt.pose.position.y = (float(v) for v in np.asarray(target).reshape(-1)[:2])
        if ranges is not None:
            ox, oy = self.sensor.origin(x[0], y[0], psi[0])
            ang = psi[0] + self.sensor.offsets
            r = np.asarray(ranges, float)
            ends = np.stack([ox + r * np.cos(ang), oy + r * np.sin(ang)], axis=1).tolist()
            for j, (ex, ey) in enumerate(ends):
                a, b = beams.points[2 * j], beams.points[2 * j + 1]
                a.x, a.y = float(ox), float(oy)
                b.x, b.y = ex, ey
        for m in self.markers.markers:
            m.header.stamp = stamp
        return self.markers

    def add_to_path(self, pose, stamp) -> None:
        x, y, psi, _ = pose
        self.path.poses.append(pose_stamped(x[0], y[0], psi[0], stamp))
        self.path.header.stamp = stamp
