"""The followed path: a polyline with arc lengths, stop points and the robot's progress on it.

The path follower drives along a `PathTrack`: the robot's start and the goal's waypoints, with
the cusps (sharp reversals) where it must stop and turn, the wall corners it must pass close to
(so they get cleaned), and how far along the robot has got, which only ever increases.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from app.geometry import wrap_angle
from app.pipeline.control.clearance import Point


class PathTrack:
    """A polyline with arc lengths, cusps and the robot's monotone progress along it."""

    def __init__(
        self,
        start: Point,
        waypoints: Sequence[Point],
        cusp_angle: float,
        is_wall_corner: Callable[[Point, Point, Point], bool] | None = None,
    ) -> None:
        pts = [start, *waypoints]
        self.points = np.asarray(pts, dtype=float)
        seg = np.diff(self.points, axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.total = float(self.cum[-1])
        # Arc length of each waypoint (waypoint i is points[i + 1]).
        self.waypoint_s = self.cum[1:]
        # Stop points: cusps (sharp reversals) and the path end, as arc lengths, in order.
        stops: list[float] = []
        corners: list[float] = []
        for i in range(1, len(pts) - 1):
            a, b = seg[i - 1], seg[i]
            if self.seg_len[i - 1] < 1e-9 or self.seg_len[i] < 1e-9:
                continue
            turn = abs(wrap_angle(math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])))
            if turn > cusp_angle:
                stops.append(float(self.cum[i]))
            elif turn > 0.7 and is_wall_corner is not None:
                if is_wall_corner(pts[i - 1], pts[i], pts[i + 1]):
                    corners.append(float(self.cum[i]))
        stops.append(self.total)
        self.stops = stops
        self.stop_index = 0
        self.corners = corners
        """Turns into a wall corner: the robot must pass close to these (cleaning the corner)."""
        self.corner_index = 0
        self.s = 0.0
        self.seg_index = 0

    @property
    def next_stop(self) -> float:
        return self.stops[self.stop_index]

    @property
    def next_corner(self) -> float:
        return (
            self.corners[self.corner_index] if self.corner_index < len(self.corners) else math.inf
        )

    def point_at(self, s: float) -> Point:
        s = min(max(s, 0.0), self.total)
        i = int(np.searchsorted(self.cum, s, side="right")) - 1
        i = min(max(i, 0), len(self.seg_len) - 1)
        if self.seg_len[i] < 1e-12:
            return float(self.points[i, 0]), float(self.points[i, 1])
        t = (s - self.cum[i]) / self.seg_len[i]
        p = self.points[i] + t * (self.points[i + 1] - self.points[i])
        return float(p[0]), float(p[1])

    def project(self, x: float, y: float, window: float) -> None:
        """Advance `s` to the closest point within `window` metres ahead, never past a stop."""
        limit = min(self.s + window, self.next_stop, self.next_corner + 0.05)
        best_s, best_d2 = self.s, math.inf
        i = self.seg_index
        n = len(self.seg_len)
        while i < n and self.cum[i] <= limit:
            length = self.seg_len[i]
            p0 = self.points[i]
            if length > 1e-12:
                d = (self.points[i + 1] - p0) / length
                t = (x - p0[0]) * d[0] + (y - p0[1]) * d[1]
                t = min(max(t, 0.0), length)
                s_here = self.cum[i] + t
                if s_here > limit:
                    t = limit - self.cum[i]
                    s_here = limit
                if s_here >= self.s:
                    qx, qy = p0[0] + t * d[0], p0[1] + t * d[1]
                    d2 = (x - qx) ** 2 + (y - qy) ** 2
                    if d2 < best_d2:
                        best_s, best_d2 = s_here, d2
            i += 1
        self.s = max(self.s, best_s)
        self.seg_index = max(0, int(np.searchsorted(self.cum, self.s, side="right")) - 1)
        self.seg_index = min(self.seg_index, n - 1) if n else 0
