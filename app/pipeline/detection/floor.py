"""Floor profile: the forward ranging array's rays as world points, and which of them to trust.

A `FloorScan` holds body-frame rays and their ranges. `floor_points` turns them into world
points with the localisation pose (position and heading) and the IMU's attitude (roll and
pitch), the body origin taken at its nominal height above the floor, so a point's z is its
height above the floor in the world, not in the robot's frame: pitch from accelerating or
riding onto a ridge tips the robot's frame, and uncompensated it fakes ridges of +-25 mm on the
landed sim. `WallProximity` drops points near the robot's own map walls, where a ray climbing a
wall face reads exactly like a ridge for several samples. `FloorProfile` is one sweep read that
way, with which rays are floor neighbours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.maps import GridMap
from app.pipeline.robot_io import BODY_ORIGIN_HEIGHT_M, FloorScan, LidarScan, Pose2D

WALL_CLEARANCE_M = 0.05
"""A point this close to a map wall pixel is not trusted: the rule measured on the landed sim
(DESIGN.md section 4), where without it walls gave false ridge alarms all through coverage,
because for several samples a ray hitting a wall face reads exactly like a ridge."""

OBSTACLE_CLEARANCE_M = 0.06
"""A point this close (horizontally) to a lidar return off the map's walls is not trusted: a
ray of the floor array climbing the face of an object the map does not show (a box) reads as a
ridge on the far row for half a second before it reads tall, and the lidar, at body height,
sees the face while a 2 cm ridge stays below it."""

LIDAR_WALL_CLEARANCE_M = 0.08
"""A lidar return this close to a map wall is the wall (the lidar's noise, the pose error and
the scan's age on a moving robot put wall returns a few centimetres off the map's walls)."""

NEIGHBOUR_SPACING_FACTOR = 1.5
"""Two consecutive rays are floor neighbours when their flat-floor landing points lie at most
this many times the array's typical consecutive spacing apart (a row break is far longer)."""


def attitude(quat: tuple[float, float, float, float]) -> np.ndarray:
    """The roll-and-pitch part of an orientation quaternion (w, x, y, z), as a 3x3 rotation.

    The heading is taken out (the rotation about world z that puts the body x axis's ground
    projection on world x), so that the pose's yaw, from localisation, supplies it instead.
    """
    w, x, y, z = quat
    norm = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    return _yaw_matrix(-math.atan2(rot[1, 0], rot[0, 0])) @ rot


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def floor_points(
    scan: FloorScan,
    pose: Pose2D,
    quat: tuple[float, float, float, float],
    *,
    body_height_m: float = BODY_ORIGIN_HEIGHT_M,
) -> np.ndarray:
    """World (x, y, z) of each ray's hit, (N, 3); NaN rows for rays that hit nothing.

    z is the height above the floor: the body origin is taken `body_height_m` above it.
    """
    rot = _yaw_matrix(pose.yaw) @ attitude(quat)
    body = scan.origins + scan.ranges[:, None] * scan.directions
    world = body @ rot.T + np.array([pose.x, pose.y, body_height_m])
    world[~(scan.ranges < scan.max_range)] = np.nan
    return world


def ray_neighbours(scan: FloorScan, *, body_height_m: float = BODY_ORIGIN_HEIGHT_M) -> np.ndarray:
    """(P, 2) index pairs (i, i + 1) of rays whose flat-floor landing points are neighbours.

    Only the layout matters (origins and directions): a ray lands on the flat floor where its
    body z reaches `-body_height_m`. Rays that never reach the floor have no neighbours.
    """
    dz = scan.directions[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dz < 0.0, (-body_height_m - scan.origins[:, 2]) / dz, np.nan)
    landing = scan.origins[:, :2] + t[:, None] * scan.directions[:, :2]
    gaps = np.linalg.norm(np.diff(landing, axis=0), axis=1)
    finite = np.isfinite(gaps)
    if not finite.any():
        return np.zeros((0, 2), dtype=int)
    limit = NEIGHBOUR_SPACING_FACTOR * float(np.median(gaps[finite]))
    first = np.flatnonzero(finite & (gaps <= limit))
    return np.column_stack([first, first + 1])


