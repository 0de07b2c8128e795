"""The progress checker: the robot is meant to be moving and is not, for a cause nobody listed.

As Nav2's progress checker: while a motion goal is active, the robot must get `required_m` away
from a reference pose within `window_s`; each time it does, the reference moves to where it is.
It judges from the robot's own pose estimate only. Every other detector watches one known cause
(a ridge, a cable, a flip, a stranding); this one fires for whatever is left, an object the map
does not show, a wheel caught on something, and names the cells the robot was trying to enter:
the probe points ahead of its front along its heading, first cell that is not its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.geometry import ROBOT_RADIUS_M
from app.maps import Cell, GridMap
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.floor import WallProximity
from app.pipeline.robot_io import Pose2D

PROGRESS_WINDOW_S = 10.0
"""Nav2's default `movement_time_allowance`."""
REQUIRED_PROGRESS_M = 0.10
"""Nav2 requires 0.5 m; a vacuum's goals are single cells (0.35 m), so a tenth of a metre."""
WALL_CONTACT_M = 0.02
"""A point of the front half of the rim this close to a wall of the robot's map: the robot is
pressed against a wall it knows (the follower arcing into one near a goal), which explains the
stall; no cell of the map is to blame, so none is named."""
PROBE_AHEAD_M = 0.05
"""The first probe point lies this far beyond the front of the body; the second half a cell
further, for a robot standing near the back of its cell."""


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
        return Detection(
            cause=self.cause,
            cells=self.blocking_cells(obs),
            evidence={
                "rule": "no_progress",
                "progress_m": round(moved, 3),
                "window_s": self.window_s,
                "wheel_travel_m": round(travel - ref.travel, 3),
                "bumper": obs.contacts.bumper,
            },
            sim_time=obs.sim_time,
            tick=obs.tick,
            robot_cell=obs.cell,
        )

    def blocking_cells(self, obs: Observation) -> tuple[Cell, ...]:
        """The floor cell ahead of the robot's front (the one it was trying to enter), or none
        when the probe meets a wall or leaves the map."""
        grid, pose = self.grid, obs.pose
        if grid is None or self._against_a_wall(pose):
            return ()
        near = self.radius_m + PROBE_AHEAD_M
        for ahead in (near, near + grid.cell_size / 2):
            x = pose.x + ahead * math.cos(pose.yaw)
            y = pose.y + ahead * math.sin(pose.yaw)
            cell = grid.world_to_cell(x, y)
            if cell == obs.cell:
                continue
            if grid.is_reachable(cell) and cell != tuple(grid.dock):
                return (cell,)
            return ()
        return ()

    def _against_a_wall(self, pose: Pose2D) -> bool:
        assert self.grid is not None
        if self._walls is None or self._walls.grid is not self.grid:
            self._walls = WallProximity(self.grid, WALL_CONTACT_M)
        angles = pose.yaw + np.radians(np.arange(-90, 91, 15))
        rim = np.column_stack(
            [pose.x + self.radius_m * np.cos(angles), pose.y + self.radius_m * np.sin(angles)]
        )
        return bool(self._walls.near(rim).any())

    def reset(self) -> None:
        self._ref = None
