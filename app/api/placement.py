"""Where an anomaly goes: checking cells a user clicked, and choosing cells when they did not.

Pure functions of the map and the robot's remaining route, so the service can reject a bad
request before anything reaches the run (a bad request never changes the run), and so the
automatic placement is testable without a simulator:

- doorway: the first doorway the route enters, at least `min_ahead` cells ahead of the robot;
- cable: a straight run of cells across the route, a few cells ahead, on a straight stretch of
  the route (so the robot meets it head-on, as it would a cable lying across a room).

Every check raises `InvalidInput` naming the request field at fault.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from app.api.errors import InvalidInput
from app.maps import Cell, Doorway, GridMap

CABLE_MIN_CELLS = 2
CABLE_MAX_CELLS = 10


@dataclass(frozen=True)
class Placement:
    """Cells chosen for an anomaly and a sentence saying why there."""

    cells: tuple[Cell, ...]
    reason: str
    doorway: Doorway | None = None


def check_cell(grid: GridMap, cell: Sequence[int], field: str) -> Cell:
    """A floor cell a user may put something on: inside the map, not a wall, not the dock."""
    r, c = int(cell[0]), int(cell[1])
    if not grid.in_bounds((r, c)):
        raise InvalidInput(
            f"{field}: cell [{r}, {c}] is outside the map ({grid.rows} rows x {grid.cols} cols)",
            field=field,
        )
    if not grid.free[r, c]:
        raise InvalidInput(f"{field}: cell [{r}, {c}] is inside a wall", field=field)
    if not grid.reachable[r, c]:
        raise InvalidInput(f"{field}: cell [{r}, {c}] cannot be reached from the dock", field=field)
    if (r, c) == tuple(grid.dock):
        raise InvalidInput(f"{field}: cell [{r}, {c}] is the dock", field=field)
    return (r, c)


def doorway_at(grid: GridMap, doorways: Sequence[Doorway], cell: Sequence[int]) -> Placement:
    """The threshold for a clicked doorway cell."""
    target = check_cell(grid, cell, "cell")
    for door in doorways:
        if target in door.cells:
            if grid.dock in door.cells:
                raise InvalidInput(
                    f"cell: the doorway of {list(target)} holds the dock", field="cell"
                )
            return Placement(door.cells, f"doorway at {list(target)}", door)
    raise InvalidInput(f"cell: cell {list(target)} is not a doorway cell", field="cell")


def cable_between(grid: GridMap, start: Sequence[int], end: Sequence[int]) -> Placement:
    """The cells of a straight cable from `start` to `end`, both included."""
    a = check_cell(grid, start, "start")
    b = check_cell(grid, end, "end")
    if a[0] != b[0] and a[1] != b[1]:
        raise InvalidInput(
            f"end: a cable lies along one row or one column; {list(a)} to {list(b)} is diagonal",
            field="end",
        )
    if a == b:
        raise InvalidInput("end: a cable needs two different cells", field="end")
    cells = _straight(a, b)
    if len(cells) > CABLE_MAX_CELLS:
        raise InvalidInput(
            f"end: a cable covers at most {CABLE_MAX_CELLS} cells, {len(cells)} asked",
            field="end",
        )
    for cell in cells[1:-1]:
        check_cell(grid, cell, "end")  # a run through a wall names the end the user chose
    return Placement(tuple(cells), f"cable from {list(a)} to {list(b)}")


def _straight(a: Cell, b: Cell) -> list[Cell]:
    dr = (b[0] > a[0]) - (b[0] < a[0])
    dc = (b[1] > a[1]) - (b[1] < a[1])
    n = max(abs(b[0] - a[0]), abs(b[1] - a[1]))
    return [(a[0] + dr * i, a[1] + dc * i) for i in range(n + 1)]


def next_doorway(
    grid: GridMap, doorways: Sequence[Doorway], route: Sequence[Cell], *, min_ahead: int = 2
) -> Placement:
    """The first doorway the remaining `route` (robot's cell first) enters `min_ahead` or more
    cells ahead; raises InvalidInput (field "type") when the route crosses none.

    A doorway next to one of the route's first `min_ahead` cells is skipped even when the route
    comes back to it later (a coverage route sweeps a two-cell door lane by lane): its threshold
    would lie under the robot.
    """
    near = route[:min_ahead]

    def touches_robot(door: Doorway) -> bool:
        return any(
            abs(a[0] - b[0]) <= 1 and abs(a[1] - b[1]) <= 1 for a in door.cells for b in near
        )

    usable = [d for d in doorways if grid.dock not in d.cells and not touches_robot(d)]
    for i, cell in enumerate(route):
        if i < min_ahead:
            continue
        for door in usable:
            if cell in door.cells:
                return Placement(
                    door.cells, f"next doorway on the route, {i} cells ahead at {list(cell)}", door
                )
    raise InvalidInput(
        "type: the robot's remaining route crosses no doorway; give a doorway cell in 'cell'",
        field="type",
    )


def cable_ahead(
    grid: GridMap,
    route: Sequence[Cell],
    *,
    robot_cell: Cell,
    first: int = 3,
    last: int = 8,
    half_length: int = 2,
) -> Placement:
    """A cable across the route between `first` and `last` cells ahead, on a straight stretch.

    The cable lies perpendicular to the route through the chosen cell and reaches up to
    `half_length` cells to each side (fewer where a wall or the dock is in the way).
    """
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
            return Placement(
                tuple(cells),
                f"cable across the route {i} cells ahead, from {list(cells[0])} "
                f"to {list(cells[-1])}",
            )
    raise InvalidInput(
        "type: no straight stretch of route a few cells ahead to lay a cable across; "
        "give 'start' and 'end' cells",
        field="type",
    )
