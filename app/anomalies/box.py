"""Box: an object the map does not show, dropped on the floor, too heavy for the robot to push.

Nothing detects a box by name: the robot drives into it, its bumper presses and its pose stops
advancing, and the pipeline's progress checker (a cause no other detector knows) answers with
the generic recovery: back up, turn away, mark the cell blocked, replan around it. Only a person
can move it. app/sim builds it as a free body heavy enough that the drive wheels slip before it
slides, so it stays put because of the physics, not because of a flag.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from app.anomalies.base import (
    AnomalyEntry,
    FloorCellKind,
    KindContext,
    check_floor_cell,
    optional_number,
)
from app.maps import Cell, GridMap, find_doorways


@dataclass(frozen=True)
class Box:
    """A rigid box standing on the centre of `cell`: `size_m` square, `height_m` tall.

    25 kg on a 0.8 friction floor needs ~200 N to slide; the vacuum's drive wheels slip at a
    small fraction of that, so the robot cannot push it (docs/simulation.md).
    """

    kind: ClassVar[str] = "box"

    cell: Cell
    size_m: float = 0.22
    height_m: float = 0.30
    mass_kg: float = 25.0
    friction: float = 0.8

    def __post_init__(self) -> None:
        object.__setattr__(self, "cell", (int(self.cell[0]), int(self.cell[1])))


def validate_box(grid: GridMap, spec: Box) -> None:
    what = "box"
    check_floor_cell(grid, spec.cell, what)
    # A box wider than this would also block the neighbouring cells' lanes, which a one-cell
    # anomaly cannot report.
    widest = 0.75 * grid.cell_size
    if not 0.05 <= spec.size_m <= widest:
        raise ValueError(f"{what}: size_m must be in [0.05, {widest:.3f}] m, got {spec.size_m}")
    if not 0.05 <= spec.height_m <= 1.0:
        raise ValueError(f"{what}: height_m must be in [0.05, 1.0] m, got {spec.height_m}")
    if not spec.mass_kg > 0:
        raise ValueError(f"{what}: mass_kg must be > 0, got {spec.mass_kg}")
    if not spec.friction > 0:
        raise ValueError(f"{what}: friction must be > 0, got {spec.friction}")


def box_corners(x: float, y: float, yaw: float, half: float) -> np.ndarray:
    """(4, 2) world corners of a square of half size `half` centred at (x, y), turned by yaw."""
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[half, half], [-half, half], [-half, -half], [half, -half]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


class BoxKind(FloorCellKind):
    """A heavy box on one floor cell; the robot can only go around it."""

    name: ClassVar[str] = "box"
    label: ClassVar[str] = "Box"
    description: ClassVar[str] = "A heavy box the map does not show, too heavy for the robot"
    cause: ClassVar[str] = "no_progress"
    failure_label: ClassVar[str] = "stuck_on_object"
    colour: ClassVar[str] = "#92400e"
    placed_on: ClassVar[str] = "box on {cell}"
    placed_ahead: ClassVar[str] = "box on the route {index} cells ahead, on {cell}"
    none_ahead: ClassVar[str] = (
        "type: no cell a few cells ahead on the route to drop a box on; give 'cell'"
    )
    params: ClassVar[Mapping[str, str]] = {"size_m": "side of the square box, metres"}

    def parse_params(self, value: Mapping[str, Any], where: str) -> dict[str, Any]:
        size = optional_number(value.get("size_m"), f"{where}.size_m", positive=True)
        return {} if size is None else {"size_m": size}

    def sim_spec(self, entry: AnomalyEntry, *, validate_on: GridMap | None = None) -> Box:
        size = entry.param("size_m")
        spec = (
            Box(cell=self.one_cell(entry))
            if size is None
            else Box(self.one_cell(entry), size_m=size)
        )
        if validate_on is not None:
            validate_box(validate_on, spec)
        return spec

    def oracle_cells(
        self, ctx: KindContext, entry: AnomalyEntry, vertices: Any | None
    ) -> tuple[Cell, ...] | None:
        return None  # no oracle knows a box: only the progress checker finds it

    def current_cells(
        self, ctx: KindContext, entry: AnomalyEntry, vertices: Any | None
    ) -> tuple[Cell, ...]:
        if vertices is None:
            return entry.cells
        cells = {ctx.grid.world_to_cell(float(x), float(y)) for x, y, *_ in vertices}
        return tuple(sorted(cells))

    def cells_ahead(self, ctx: KindContext, route: Sequence[Cell]) -> Iterator[tuple[Cell, int]]:
        return boxes_ahead(ctx, route)


def boxes_ahead(
    ctx: KindContext, route: Sequence[Cell], *, first: int = 3, last: int = 8
) -> Iterator[tuple[Cell, int]]:
    """Route cells between `first` and `last` ahead where a box can stand, nearest first: not
    the dock, not the robot's cell, not in a doorway (a box there would close the door, which
    a one-cell obstacle cannot report as anything but cutting a room off)."""
    grid = ctx.grid
    doors = ctx.doorways or tuple(find_doorways(grid))
    door_cells = {cell for door in doors for cell in door.cells}
    excluded = {tuple(grid.dock), tuple(route[0])} if route else {tuple(grid.dock)}
    for i in range(first, min(last, len(route) - 1) + 1):
        cell = tuple(route[i])
        if cell in excluded or cell in door_cells or not grid.is_reachable(cell):
            continue
        yield (int(cell[0]), int(cell[1])), i


BOX = BoxKind()
