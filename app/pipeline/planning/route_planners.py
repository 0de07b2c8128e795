"""Route planners for the executor: the `plan_route` and `path_to` callables it is given.

The executor does not plan: it calls `plan_route(start, cleaned)` for a coverage route and
`path_to(a, b)` for a shortest path. `plan_route_with` and `path_finder` make them over the
whole map; `planners_avoiding` makes them over the map without the keep-clear cells (where a
recovery pushed a cable), for runs with the recovery pipeline.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from typing import TYPE_CHECKING

from app.maps import Cell, GridMap, without_cells
from app.pipeline.planning.coverage import DEFAULT_PLANNER, plan_coverage, shortest_path

if TYPE_CHECKING:
    # Instructions are the behaviour room's vocabulary, and behaviour imports planning, so the
    # planners import them only when they build a route (no import cycle at load time).
    from app.pipeline.behaviour.instructions import Instruction


def plan_route_with(
    grid: GridMap, planner: str | None = None
) -> Callable[[Cell, frozenset[Cell]], list[Instruction]]:
    """A plan_route function over `coverage.plan_coverage` with a named planner."""
    name = planner or DEFAULT_PLANNER

    def plan(start: Cell, cleaned: frozenset[Cell]) -> list[Instruction]:
        from app.pipeline.behaviour.instructions import moves_to_instructions

        plan = plan_coverage(grid, start, cleaned=cleaned, planner=name)
        return moves_to_instructions(start, plan.moves)

    return plan


def path_finder(grid: GridMap) -> Callable[[Cell, Cell], list[Cell]]:
    """A path_to function over `coverage.shortest_path`."""

    def path_to(a: Cell, b: Cell) -> list[Cell]:
        return shortest_path(grid, a, b)

    return path_to


def planners_avoiding(
    grid: GridMap,
    keep_clear: Callable[[], Collection[Cell]],
    planner: str | None = None,
    *,
    blocked: Callable[[], Collection[Cell]] = frozenset,
) -> tuple[
    Callable[[Cell, frozenset[Cell]], list[Instruction]], Callable[[Cell, Cell], list[Cell]]
]:
    """`plan_route` and `path_to` for the executor that plan on the map without the cells
    `keep_clear()` returns (`RecoveryController.keep_clear_cells`), so the replanned route and
    the trip to the dock go around a cable that a recovery pushed out of the way.

    Those cells are either cleaned already or were swept by the recovery, so dropping them from
    the plan's targets loses nothing; ones not cleaned yet stay targets of a coverage plan. The
    start (and a path's goal) stays free even when it is one of them: a cable sweep ends with
    the robot beside the cable, often in one of the cells the cable now touches, and blocking
    the start made every plan fall back to the whole map, whose route then ran straight over
    the cable. Falls back to the whole map only when the robot or the goal would be cut off.

    `blocked()` cells (where a recovery found something the robot cannot pass) are different:
    they are walls of the robot's map from then on, never targets and never crossed, even when
    that leaves cells behind them out of reach (the run reports those as not cleanable).
    """
    name = planner or DEFAULT_PLANNER

    def robots_map() -> GridMap:
        return without_cells(grid, blocked())

    def narrowed(*keep_free: Cell) -> GridMap:
        return without_cells(robots_map(), [c for c in keep_clear() if c not in keep_free])

    def plan_route(start: Cell, cleaned: frozenset[Cell]) -> list[Instruction]:
        from app.pipeline.behaviour.instructions import moves_to_instructions

        # Cells under the cable that still need cleaning stay targets: the executor drives
        # onto them below the brush's jam speed (CAUTION_SPEED), so coverage can still be full.
        dirty = [c for c in keep_clear() if c not in cleaned]
        for candidate in (narrowed(start, *dirty), robots_map()):
            try:
                plan = plan_coverage(candidate, start, cleaned=cleaned, planner=name)
            except ValueError:
                continue
            return moves_to_instructions(start, plan.moves)
        raise ValueError(f"no coverage plan from {start} on map {grid.name!r}")

    def path_to(a: Cell, b: Cell) -> list[Cell]:
        try:
            return shortest_path(narrowed(a, b), a, b)
        except ValueError:
            return shortest_path(robots_map(), a, b)

    return plan_route, path_to
