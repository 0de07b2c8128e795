"""The robot's footprint on the grid: the cell it has cleaned, the cells it is about to cover.

Two rules map the body's pose onto grid cells. A cell counts as cleaned once the robot's centre
passes near the cell's centre (`cell_centre_reached`): the executor's cleaned estimate, the
responders' expected cells and the runtime's coverage all use this one rule. And the executor
slows down while the body, now or a little ahead, overlaps a cell to keep clear
(`body_ahead_touches`).
"""

from __future__ import annotations

import math
from collections.abc import Collection

from app.geometry import ROBOT_RADIUS_M
from app.maps import Cell, GridMap
from app.pipeline.robot_io import Pose2D

CLEANED_RADIUS_FRACTION = 0.4
"""A cell counts as cleaned once the robot's centre passes within this fraction of a cell side
of the cell's centre: the centre then lies under the 0.35 m body, 3.5 cm or more inside its rim
(0.14 m at 0.35 m cells; the follower's corner cutting was measured to stay within 0.11 m)."""

CAUTION_AHEAD_M = 0.40
"""How far ahead of its centre (m) the footprint is checked for keep-clear cells: stopping
distance plus one control tick at cruise, and the body's radius."""


def cell_centre_reached(grid: GridMap, x: float, y: float) -> Cell | None:
    """The cell whose centre region (see CLEANED_RADIUS_FRACTION) holds point (x, y), if any."""
    cell = grid.world_to_cell(x, y)
    if not grid.in_bounds(cell):
        return None
    cx, cy = grid.cell_to_world(cell)
    limit = CLEANED_RADIUS_FRACTION * grid.cell_size
    if (x - cx) ** 2 + (y - cy) ** 2 <= limit * limit:
        return cell
    return None


def body_ahead_touches(grid: GridMap, pose: Pose2D, cells: Collection[Cell]) -> bool:
    """Whether the body at `pose`, now or up to CAUTION_AHEAD_M ahead, overlaps one of `cells`.

    Sampled along the heading: the centre line and both sides of the body, and its front rim.
    """
    cos_y, sin_y = math.cos(pose.yaw), math.sin(pose.yaw)
    radius = ROBOT_RADIUS_M
    for ahead in (0.0, 0.1, 0.2, 0.3, CAUTION_AHEAD_M - radius):
        for side in (-radius, 0.0, radius):
            x = pose.x + cos_y * ahead - sin_y * side
            y = pose.y + sin_y * ahead + cos_y * side
            if grid.world_to_cell(x, y) in cells:
                return True
        # The front rim.
        x = pose.x + cos_y * (ahead + radius)
        y = pose.y + sin_y * (ahead + radius)
        if grid.world_to_cell(x, y) in cells:
            return True
    return False
