"""Responder for a small surface change (a rug's edge): meet it square on, cross it slowly.

The FMEA's `perpendicular_alignment_and_speed`. The robot goes to the cell from which its route
enters the surface (or the surface cell nearest it), turns to face across the edge along the
grid, and drives straight over the surface and one cell beyond at `CROSSING_SPEED_M_S`, holding
its heading: a wheel that meets the edge first cannot turn the robot off its line, and a slow
crossing climbs the step without a bump. Coverage then goes on (replanned from there, as the
run says). On this simulator a 1 cm rug never fails at cruise at any angle (docs/simulation.md):
the response is the precaution the FMEA prescribes, and its cost is measured in the benches.
"""

from __future__ import annotations

from app.maps import Cell
from app.pipeline.behaviour.instructions import Instruction, Move
from app.pipeline.behaviour.recovery_trees import PERPENDICULAR_ALIGNMENT_AND_SPEED as TREE
from app.pipeline.recovery.responders.base import (
    HEADING_OF_MOVE,
    ResponseContext,
    ResponseError,
    ResponsePlan,
    cleaned_along,
    move_steps,
    route,
    trace,
)

CROSSING_SPEED_M_S = 0.10
"""Half the caution speed near cables; under the brush jam speed too."""


class SurfaceChangeResponder:
    """Responder for `perpendicular_alignment_and_speed` (small_surface_change)."""

    name = TREE

    def plan(self, ctx: ResponseContext) -> ResponsePlan:
        grid = ctx.grid
        surface = frozenset(ctx.detection.cells)
        if not surface:
            raise ResponseError("the detection names no cell of the surface to cross")
        approach, target = self._entry(ctx, surface)
        step = (target[0] - approach[0], target[1] - approach[1])
        move = next(m for m in Move if m.delta == step)
        dr, dc = move.delta
        across = [target]
        while (nxt := (across[-1][0] + dr, across[-1][1] + dc)) in surface:
            across.append(nxt)
        beyond = (across[-1][0] + dr, across[-1][1] + dc)
        if grid.is_reachable(beyond) and beyond not in ctx.blocked_cells:
            across.append(beyond)
        path = route(
            grid,
            ctx.robot_cell,
            approach,
            blocked=surface | ctx.blocked_cells,
            avoid=ctx.hazard_cells - surface,
        )
        instructions = [
            *move_steps(path),
            Instruction.turn_to(HEADING_OF_MOVE[move]),
            Instruction.drive(len(across) * grid.cell_size, CROSSING_SPEED_M_S),
        ]
        points, _ = trace(grid, grid.cell_to_world(ctx.robot_cell), instructions)
        return ResponsePlan(
            tree=TREE,
            instructions=tuple(instructions),
            traversed_cells=tuple(cleaned_along(grid, points)),
            details={
                "approach_cell": list(approach),
                "crossed_cells": [list(c) for c in across],
                "heading": move.value,
                "speed_m_s": CROSSING_SPEED_M_S,
            },
        )

    @staticmethod
    def _entry(ctx: ResponseContext, surface: frozenset[Cell]) -> tuple[Cell, Cell]:
        """(approach cell, first surface cell): where the route steps onto the surface, else
        the free neighbour of the surface cell nearest the robot, the robot's own if it is
        one. Raises ResponseError when no surface cell has a free neighbour."""
        grid = ctx.grid
        route_cells = (ctx.robot_cell, *ctx.planned_cells)
        for a, b in zip(route_cells, route_cells[1:], strict=False):
            if b in surface and a not in surface and abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1:
                return a, b
        r0, c0 = ctx.robot_cell
        for target in sorted(surface, key=lambda c: abs(c[0] - r0) + abs(c[1] - c0)):
            sides = [(target[0] - m.delta[0], target[1] - m.delta[1]) for m in Move]
            free = [
                s
                for s in sides
                if grid.is_reachable(s) and s not in surface and s not in ctx.blocked_cells
            ]
            if free:
                return min(free, key=lambda s: abs(s[0] - r0) + abs(s[1] - c0)), target
        raise ResponseError("no free cell beside the surface to cross it from")
