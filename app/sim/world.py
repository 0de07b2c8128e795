"""The static world built from a GridMap: floor, merged wall boxes, dock pad.

Walls come from the map's pixel layer (every pixel map_server does not call free is wall),
merged into few axis-aligned boxes by greedy rectangles: one box per pixel or cell steps 3-7x
slower (docs/simulation.md). Wall pixels farther than `keep_within` from any free pixel are
dropped, since the robot can never touch them (distance measured as the larger of the row and
column offsets, so "near" is a square neighbourhood).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from app.maps import Cell, GridMap
from app.sim import constants as names


@dataclass(frozen=True)
class WallBox:
    """An axis-aligned wall box: centre (x, y) and half sizes, metres; it stands on the floor."""

    x: float
    y: float
    half_x: float
    half_y: float
    height: float


def greedy_rectangles(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover the True pixels of `mask` with disjoint rectangles (row0, col0, row1, col1), ends
    exclusive: scan rows top-down, take the longest run from the first uncovered pixel, then
    grow it downwards while the whole run stays uncovered wall."""
    remaining = np.asarray(mask, dtype=bool).copy()
    rows = remaining.shape[0]
    rects = []
    for r in range(rows):
        row = remaining[r]
        while row.any():
            c0 = int(np.argmax(row))
            run_end = np.flatnonzero(~row[c0:])
            c1 = c0 + (int(run_end[0]) if run_end.size else row.size - c0)
            r1 = r + 1
            while r1 < rows and remaining[r1, c0:c1].all():
                r1 += 1
            remaining[r:r1, c0:c1] = False
            rects.append((r, c0, r1, c1))
    return rects


def near(mask: np.ndarray, reach: int) -> np.ndarray:
    """Pixels within `reach` rows and columns of a True pixel of `mask` (a square dilation),
    from a summed-area table so it costs O(pixels) whatever the reach."""
    rows, cols = mask.shape
    table = np.zeros((rows + 1, cols + 1), dtype=np.int64)
    table[1:, 1:] = np.cumsum(np.cumsum(mask, axis=0), axis=1)
    r = np.arange(rows)
    c = np.arange(cols)
    r0, r1 = np.clip(r - reach, 0, rows), np.clip(r + reach + 1, 0, rows)
    c0, c1 = np.clip(c - reach, 0, cols), np.clip(c + reach + 1, 0, cols)
    window = table[r1][:, c1] - table[r0][:, c1] - table[r1][:, c0] + table[r0][:, c0]
    return window > 0


def wall_boxes(grid: GridMap, *, height: float = 0.4, keep_within: float = 0.5) -> list[WallBox]:
    """The map's walls as merged boxes in world coordinates.

    The image is framed by one ring of wall pixels so a map whose free floor touches the image
    edge is still closed.
    """
    free = np.pad(np.asarray(grid.pixel_free, dtype=bool), 1, constant_values=False)
    res = grid.resolution
    wall = (~free) & near(free, math.ceil(keep_within / res) + 1)
    image_height = grid.pixel_free.shape[0]
    ox, oy = grid.origin
    boxes = []
    for r0, c0, r1, c1 in greedy_rectangles(wall):
        # Padded pixel (r, c) is image pixel (r - 1, c - 1).
        x0 = ox + (c0 - 1) * res
        x1 = ox + (c1 - 1) * res
        y_top = oy + (image_height - (r0 - 1)) * res
        y_bottom = oy + (image_height - (r1 - 1)) * res
        boxes.append(
            WallBox(
                x=(x0 + x1) / 2,
                y=(y_top + y_bottom) / 2,
                half_x=(x1 - x0) / 2,
                half_y=(y_top - y_bottom) / 2,
                height=height,
            )
        )
    return boxes


