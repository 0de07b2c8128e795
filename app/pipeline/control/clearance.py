"""The follower's clearance map: distance to the nearest obstacle, read from the map's pixels.

Nav2 keeps a path clear of walls with an inflated costmap. Here cells are exactly one body wide,
so the follower asks this map instead: how much room a point has, whether the straight line to
its lookahead point keeps the body off a wall, whether a turn has a wall on its outside (a room
corner to clean into), and how far to shift a waypoint off a wall where the floor allows.
"""

from __future__ import annotations

import math

import numpy as np

from app.maps import GridMap

Point = tuple[float, float]
"""A point in world metres (x, y)."""


class ClearanceMap:
    """Distance (m) from each map pixel to the nearest obstacle pixel: the follower's costmap.

    Nav2 keeps a path clear of walls with an inflated costmap; here cells are exactly one body
    wide, so a lookahead point is pulled back whenever the straight line to it would bring the
    body into a wall corner. In the open the follower still cuts corners as Nav2 does.
    """

    def __init__(self, grid: GridMap) -> None:
        from scipy.ndimage import distance_transform_edt

        self.resolution = grid.resolution
        self.origin = grid.origin
        self.height_px = grid.image_height_px
        free = np.asarray(grid.pixel_free, dtype=bool)
        # Distance between pixel centres minus half a pixel: distance to the obstacle's edge.
        dist = distance_transform_edt(free) * grid.resolution - grid.resolution / 2
        self.distance = np.where(free, dist, 0.0)
        self._shifted: dict[tuple[float, float], Point] = {}

    def at(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        px = np.floor((xs - self.origin[0]) / self.resolution).astype(int)
        py = np.floor(self.height_px - (ys - self.origin[1]) / self.resolution).astype(int)
        h, w = self.distance.shape
        inside = (px >= 0) & (px < w) & (py >= 0) & (py < h)
        out = np.zeros(px.shape)
        out[inside] = self.distance[py[inside], px[inside]]
        return out

    def keep_clear(self, point: Point, target: float, max_shift: float) -> Point:
        """`point` moved by at most `max_shift` (m) to gain clearance up to `target` (m).

        Nav2's planners keep paths off walls through the inflated costmap; a cell-centre path
        beside a wall has zero margin here (the body is one cell wide), and a rim scraping a
        wall is turned into it by friction. Shifting the waypoint a few centimetres into the
        free side fixes that where there is room and changes nothing in a tight corridor.
        """
        key = (round(point[0], 4), round(point[1], 4))
        cached = self._shifted.get(key)
        if cached is not None:
            return cached
        offsets = np.linspace(-max_shift, max_shift, 9)
        ox, oy = np.meshgrid(offsets, offsets)
        xs, ys = point[0] + ox.ravel(), point[1] + oy.ravel()
        clearance = np.minimum(self.at(xs, ys), target)
        # Prefer more clearance, then the smaller shift.
        score = clearance - 0.05 * np.hypot(ox.ravel(), oy.ravel())
        best = int(np.argmax(score))
        out = (float(xs[best]), float(ys[best]))
        self._shifted[key] = out
        return out

    def is_wall_corner(self, before: Point, at: Point, after: Point) -> bool:
        """Whether the turn at `at` has a wall on its outside (a room corner to clean into)."""
        ax, ay = at[0] - before[0], at[1] - before[1]
        bx, by = after[0] - at[0], after[1] - at[1]
        la, lb = math.hypot(ax, ay), math.hypot(bx, by)
        if la < 1e-9 or lb < 1e-9:
            return False
        ox, oy = ax / la - bx / lb, ay / la - by / lb
        lo = math.hypot(ox, oy)
        if lo < 1e-9:
            return False
        probe = 0.3
        px, py = at[0] + probe * ox / lo, at[1] + probe * oy / lo
        # Outside the turn there is no room for the body (walls, or a gap too narrow for it).
        return float(self.at(np.array([px]), np.array([py]))[0]) < 0.1

    def line_clear(self, a: Point, b: Point, clearance: float, skip: float) -> bool:
        """Whether every point of segment a-b farther than `skip` from a has `clearance`."""
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        if length <= skip:
            return True
        t = np.arange(skip, length + 1e-9, self.resolution / 2) / length
        xs = a[0] + t * (b[0] - a[0])
        ys = a[1] + t * (b[1] - a[1])
        return bool((self.at(xs, ys) >= clearance).all())
