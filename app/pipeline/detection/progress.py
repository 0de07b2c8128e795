"""The progress checker: the robot is meant to be moving and is not, for a cause nobody listed.

As Nav2's progress checker: while a motion goal is active, the robot must get `required_m` away
from a reference pose within `window_s`; each time it does, the reference moves to where it is.
It judges from the robot's own pose estimate only. Every other detector watches one known cause
(a ridge, a cable, a flip, a stranding); this one fires for whatever is left, an object the map
does not show, a wheel caught on something. It names the cells of what the robot presses
against only when its senses show something there: lidar returns in front of it that are not
the walls of its map (an object's face). Against a wall it knows, or with nothing seen, it names
no cell: the stall is real, but no cell of the floor is to blame.

One stall it can name: with the bumper pressed, no lidar return there and the floor array
reading something taller than a ridge just ahead, off the map's walls, the robot is against an
object too low for the lidar (`SEMI_STATIC_OBJECT`), which only a person can take away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.geometry import ROBOT_RADIUS_M, wrap_angle
from app.maps import Cell, GridMap
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.floor import (
    LIDAR_WALL_CLEARANCE_M,
    FloorProfile,
    WallProximity,
    unmapped_returns,
)

PROGRESS_WINDOW_S = 10.0
"""Nav2's default `movement_time_allowance`."""
REQUIRED_PROGRESS_M = 0.10
"""Nav2 requires 0.5 m; a vacuum's goals are single cells (0.35 m), so a tenth of a metre."""
OBJECT_REACH_M = 0.15
"""A lidar return off the map's walls within this distance of the rim, in front of the robot
(within `OBJECT_SECTOR_RAD` of the heading), is what it presses against."""
OBJECT_SECTOR_RAD = math.radians(60.0)
LOW_OBJECT_MIN_M = 0.030
"""Floor-array points above this (the top of the ridge band: cables and thresholds read at most
2 cm) in front of a pressed bumper are a low object's face or top."""
LOW_OBJECT_MIN_POINTS = 3
"""...when there are at least this many (one stray range is not an object)."""


@dataclass
class _Reference:
    time: float
    x: float
    y: float
    travel: float


