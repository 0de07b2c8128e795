"""Checking a cable sweep's outcome by sensing, as the sweep ends.

When the last pass of a sweep has backed off, the cable lies just ahead of the robot's front,
inside the forward floor array's view (0.05-0.35 m ahead). One sweep of the array says where
it is now: raised points (the ridge sensor's rule) in cells the sweep was to free (the lane:
the cells the cable was detected in and is not expected to lie in any more) mean it has not
been pushed far enough. A robot without the array (the oracle mode reads no floor scan) cannot
check, and says so.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.maps import Cell, GridMap
from app.pipeline.detection.base import Observation
from app.pipeline.detection.floor import FloorProfile, WallProximity
from app.pipeline.detection.ridges import RidgeSensor


@dataclass(frozen=True)
class SweepCheck:
    """What one look at the floor ahead said about a finished sweep."""

    sensed: bool
    """The floor array was read (False: no array, nothing could be checked)."""
    cable_cells: frozenset[Cell] = frozenset()
    """Cells raised points ahead fall in: where the cable was seen now."""
    in_lane: frozenset[Cell] = frozenset()
    """Those of them the sweep was to free."""

    @property
    def cleared(self) -> bool | None:
        """True: the cable was not seen on the lane; False: it was; None: not checked."""
        return None if not self.sensed else not self.in_lane

    def to_dict(self) -> dict[str, object]:
        return {
            "sensed": self.sensed,
            "cleared": self.cleared,
            "cable_cells": [list(c) for c in sorted(self.cable_cells)],
            "in_lane": [list(c) for c in sorted(self.in_lane)],
        }


class SweepChecker:
    """Reads the floor array's sweep of one observation for a cable's raised points."""

    def __init__(self, grid: GridMap) -> None:
        self.grid = grid
        self.walls = WallProximity(grid)

    def check(self, obs: Observation, lane: frozenset[Cell]) -> SweepCheck:
        scan = obs.floor_scan
        if scan is None:
            return SweepCheck(sensed=False)
        profile = FloorProfile.read(scan, obs.pose, obs.imu.quat, self.walls)
        cells: set[Cell] = set()
        for group in RidgeSensor.raised_groups(profile):
            for x, y in group[:, :2]:
                cell = self.grid.world_to_cell(float(x), float(y))
                if self.grid.in_bounds(cell):
                    cells.add(cell)
        found = frozenset(cells)
        return SweepCheck(sensed=True, cable_cells=found, in_lane=found & lane)
