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
from . import wire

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
    """One fish's markers (body and tail, target, beams) and its path. The markers' geometry is held in
    arrays, updated in place every period and sent as the MarkerArray's CDR bytes
    (:func:`.wire.marker_cdr`): rclpy's conversion of a MarkerArray object of 26 points cost the
    episode manager more than anything else it does in a period. :meth:`message` builds the same
    MarkerArray as an object (what those bytes hold; tests compare the two)."""

    BODY_COLOR = (1.0, 0.45, 0.1, 1.0)
    TARGET_COLOR = (0.1, 0.8, 0.2, 0.8)
    BEAM_COLOR = (0.2, 0.5, 1.0, 0.6)
    BEAM_WIDTH = 0.005  # m
    TARGET_HEIGHT = 0.05  # m

    def __init__(self, model, sensor, half_width: float, goal_radius: float, label: str = ""):
        self.model, self.sensor = model, sensor
        self.half_width, self.goal_radius = half_width, goal_radius
        self.prefix = f"{label}/" if label else ""
        self.path = Path()
        self.path.header.frame_id = WORLD_FRAME
        self.reset()

    def reset(self) -> None:
        """A new episode: the markers' points at the origin, an empty path."""
        self.body = np.zeros((4, 3))  # nose, joint 1, joint 2, tail tip
        self.beams = np.zeros((2 * self.sensor.beams, 3))  # each beam's origin and end
        self.target = (0.0, 0.0)
        self.path.poses = []

    def _parts(self):
        """(ns, type, pose, scale, color, points) of each marker."""
        still = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
        d, r = 2 * self.half_width, self.goal_radius
        return ((self.prefix + "fish", Marker.LINE_STRIP, still, (d, 0.0, 0.0), self.BODY_COLOR, self.body),
                (self.prefix + "target", Marker.CYLINDER, (*self.target, 0.0, 0.0, 0.0, 0.0, 1.0),
                 (2 * r, 2 * r, self.TARGET_HEIGHT), self.TARGET_COLOR, None),
                (self.prefix + "beams", Marker.LINE_LIST, still, (self.BEAM_WIDTH, 0.0, 0.0), self.BEAM_COLOR,
                 self.beams))

    def update(self, pose, target, ranges, stamp) -> bytes:
        """The markers at ``pose`` = (x, y, psi, joint angles) (arrays of one fish), the target
        (1, 2) and the scan's ranges of this period (or None: the beams stay as they were), stamped
        ``stamp`` (builtin_interfaces/Time): the MarkerArray's CDR bytes."""
        x, y, psi, joints = pose
        hull = observation_functions.hull_points_world(x, y, psi, joints, self.model.P)[0]  # nose, CoM, j1, j2, tip
        self.body[:, :2] = hull[[0, 2, 3, 4]]
        self.target = tuple(float(v) for v in np.asarray(target).reshape(-1)[:2])
        if ranges is not None:
            ox, oy = self.sensor.origin(x[0], y[0], psi[0])
            ang = psi[0] + self.sensor.offsets
            r = np.asarray(ranges, float)
            self.beams[0::2, 0], self.beams[0::2, 1] = float(ox), float(oy)
            self.beams[1::2, 0], self.beams[1::2, 1] = ox + r * np.cos(ang), oy + r * np.sin(ang)
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        w = wire.CdrWriter().u32(3)
        for ns, kind, at, scale, color, points in self._parts():
            wire.marker_cdr(w, stamp_ns, WORLD_FRAME, ns, 0, kind, Marker.ADD, at, scale, color, points)
        return w.result()

    def message(self, stamp) -> MarkerArray:
        """The MarkerArray the last :meth:`update` sent, as a message object."""
        out = []
        for ns, kind, at, scale, color, points in self._parts():
            m = Marker(ns=ns, id=0, type=kind, action=Marker.ADD, color=ColorRGBA(r=color[0], g=color[1], b=color[2],
                                                                                   a=color[3]))
            m.header.frame_id, m.header.stamp = WORLD_FRAME, stamp
            p, q = m.pose.position, m.pose.orientation
            p.x, p.y, p.z, q.x, q.y, q.z, q.w = at
            m.scale.x, m.scale.y, m.scale.z = scale
            if points is not None:
                m.points = [Point(x=float(px), y=float(py), z=float(pz)) for px, py, pz in points]
            out.append(m)
        return MarkerArray(markers=out)

    def add_to_path(self, pose, stamp) -> None:
        x, y, psi, _ = pose
        self.path.poses.append(pose_stamped(x[0], y[0], psi[0], stamp))
        self.path.header.stamp = stamp
