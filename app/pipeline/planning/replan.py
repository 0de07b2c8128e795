"""Replanning after a recovery: the route to drive on, repaired or fresh, and reroutes.

When a recovery ends, the executor either replans (`choose_replan`: the cheaper of the
planner's fresh plan and the interrupted route repaired by `repair.repair_route`) or, without
replanning, resumes the instructions it had left, stepping around cells to keep off
(`reroute_around`). Both work on instruction lists, which `instruction_cells` turns into the
cell path they drive.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from typing import TYPE_CHECKING

from app.maps import Cell, GridMap
from app.pipeline.planning.coverage import moves_of, target_cells
from app.pipeline.planning.repair import repair_route, route_cost

if TYPE_CHECKING:
    # Instructions are the behaviour room's vocabulary, and behaviour imports planning, so these
    # functions import them when called (no import cycle at load time).
    from app.pipeline.behaviour.instructions import Instruction


def reroute_around(
    here: Cell, instructions: list[Instruction], avoid: Collection[Cell]
) -> list[Instruction]:
    """The route of `instructions` from `here` without MOVE steps onto `avoid` cells.

    What the dissertation's no-replan mode does after a cable was pushed: keep the remaining
    order, drop the steps onto the cells the cable lies in now, and reach the next remaining
    cell by a GO_TO (a shortest path, which the runtime's path finder keeps off those cells).
    A MOVE whose start is not where the previous step ended becomes a GO_TO as well, as does
    the first one when the robot is not at its start.
    """
    from app.pipeline.behaviour.instructions import Instruction, InstructionKind

    out: list[Instruction] = []
    at: Cell | None = here
    for ins in instructions:
        if ins.kind is InstructionKind.MOVE and ins.cell is not None and ins.move is not None:
            if ins.cell in avoid:
                continue
            dr, dc = ins.move.delta
            start = (ins.cell[0] - dr, ins.cell[1] - dc)
            if at == start:
                out.append(ins)
            elif at != ins.cell:
                out.append(Instruction.go_to(ins.cell))
            at = ins.cell
        elif ins.kind is InstructionKind.GO_TO and ins.cell is not None:
            if ins.cell in avoid:
                continue
            out.append(ins)
            at = ins.cell
        else:
            out.append(ins)
            at = None
    return out


def choose_replan(
    start: Cell,
    fresh: list[Instruction],
    old: list[Instruction],
    grid: GridMap,
    cleaned: Collection[Cell],
    path_to: Callable[[Cell, Cell], list[Cell]],
    *,
    avoid: Collection[Cell] = (),
) -> tuple[list[Instruction], str]:
    """The route to drive after a recovery, and where it came from ("planner" or "repaired").

    `fresh` is the planner's new plan from `start`; `old` the instructions left of the route
    the recovery interrupted, repaired by `repair_route` (cleaned stretches cut short, `avoid`
    cells routed around). The cheaper by `route_cost` wins; a tie keeps the fresh plan (ties
    come after a flip, where the robot is set down on its route; measured both ways on
    bench/recovery.py, keeping the old route on a tie made the runs slower overall). An old
    route that cannot be walked any more (a path finder found no way) leaves the fresh plan,
    which is complete on its own.
    """
    from app.pipeline.behaviour.instructions import Instruction, moves_to_instructions

    try:
        walk = instruction_cells(old, path_to)
        if not walk:
            return fresh, "planner"
        to_clean = target_cells(grid, cleaned)
        repaired = repair_route(
            start, walk, to_clean, path_to, reachable=grid.reachable, avoid=avoid
        )
    except ValueError:
        return fresh, "planner"
    fresh_cells = instruction_cells([Instruction.go_to(start), *fresh], path_to)
    if route_cost(repaired) < route_cost(fresh_cells):
        return moves_to_instructions(start, moves_of(repaired)), "repaired"
    return fresh, "planner"


def instruction_cells(
    instructions: list[Instruction], path_to: Callable[[Cell, Cell], list[Cell]]
) -> list[Cell]:
    """The cell path a coverage route's MOVE and GO_TO instructions drive, from the first
    instruction's cell (GO_TOs expanded by `path_to`); other instructions are skipped."""
    from app.pipeline.behaviour.instructions import InstructionKind

    cells: list[Cell] = []
    for ins in instructions:
        if ins.cell is None or ins.kind not in (InstructionKind.MOVE, InstructionKind.GO_TO):
            continue
        if not cells:
            cells.append(ins.cell)
        elif ins.kind is InstructionKind.MOVE and _adjacent(cells[-1], ins.cell):
            cells.append(ins.cell)
        else:
            cells.extend(path_to(cells[-1], ins.cell)[1:])
    return cells


def _adjacent(a: Cell, b: Cell) -> bool:
    return abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1
