"""Cable: a loose flexible cable lying along a path of contiguous free cells.

The path geometry is pure; app/sim builds the `flexcomp` cable through it, and the cable then
moves with the physics (the robot pushes it), so its live vertices say where it is now.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from app.anomalies.base import (
    AnomalyEntry,
    AnomalyKind,
    Drawing,
    KindContext,
    Placement,
    PlacementError,
    PlacementRequest,
    check_floor_cell,
    check_request_cell,
)
from app.maps import Cell, GridMap, cells_along

CABLE_MIN_CELLS = 2
CABLE_MAX_CELLS = 10


@dataclass(frozen=True)
class Cable:
    """A loose cable lying through the centres of `cells` (contiguous 4-neighbours, 2-10 cells).

    20 mm thick by default like the dissertation's Gazebo cable: thinner cables slide under the
    1 cm belly clearance, so the robot's bevel cannot push them (docs/simulation.md).
    """

    kind: ClassVar[str] = "cable"

    cells: tuple[Cell, ...]
    diameter_m: float = 0.02
    mass_kg: float = 0.1
    friction: float = 0.6

    def __post_init__(self) -> None:
        object.__setattr__(self, "cells", tuple((int(r), int(c)) for r, c in self.cells))


def validate_cable(grid: GridMap, spec: Cable) -> None:
    what = "cable"
    cells = spec.cells
    if not 2 <= len(cells) <= 10:
        raise ValueError(f"{what}: needs 2-10 cells, got {len(cells)}")
    if len(set(cells)) != len(cells):
        raise ValueError(f"{what}: cells repeat: {list(cells)}")
    for cell in cells:
        check_floor_cell(grid, cell, what)
    for a, b in zip(cells, cells[1:], strict=False):
        if abs(a[0] - b[0]) + abs(a[1] - b[1]) != 1:
            raise ValueError(f"{what}: cells {a} and {b} are not 4-neighbours (not contiguous)")
    if not (0.004 <= spec.diameter_m <= 0.05):
        raise ValueError(f"{what}: diameter_m must be in [0.004, 0.05] m, got {spec.diameter_m}")
    if not spec.mass_kg > 0:
        raise ValueError(f"{what}: mass_kg must be > 0, got {spec.mass_kg}")
    if not spec.friction > 0:
        raise ValueError(f"{what}: friction must be > 0, got {spec.friction}")


def cable_polyline(grid: GridMap, cells: tuple[Cell, ...], *, end_reach: float = 0.4) -> np.ndarray:
    """(K, 2) world points through the cell centres, each end pushed `end_reach` cells further
    along its last segment so the cable covers its end cells."""
    points = np.asarray([grid.cell_to_world(cell) for cell in cells], dtype=float)
    reach = end_reach * grid.cell_size
    for end, inner in ((0, 1), (-1, -2)):
        direction = points[end] - points[inner]
        points[end] = points[end] + direction / np.linalg.norm(direction) * reach
    return points


class CableKind(AnomalyKind):
    """A cable through the given cells (2-10 contiguous 4-neighbours)."""

    name: ClassVar[str] = "cable"
    label: ClassVar[str] = "Cable"
    description: ClassVar[str] = "A loose cable lying along a straight run of cells"
    placement: ClassVar = "straight_run"
    cells_from: ClassVar = "reachable"
    max_cells: ClassVar[int] = CABLE_MAX_CELLS
    auto_place: ClassVar[bool] = True
    cause: ClassVar[str] = "cable"
    failure_label: ClassVar[str] = "stuck_on_cable"
    colour: ClassVar[str] = "#111111"
    cells_key: ClassVar[str | None] = "cells"
    removed_by_person: ClassVar[bool] = True

    def sim_spec(self, entry: AnomalyEntry, *, validate_on: GridMap | None = None) -> Cable:
        spec = Cable(cells=entry.cells)
        if validate_on is not None:
            validate_cable(validate_on, spec)
        return spec

    def current_cells(
        self, ctx: KindContext, entry: AnomalyEntry, vertices: Any | None
    ) -> tuple[Cell, ...]:
        cells = set(entry.cells)
        if vertices is not None:
            for x, y, _ in vertices:
                cells.add(ctx.grid.world_to_cell(float(x), float(y)))
        return tuple(sorted(cells))

    def oracle_cells(
        self, ctx: KindContext, entry: AnomalyEntry, vertices: Any | None
    ) -> tuple[Cell, ...]:
        if vertices is None:
            return entry.cells
        return tuple(sorted(cells_along(ctx.grid, vertices)))

    def place(self, ctx: KindContext, request: PlacementRequest) -> Placement:
        assert request.start is not None and request.end is not None
        grid = ctx.grid
        a = check_request_cell(grid, request.start, "start")
        b = check_request_cell(grid, request.end, "end")
        if a[0] != b[0] and a[1] != b[1]:
            raise PlacementError(
                f"end: a cable lies along one row or one column; {list(a)} to {list(b)} is "
                "diagonal",
                field="end",
            )
        if a == b:
            raise PlacementError("end: a cable needs two different cells", field="end")
        cells = straight_run(a, b)
        if len(cells) > CABLE_MAX_CELLS:
            raise PlacementError(
                f"end: a cable covers at most {CABLE_MAX_CELLS} cells, {len(cells)} asked",
                field="end",
            )
        for cell in cells[1:-1]:
            check_request_cell(grid, cell, "end")  # a run through a wall names the chosen end
        return Placement(
            AnomalyEntry.make(self.name, cells), tuple(cells), f"cable from {list(a)} to {list(b)}"
        )

    def place_on_route(
        self, ctx: KindContext, route: Sequence[Cell], *, at_s: float | None = None
    ) -> Placement:
        cells, index = cable_ahead(ctx.grid, route, robot_cell=route[0])
        return self._on_route(cells, index, at_s)

    def route_candidates(
        self, ctx: KindContext, route: Sequence[Cell], *, at_s: float | None = None
    ) -> Iterator[Placement]:
        found = False
        for cells, index in cables_ahead(ctx.grid, route, robot_cell=route[0]):
            found = True
            yield self._on_route(cells, index, at_s)
        if not found:
            raise _no_stretch_ahead()

    def _on_route(self, cells: tuple[Cell, ...], index: int, at_s: float | None) -> Placement:
        return Placement(
            AnomalyEntry.make(self.name, cells, at_s=at_s),
            cells,
            f"cable across the route {index} cells ahead, from {list(cells[0])} "
            f"to {list(cells[-1])}",
        )

    def drawing(self, active: Any) -> Drawing:
        vertices = getattr(active, "vertices", None)
        if vertices is None:
            return Drawing()
        return Drawing(polylines=(tuple((float(x), float(y), float(z)) for x, y, z in vertices),))


def straight_run(a: Cell, b: Cell) -> list[Cell]:
    """The cells from `a` to `b` along one row or column, both included."""
    dr = (b[0] > a[0]) - (b[0] < a[0])
    dc = (b[1] > a[1]) - (b[1] < a[1])
    n = max(abs(b[0] - a[0]), abs(b[1] - a[1]))
    return [(a[0] + dr * i, a[1] + dc * i) for i in range(n + 1)]


def cable_ahead(
    grid: GridMap,
    route: Sequence[Cell],
    *,
    robot_cell: Cell,
    first: int = 3,
    last: int = 8,
    half_length: int = 2,
) -> tuple[tuple[Cell, ...], int]:
    """A cable across the route between `first` and `last` cells ahead, on a straight stretch,
    and the route index it crosses.

    The cable lies perpendicular to the route through the chosen cell and reaches up to
    `half_length` cells to each side (fewer where a wall or the dock is in the way).
    """
    for cells, index in cables_ahead(
        grid, route, robot_cell=robot_cell, first=first, last=last, half_length=half_length
    ):
        return cells, index
    raise _no_stretch_ahead()


def cables_ahead(
    grid: GridMap,
    route: Sequence[Cell],
    *,
    robot_cell: Cell,
    first: int = 3,
    last: int = 8,
    half_length: int = 2,
) -> Iterator[tuple[tuple[Cell, ...], int]]:
    """Every cable `cable_ahead` could lay, nearest first."""
    blocked = {tuple(grid.dock), tuple(robot_cell)}
    for i in range(first, min(last, len(route) - 2) + 1):
        prev, cell, nxt = route[i - 1], route[i], route[i + 1]
        along = (cell[0] - prev[0], cell[1] - prev[1])
        if (nxt[0] - cell[0], nxt[1] - cell[1]) != along or abs(along[0]) + abs(along[1]) != 1:
            continue  # the route turns here: a cable at a corner is met at an angle
        across = (along[1], along[0])  # perpendicular in grid terms
        cells = [cell]
        for sign in (-1, 1):
            for k in range(1, half_length + 1):
                n = (cell[0] + sign * k * across[0], cell[1] + sign * k * across[1])
                if not grid.is_reachable(n) or n in blocked:
                    break
                if sign < 0:
                    cells.insert(0, n)
                else:
                    cells.append(n)
        if len(cells) >= CABLE_MIN_CELLS and cell not in blocked:
            yield tuple(cells), i


def _no_stretch_ahead() -> PlacementError:
    return PlacementError(
        "type: no straight stretch of route a few cells ahead to lay a cable across; "
        "give 'start' and 'end' cells",
        field="type",
    )


CABLE = CableKind()
