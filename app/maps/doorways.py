"""Doorways found on the cell layer: gaps of 1-3 free cells between two wall runs."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from app.maps.grid import _NEIGHBOUR_ORDER, Cell, GridMap

# ---------------------------------------------------------------------------------------------
# Doorways
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Doorway:
    """A door opening: a gap of 1-3 free cells between two wall runs, 1-2 cells deep."""

    cells: tuple[Cell, ...]
    passage: str
    """'vertical': travel up/down through a wall running left-right; 'horizontal': the other."""

    @property
    def width_cells(self) -> int:
        axis = 1 if self.passage == "vertical" else 0
        return len({cell[axis] for cell in self.cells})

    @property
    def depth_cells(self) -> int:
        axis = 0 if self.passage == "vertical" else 1
        return len({cell[axis] for cell in self.cells})


MAX_DOOR_WIDTH_CELLS = 3
MAX_DOOR_DEPTH_CELLS = 2
MIN_WALL_RUN_CELLS = 2


def _gap_runs(free: np.ndarray) -> list[tuple[int, int, int]]:
    """(row, c0, c1) runs of 1-3 free cells bounded by wall runs of >= 2 cells along the row."""
    rows, cols = free.shape
    runs = []
    w = MIN_WALL_RUN_CELLS
    for r in range(rows):
        c = 0
        while c < cols:
            if not free[r, c]:
                c += 1
                continue
            c0 = c
            while c < cols and free[r, c]:
                c += 1
            c1 = c - 1
            if (
                c1 - c0 + 1 <= MAX_DOOR_WIDTH_CELLS
                and c0 - w >= 0
                and c1 + w < cols
                and not free[r, c0 - w : c0].any()
                and not free[r, c1 + 1 : c1 + 1 + w].any()
            ):
                runs.append((r, c0, c1))
    return runs


def _find_vertical_passages(free: np.ndarray) -> list[tuple[Cell, ...]]:
    """Openings crossed by travelling up/down: row gaps with open floor above and below."""
    rows, _ = free.shape
    gaps = {(r, c0, c1) for r, c0, c1 in _gap_runs(free)}
    doors = []
    used: set[tuple[int, int, int]] = set()
    for r, c0, c1 in sorted(gaps):
        if (r, c0, c1) in used:
            continue
        depth_rows = [r]
        if (r + 1, c0, c1) in gaps and MAX_DOOR_DEPTH_CELLS >= 2:
            depth_rows.append(r + 1)
        top, bottom = depth_rows[0] - 1, depth_rows[-1] + 1
        if top < 0 or bottom >= rows:
            continue
        if not (free[top, c0 : c1 + 1].all() and free[bottom, c0 : c1 + 1].all()):
            continue
        # Open floor on each side means the cells beyond the gap are not themselves a gap.
        if (top, c0, c1) in gaps or (bottom, c0, c1) in gaps:
            continue
        for rr in depth_rows:
            used.add((rr, c0, c1))
        doors.append(tuple((rr, cc) for rr in depth_rows for cc in range(c0, c1 + 1)))
    return doors


def find_doorways(grid: GridMap) -> list[Doorway]:
    """Door openings of the reachable floor, sorted by their first cell.

    The dissertation marks 1-cell gaps between obstacles at 0.45 m cells; real doors of 0.7-0.9 m
    are two cells wide at 0.35 m, so this finds gaps of 1-3 cells between wall runs (>= 2 cells
    of wall on each side along the wall's line), 1-2 cells deep (a wall that straddles two cell
    rows), with open floor on both sides. A door joins two rooms: with the gap blocked, the way
    round from one side to the other is long or gone. A gap with a short way round (at most
    `MIN_DOOR_DETOUR_CELLS`) is a gap between furniture, shelves or a wall and a table, not a
    door (measured on the bundled maps: such gaps have ways round of 9-24 cells, doors 46 or
    more).
    """
    free = grid.reachable
    doors = [Doorway(cells, "vertical") for cells in _find_vertical_passages(free)]
    for cells in _find_vertical_passages(free.T):
        doors.append(Doorway(tuple((c, r) for r, c in cells), "horizontal"))
    doors = [d for d in doors if _way_round(free, d, MIN_DOOR_DETOUR_CELLS) is None]
    return sorted(doors, key=lambda d: min(d.cells))


MIN_DOOR_DETOUR_CELLS = 30
"""With a door blocked, the way round between its two sides is longer than this (10.5 m of
0.35 m cells) or there is none."""


def _way_round(free: np.ndarray, door: Doorway, limit: int) -> int | None:
    """Cells of the shortest way between the door's two sides with the door blocked, if <= limit."""
    rows = sorted({r for r, _ in door.cells})
    cols = sorted({c for _, c in door.cells})
    if door.passage == "vertical":
        start, goal = (rows[0] - 1, cols[0]), (rows[-1] + 1, cols[0])
    else:
        start, goal = (rows[0], cols[0] - 1), (rows[0], cols[-1] + 1)
    blocked = set(door.cells)
    n_rows, n_cols = free.shape
    dist = {start: 0}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        d = dist[cell]
        if cell == goal:
            return d
        if d >= limit:
            continue
        r, c = cell
        for dr, dc in _NEIGHBOUR_ORDER:
            n = (r + dr, c + dc)
            if (
                0 <= n[0] < n_rows
                and 0 <= n[1] < n_cols
                and free[n]
                and n not in blocked
                and n not in dist
            ):
                dist[n] = d + 1
                queue.append(n)
    return None


def doorway_of(grid: GridMap, cell: Cell, doorways: list[Doorway] | None = None) -> Doorway | None:
    """The doorway that contains `cell`, or None."""
    for door in doorways if doorways is not None else find_doorways(grid):
        if cell in door.cells:
            return door
    return None