@dataclass
class ProgressChecker:
    """Less than `required_m` of progress in `window_s` with a goal active (NO_PROGRESS).

    The clock runs only while `Observation.goal_active` is true (the runtime always says): a
    recovery's own motion, a wait for a person and a pause are not watched. After firing it
    starts a new window, so a robot still stuck fires again (the recovery's rule for "stuck
    twice in one place").
    """

    grid: GridMap | None = None
    """The robot's map, for naming the blocking cell; without one the detection has no cells."""
    window_s: float = PROGRESS_WINDOW_S
    required_m: float = REQUIRED_PROGRESS_M
    radius_m: float = ROBOT_RADIUS_M
    cause: Cause = field(default=Cause.NO_PROGRESS, init=False)
    _ref: _Reference | None = field(default=None, init=False, repr=False)
    _walls: WallProximity | None = field(default=None, init=False, repr=False)
    _floor_walls: WallProximity | None = field(default=None, init=False, repr=False)

    def detect(self, obs: Observation) -> Detection | None:
        # An observation that does not say (one built by hand for another detector's test)
        # has no goal the checker could hold the robot to.
        if not obs.goal_active:
            self._ref = None
            return None
        travel = 0.5 * (obs.odometry[0] + obs.odometry[1]) if obs.odometry is not None else 0.0
        ref = self._ref
        if ref is None or math.hypot(obs.pose.x - ref.x, obs.pose.y - ref.y) >= self.required_m:
            self._ref = _Reference(obs.sim_time, obs.pose.x, obs.pose.y, travel)
            return None
        if obs.sim_time - ref.time < self.window_s - 1e-9:
            return None
        moved = math.hypot(obs.pose.x - ref.x, obs.pose.y - ref.y)
        self._ref = _Reference(obs.sim_time, obs.pose.x, obs.pose.y, travel)
        cause, cells = self.cause, self.blocking_cells(obs)
        evidence: dict[str, object] = {
            "rule": "no_progress",
            "progress_m": round(moved, 3),
            "window_s": self.window_s,
            "wheel_travel_m": round(travel - ref.travel, 3),
            "bumper": obs.contacts.bumper,
        }
        if not cells and obs.contacts.bumper:
            low, height = self.low_object(obs)
            if low:
                cause, cells = Cause.SEMI_STATIC_OBJECT, low
                evidence.update(rule="low_object", floor_height_max_m=round(height, 4))
        return Detection(
            cause=cause,
            cells=cells,
            evidence=evidence,
            sim_time=obs.sim_time,
            tick=obs.tick,
            robot_cell=obs.cell,
        )

    def blocking_cells(self, obs: Observation) -> tuple[Cell, ...]:
        """The floor cells holding lidar returns off the map's walls just in front of the rim:
        the object the robot presses against, where it is sensed. None without a map or a scan
        (nothing to tell an object from a wall by)."""
        grid, scan, pose = self.grid, obs.lidar, obs.pose
        if grid is None or scan is None:
            return ()
        if self._walls is None or self._walls.grid is not grid:
            self._walls = WallProximity(grid, LIDAR_WALL_CLEARANCE_M)
        points = unmapped_returns(scan, pose, self._walls)
        if not len(points):
            return ()
        dx, dy = points[:, 0] - pose.x, points[:, 1] - pose.y
        ahead = np.abs(wrap_angle(np.arctan2(dy, dx) - pose.yaw)) <= OBJECT_SECTOR_RAD
        close = np.hypot(dx, dy) <= self.radius_m + OBJECT_REACH_M
        cells = {grid.world_to_cell(float(x), float(y)) for x, y in points[ahead & close]}
        floor = sorted(c for c in cells if grid.is_reachable(c) and c not in (obs.cell, grid.dock))
        return tuple(floor)

    def low_object(self, obs: Observation) -> tuple[tuple[Cell, ...], float]:
        """The floor cells where the floor array reads something taller than a ridge just in
        front of the rim, off the map's walls and away from lidar returns, and the tallest
        reading; nothing without a map or a floor scan."""
        grid, scan, pose = self.grid, obs.floor_scan, obs.pose
        if grid is None or scan is None:
            return (), 0.0
        if self._floor_walls is None or self._floor_walls.grid is not grid:
            self._floor_walls = WallProximity(grid)
        if self._walls is None or self._walls.grid is not grid:
            self._walls = WallProximity(grid, LIDAR_WALL_CLEARANCE_M)
        obstacles = None if obs.lidar is None else unmapped_returns(obs.lidar, pose, self._walls)
        profile = FloorProfile.read(
            scan, pose, obs.imu.quat, self._floor_walls, obstacles=obstacles
        )
        pts = profile.points
        with np.errstate(invalid="ignore"):
            tall = profile.usable & (pts[:, 2] > LOW_OBJECT_MIN_M)
        dx, dy = pts[:, 0] - pose.x, pts[:, 1] - pose.y
        with np.errstate(invalid="ignore"):
            ahead = np.abs(wrap_angle(np.arctan2(dy, dx) - pose.yaw)) <= OBJECT_SECTOR_RAD
            close = np.hypot(dx, dy) <= self.radius_m + OBJECT_REACH_M
        found = pts[tall & ahead & close]
        if len(found) < LOW_OBJECT_MIN_POINTS:
            return (), 0.0
        cells = {grid.world_to_cell(float(x), float(y)) for x, y, _ in found}
        floor = sorted(c for c in cells if grid.is_reachable(c) and c not in (obs.cell, grid.dock))
        return tuple(floor), float(found[:, 2].max())

    def reset(self) -> None:
        self._ref = None