class WallProximity:
    """Which world points lie within `clearance_m` of an obstacle pixel of the robot's map.

    Points off the map count as near a wall (the map's edge is as far as the robot knows).
    """

    def __init__(self, grid: GridMap, clearance_m: float = WALL_CLEARANCE_M) -> None:
        self.grid = grid
        self.clearance_m = clearance_m
        reach = math.ceil(clearance_m / grid.resolution)
        offsets = np.arange(-reach, reach + 1)
        self._dcol, self._drow = (a.ravel() for a in np.meshgrid(offsets, offsets))

    def near(self, xy: np.ndarray) -> np.ndarray:
        """bool (M,): the point (x, y) is within the clearance of a wall pixel."""
        g = self.grid
        pts = np.asarray(xy, dtype=float).reshape(-1, 2)
        res, (ox, oy), height = g.resolution, g.origin, g.image_height_px
        col = np.floor((pts[:, 0] - ox) / res).astype(int)
        row = np.floor(height - (pts[:, 1] - oy) / res).astype(int)
        cols = col[:, None] + self._dcol[None, :]
        rows = row[:, None] + self._drow[None, :]
        h, w = g.pixel_free.shape
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        wall = np.ones(cols.shape, dtype=bool)
        wall[inside] = ~g.pixel_free[rows[inside], cols[inside]]
        # Distance from the point to each candidate pixel's square.
        x0 = ox + cols * res
        y0 = oy + (height - rows - 1) * res
        dx = np.maximum(np.maximum(x0 - pts[:, :1], pts[:, :1] - (x0 + res)), 0.0)
        dy = np.maximum(np.maximum(y0 - pts[:, 1:], pts[:, 1:] - (y0 + res)), 0.0)
        close = np.hypot(dx, dy) <= self.clearance_m
        return (wall & close).any(axis=1)


def unmapped_returns(scan: LidarScan, pose: Pose2D, walls: WallProximity) -> np.ndarray:
    """(M, 2) world points of the lidar's returns that are not the map's walls: objects the
    robot's map does not show. The scan is planar at body height, so the pose's heading and
    position place it (the robot's roll and pitch tip it by a centimetre at most)."""
    hit = scan.ranges < scan.max_range
    if not hit.any():
        return np.zeros((0, 2))
    angles = scan.angles[hit] + pose.yaw
    ranges = scan.ranges[hit]
    points = np.column_stack([pose.x + ranges * np.cos(angles), pose.y + ranges * np.sin(angles)])
    return points[~walls.near(points)]


@dataclass(frozen=True)
class FloorProfile:
    """One sweep of the floor array in the world: points, which to trust, who neighbours whom."""

    sim_time: float
    points: np.ndarray
    """(N, 3) world points (NaN where a ray hit nothing); z is the height above the floor."""
    usable: np.ndarray
    """(N,) bool: the ray hit something farther than the wall clearance from any map wall."""
    neighbours: np.ndarray
    """(P, 2) ray index pairs that are neighbours on the floor."""

    @classmethod
    def read(
        cls,
        scan: FloorScan,
        pose: Pose2D,
        quat: tuple[float, float, float, float],
        walls: WallProximity,
        *,
        body_height_m: float = BODY_ORIGIN_HEIGHT_M,
        obstacles: np.ndarray | None = None,
    ) -> FloorProfile:
        """`obstacles` are world points of objects the map does not show (`unmapped_returns`);
        floor points within `OBSTACLE_CLEARANCE_M` of one are not trusted."""
        points = floor_points(scan, pose, quat, body_height_m=body_height_m)
        hit = np.isfinite(points[:, 0])
        usable = hit.copy()
        if hit.any():
            usable[hit] = ~walls.near(points[hit, :2])
        if obstacles is not None and len(obstacles) and usable.any():
            xy = points[usable, :2]
            gap = np.linalg.norm(xy[:, None, :] - obstacles[None, :, :], axis=2).min(axis=1)
            usable[np.flatnonzero(usable)[gap <= OBSTACLE_CLEARANCE_M]] = False
        return cls(
            sim_time=scan.sim_time,
            points=points,
            usable=usable,
            neighbours=ray_neighbours(scan, body_height_m=body_height_m),
        )