def add_world(spec: mujoco.MjSpec, grid: GridMap, boxes: list[WallBox]) -> None:
    """Add floor, walls and the dock pad (a visual-only decal) to `spec`'s world body."""
    lay_floor(spec, grid, {})
    for index, box in enumerate(boxes):
        spec.worldbody.add_geom(
            name=names.WALL_GEOM.format(index=index),
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[box.half_x, box.half_y, box.height / 2],
            pos=[box.x, box.y, box.height / 2],
            contype=names.COLLIDE_SOLID,
            conaffinity=names.COLLIDE_SOLID,
            group=names.GROUP_WORLD,
            rgba=[0.7, 0.7, 0.75, 1.0],
        )
    dock_x, dock_y = grid.cell_to_world(grid.dock)
    spec.worldbody.add_geom(
        name=names.DOCK_GEOM,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.18, 0.18, 0.0005],
        pos=[dock_x, dock_y, 0.0005],
        contype=0,
        conaffinity=0,
        group=names.GROUP_DECOR,
        rgba=[0.2, 0.6, 0.3, 1.0],
    )


FLOOR_MARGIN_CELLS = 3
"""How far the floor reaches beyond the map's cells (about a metre), as the plane's size did."""
TILE_DEPTH_M = 1.0
"""Floor tiles reach this far down, as deep as the deepest hole, so a hole has walls all the way
to its bottom and nothing can slide under the floor beside it."""


def lay_floor(spec: mujoco.MjSpec, grid: GridMap, holes: Mapping[Cell, float]) -> None:
    """(Re)lay the floor of `spec`: one plane without holes; with holes (cell -> depth, m) the
    floor is boxes around them, merged by greedy rectangles, and each hole has its own floor
    `depth` down.

    A plane has no holes (MuJoCo planes are infinite for collision), so the floor becomes solid
    boxes only where a hole needs it: a map without one keeps the plane its calibration was
    measured on.
    """
    for geom in list(spec.worldbody.geoms):
        if geom.name == names.FLOOR_GEOM or geom.name.startswith(
            (names.FLOOR_TILE_PREFIX, names.PIT_PREFIX)
        ):
            spec.delete(geom)
    floor = {
        "contype": names.COLLIDE_SOLID,
        "conaffinity": names.COLLIDE_SOLID,
        "group": names.GROUP_DECOR,
        "rgba": [0.82, 0.78, 0.7, 1.0],
    }
    if not holes:
        ox, oy = grid.origin
        width = grid.pixel_free.shape[1] * grid.resolution
        depth = grid.pixel_free.shape[0] * grid.resolution
        spec.worldbody.add_geom(
            name=names.FLOOR_GEOM,
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[width / 2 + 1.0, depth / 2 + 1.0, 0.1],
            pos=[ox + width / 2, oy + depth / 2, 0.0],
            **floor,
        )
        return
    m = FLOOR_MARGIN_CELLS
    solid = np.ones((grid.rows + 2 * m, grid.cols + 2 * m), dtype=bool)
    for r, c in holes:
        solid[r + m, c + m] = False
    half = grid.cell_size / 2
    for index, (r0, c0, r1, c1) in enumerate(greedy_rectangles(solid)):
        # Corners of the rectangle: the top-left cell's and the bottom-right cell's centres.
        x0, y0 = grid.cell_to_world((r0 - m, c0 - m))
        x1, y1 = grid.cell_to_world((r1 - 1 - m, c1 - 1 - m))
        spec.worldbody.add_geom(
            name=f"{names.FLOOR_TILE_PREFIX}{index}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[(x1 - x0) / 2 + half, abs(y0 - y1) / 2 + half, TILE_DEPTH_M / 2],
            pos=[(x0 + x1) / 2, (y0 + y1) / 2, -TILE_DEPTH_M / 2],
            **floor,
        )
    for index, (cell, hole_depth) in enumerate(sorted(holes.items())):
        x, y = grid.cell_to_world(cell)
        spec.worldbody.add_geom(
            name=f"{names.PIT_PREFIX}{index}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[half, half, 0.05],
            pos=[x, y, -hole_depth - 0.05],
            **{**floor, "rgba": [0.25, 0.22, 0.2, 1.0]},
        )
