"""Route repair: the rest of a coverage route, shortened around what a recovery already cleaned.

After a recovery the robot stands somewhere off its route (across a doorway, beside a pushed
cable) and some cells ahead on the route are cleaned already. A fresh plan over the cells still
dirty is one way to go on; it was measured to be *longer* than the rest of the old route about
half the time (the old route was planned as one tour from the dock, a fresh one starts on the
far side of a door). The repaired route is the other candidate the replanner scores:

1. walk the remaining route and keep, in order, the first visit of every cell still to clean
   (a visit the repaired route has already passed on a shortest path is dropped);
2. reach the first of them from where the robot stands by a shortest path;
3. between two kept visits, keep the old stretch unless a shortest path is strictly shorter or
   the stretch runs over a cell to keep off (a pushed cable); then take the shortest path;
4. cells still to clean that the remaining route never visits (passed before the recovery but
   not counted cleaned) are inserted where they cost the fewest extra moves;
5. end at the route's last cell (the dock).

Every step of the result is a grid move, so it can be scored by the same cost as a fresh plan
(`route_cost`) and handed to the executor as MOVE instructions. Pure logic: no MuJoCo, no trees.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Collection, Iterable

import numpy as np

from app.maps import Cell
from app.pipeline.planning.coverage import MOVE_DELTAS, count_turns, moves_of

PathFn = Callable[[Cell, Cell], list[Cell]]

TURN_COST_MOVES = 0.5
"""What a 90-degree turn costs, in grid moves of drive time. Measured on the headless runs
(bench/run.py): take away the moves at the 0.30 m/s cruise over 0.35 m cells from a run's sim
time, and what is left, shared over its turns, is about half a move's time per turn."""


def route_cost(cells: list[Cell]) -> float:
    """Estimated drive time of a cell path, in moves: moves plus TURN_COST_MOVES per 90-degree
    turn (a reversal counts as two; `count_turns`). Raises ValueError if two consecutive cells
    are not 4-adjacent."""
    moves = moves_of(cells)
    return len(moves) + TURN_COST_MOVES * count_turns(moves)


def repair_route(
    here: Cell,
    walk: list[Cell],
    to_clean: Collection[Cell],
    path_to: PathFn,
    *,
    reachable: np.ndarray,
    avoid: Collection[Cell] = frozenset(),
) -> list[Cell]:
    """The cell path from `here` that visits every cell of `to_clean` and ends at `walk[-1]`.

    Args:
        here: where the robot stands (the path's first cell).
        walk: the remaining route as a cell path (consecutive cells 4-adjacent), ending at the
            dock; must not be empty.
        to_clean: the cells still to clean (reachable, not cleaned).
        path_to: shortest path between two cells, both ends included (the executor's, which
            keeps off a pushed cable).
        reachable: boolean grid of reachable cells, for the insertion distances.
        avoid: cells the result may only enter where they are still to clean.

    Raises:
        ValueError: `walk` is empty.
    """
    if not walk:
        raise ValueError("repair_route needs the remaining route (an empty walk)")
    to_clean = set(to_clean)
    avoid = set(avoid) - to_clean
    kept: list[int] = []
    seen: set[Cell] = set()
    for i, cell in enumerate(walk):
        if cell in to_clean and cell not in seen:
            kept.append(i)
            seen.add(cell)
    out = [here]
    covered = {here}
    last = len(walk) - 1
    anchors = [*kept, last] if not kept or kept[-1] != last else kept
    prev: int | None = None
    for j in anchors:
        if j != last and walk[j] in covered:
            continue  # a shortest path taken earlier passed it already
        start = len(out)
        if prev is None:
            _extend(out, path_to(here, walk[j]))
        else:
            stretch = walk[prev : j + 1]
            if len(stretch) > 2 or any(c in avoid for c in stretch[1:]):
                short = path_to(walk[prev], walk[j])
                if len(short) < len(stretch) or any(c in avoid for c in stretch[1:]):
                    stretch = short
            _extend(out, stretch)
        covered.update(out[start:])
        prev = j
    missing = to_clean - seen - {here}
    if missing:
        out = _insert_missing(out, missing, path_to, reachable)
    return out


def _extend(out: list[Cell], path: list[Cell]) -> None:
    """Append `path` to `out`, dropping its first cell when it repeats out's last."""
    if path and out and path[0] == out[-1]:
        path = path[1:]
    out.extend(path)


def _insert_missing(
    path: list[Cell], missing: Iterable[Cell], path_to: PathFn, reachable: np.ndarray
) -> list[Cell]:
    """Insert each missing cell as a detour from the path cell nearest to it (BFS distance):
    go there and come back, the cheapest insertion a shortest-path detour allows."""
    for cell in sorted(missing):
        if cell in path:
            continue
        dist = _bfs(reachable, cell)
        best = min(range(len(path)), key=lambda k: dist.get(path[k], 1 << 30))
        if path[best] not in dist:
            continue  # not reachable from the path: a fresh plan will say so
        there = path_to(path[best], cell)
        back = list(reversed(there))
        path = path[: best + 1] + there[1:] + back[1:] + path[best + 1 :]
    return path


def _bfs(reachable: np.ndarray, source: Cell) -> dict[Cell, int]:
    rows, cols = reachable.shape
    dist = {source: 0}
    queue = deque([source])
    while queue:
        r, c = queue.popleft()
        d = dist[(r, c)] + 1
        for dr, dc in MOVE_DELTAS.values():
            n = (r + dr, c + dc)
            if 0 <= n[0] < rows and 0 <= n[1] < cols and reachable[n] and n not in dist:
                dist[n] = d
                queue.append(n)
    return dist
