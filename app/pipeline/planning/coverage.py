"""Coverage planners: a grid route that visits every cell to clean and ends at the dock.

Two planners sit behind one interface, `plan_coverage(grid, start, cleaned, planner)`:

- ``dissertation``: the planner of the dissertation's section 4.2, kept faithful so the lab can
  reproduce it: from the current cell take the first unvisited neighbour in the fixed order up,
  right, down, left; when there is none, go by A* to the closest unvisited cell (BFS distance);
  when every cell is visited, go by A* back to the dock.
- ``matching``: a closed walk built from a maximum 2-matching of the grid (see
  `app.pipeline.planning.matching`), chosen because it is measured to stay within a few per cent
  of the lower bound on the number of moves while turning less than the dissertation's planner.

Moves are the dissertation's four primitives; row 0 is the top of the grid, so "up" decreases the
row. Plan quality figures (`coverage`, `overlap`) are separate functions so that every planner is
scored by the same code.
"""

from __future__ import annotations

import heapq
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from app.maps import Cell, GridMap
from app.pipeline.planning.matching import plan_matching

MOVE_DELTAS: dict[str, Cell] = {"up": (-1, 0), "right": (0, 1), "down": (1, 0), "left": (0, -1)}
"""The four primitives in the dissertation's fixed order (up, right, down, left)."""

_MOVE_OF_DELTA: dict[Cell, str] = {d: m for m, d in MOVE_DELTAS.items()}
_OPPOSITE = {"up": "down", "down": "up", "left": "right", "right": "left"}


@dataclass(frozen=True)
class CoveragePlan:
    """A coverage route: `cells` from the start to the dock inclusive, `moves` between them."""

    cells: list[Cell]
    moves: list[str]
    planner: str
    plan_ms: float
    dock: Cell | None = None
    """The cell the plan must end at; None means the start cell (a plan from the dock)."""

    @property
    def length(self) -> int:
        """Number of moves."""
        return len(self.moves)

    @property
    def turns(self) -> int:
        """90-degree turns between consecutive moves; a reversal counts as two."""
        return count_turns(self.moves)

    @property
    def returns_to_dock(self) -> bool:
        if not self.cells:
            return False
        dock = self.dock if self.dock is not None else self.cells[0]
        return self.cells[-1] == dock


def count_turns(moves: list[str]) -> int:
    """90-degree turns in a move sequence; a reversal (up then down) counts as two."""
    turns = 0
    for prev, move in zip(moves, moves[1:], strict=False):
        if move != prev:
            turns += 2 if move == _OPPOSITE[prev] else 1
    return turns


def moves_of(cells: list[Cell]) -> list[str]:
    """The moves that walk `cells`; ValueError if two consecutive cells are not 4-adjacent."""
    moves = []
    for (r0, c0), (r1, c1) in zip(cells, cells[1:], strict=False):
        move = _MOVE_OF_DELTA.get((r1 - r0, c1 - c0))
        if move is None:
            raise ValueError(f"cells {(r0, c0)} and {(r1, c1)} are not 4-adjacent")
        moves.append(move)
    return moves


# ---------------------------------------------------------------------------------------------
# Metrics
# ---------------------------------------------------------------------------------------------


def target_cells(grid: GridMap, cleaned: Iterable[Cell] = frozenset()) -> set[Cell]:
    """Reachable cells still to clean: the reachable cells not in `cleaned`."""
    cleaned_set = {(int(r), int(c)) for r, c in cleaned}
    return {(int(r), int(c)) for r, c in np.argwhere(grid.reachable)} - cleaned_set


def coverage(plan: CoveragePlan, grid: GridMap, cleaned: Iterable[Cell] = frozenset()) -> float:
    """Fraction of the target cells (reachable, not in `cleaned`) that lie on the plan's path."""
    targets = target_cells(grid, cleaned)
    if not targets:
        return 1.0
    return len(targets.intersection(plan.cells)) / len(targets)


def overlap(plan: CoveragePlan, grid: GridMap, cleaned: Iterable[Cell] = frozenset()) -> float:
    """Moves per cell to clean: moves / (target cells - 1); 1.0 is the bound for an open walk.

    Without `cleaned` the targets are all reachable cells, so this is moves / (reachable - 1). A
    closed walk on a grid has even length, so a closed tour over an odd number of cells is at
    least (cells + 1) / (cells - 1).
    """
    n = len(target_cells(grid, cleaned))
    return plan.length / max(1, n - 1)


# ---------------------------------------------------------------------------------------------
# Shortest paths
# ---------------------------------------------------------------------------------------------


def _check_reachable(grid: GridMap, cell: Cell, what: str) -> Cell:
    cell = (int(cell[0]), int(cell[1]))
    if not grid.is_reachable(cell):
        state = "outside the grid" if not grid.in_bounds(cell) else "not reachable from the dock"
        raise ValueError(f"{what} cell {cell} is {state} on map {grid.name!r}")
    return cell


def shortest_path(grid: GridMap, a: Cell, b: Cell) -> list[Cell]:
    """A* over reachable cells (4-connected, Manhattan heuristic); both ends included.

    Raises ValueError when either end is not a reachable cell.
    """
    a = _check_reachable(grid, a, "path start")
    b = _check_reachable(grid, b, "path goal")
    if a == b:
        return [a]
    reachable = grid.reachable
    rows, cols = reachable.shape
    br, bc = b
    g_cost = {a: 0}
    parent: dict[Cell, Cell] = {}
    # Ties on f are broken towards larger g (deeper nodes), which keeps A* on a straight line
    # in open rooms instead of widening the frontier; the counter makes the order total.
    counter = 0
    heap = [(abs(a[0] - br) + abs(a[1] - bc), 0, counter, a)]
    closed: set[Cell] = set()
    while heap:
        _, neg_g, _, cell = heapq.heappop(heap)
        if cell in closed:
            continue
        if cell == b:
            path = [b]
            while path[-1] != a:
                path.append(parent[path[-1]])
            path.reverse()
            return path
        closed.add(cell)
        g = -neg_g + 1
        r, c = cell
        for dr, dc in MOVE_DELTAS.values():
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols) or not reachable[nr, nc]:
                continue
            n = (nr, nc)
            if n in closed or g >= g_cost.get(n, 1 << 30):
                continue
            g_cost[n] = g
            parent[n] = cell
            counter += 1
            heapq.heappush(heap, (g + abs(nr - br) + abs(nc - bc), -g, counter, n))
    # Both ends are in the dock's component, so this is unreachable unless the grid is corrupt.
    raise ValueError(f"no path from {a} to {b} on map {grid.name!r}")


# ---------------------------------------------------------------------------------------------
# Planners
# ---------------------------------------------------------------------------------------------


def _closest_unvisited(grid: GridMap, start: Cell, visited: set[Cell]) -> Cell | None:
    """The unvisited reachable cell nearest to `start` by BFS (ties: first in up/right/down/left
    expansion order), or None when every reachable cell is visited."""
    reachable = grid.reachable
    rows, cols = reachable.shape
    seen = {start}
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        for dr, dc in MOVE_DELTAS.values():
            nr, nc = r + dr, c + dc
            n = (nr, nc)
            if 0 <= nr < rows and 0 <= nc < cols and reachable[nr, nc] and n not in seen:
                if n not in visited:
                    return n
                seen.add(n)
                queue.append(n)
    return None


def plan_dissertation(grid: GridMap, start: Cell, cleaned: frozenset[Cell]) -> list[Cell]:
    """The dissertation's planner (section 4.2); returns the cell path start .. dock."""
    reachable = grid.reachable
    rows, cols = reachable.shape
    remaining = len(target_cells(grid, cleaned) - {start})
    # Cells already cleaned count as visited; unreachable ones are never candidates at all.
    visited = set(cleaned) | {start}
    path = [start]
    current = start
    while remaining > 0:
        r, c = current
        step = None
        for dr, dc in MOVE_DELTAS.values():
            nr, nc = r + dr, c + dc
            if 0 <= nr < rows and 0 <= nc < cols and reachable[nr, nc] and (nr, nc) not in visited:
                step = (nr, nc)
                break
        if step is not None:
            leg = [current, step]
        else:
            goal = _closest_unvisited(grid, current, visited)
            if goal is None:
                break
            leg = shortest_path(grid, current, goal)
        for cell in leg[1:]:
            if cell not in visited:
                visited.add(cell)
                remaining -= 1
        path.extend(leg[1:])
        current = path[-1]
    path.extend(shortest_path(grid, current, grid.dock)[1:])
    return path


PlannerFn = Callable[[GridMap, Cell, frozenset[Cell]], list[Cell]]
"""A planner: (grid, start, cleaned) -> cell path from start to the dock."""

PLANNERS: dict[str, PlannerFn] = {
    "dissertation": plan_dissertation,
    "matching": plan_matching,
}
DEFAULT_PLANNER = "matching"
"""Chosen by measurement (bench/planners.py): fewest moves and fewer turns than `dissertation`."""


def plan_coverage(
    grid: GridMap,
    start: Cell,
    cleaned: Iterable[Cell] = frozenset(),
    planner: str = DEFAULT_PLANNER,
) -> CoveragePlan:
    """Plan a route from `start` over every reachable cell not in `cleaned`, ending at the dock.

    The route may pass over cleaned cells. Raises ValueError for an unknown planner or a start
    cell that is not reachable from the dock.
    """
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r} (known: {', '.join(sorted(PLANNERS))})")
    start = _check_reachable(grid, start, "start")
    cleaned_set = frozenset((int(r), int(c)) for r, c in cleaned)
    t0 = time.perf_counter()
    cells = PLANNERS[planner](grid, start, cleaned_set)
    plan_ms = (time.perf_counter() - t0) * 1000.0
    return CoveragePlan(
        cells=cells, moves=moves_of(cells), planner=planner, plan_ms=plan_ms, dock=grid.dock
    )
