"""High-centred recovery: back off the ridge, check the wheels are down, cross it square on.

A threshold met at a shallow angle passes under the belly between the wheels and lifts the
robot until both drive wheels hang (the high-centred detector). The recovery is what a vacuum
does when its wheel-drop switches trip: reverse along its own heading the way it came (that
floor was just driven over, so it is free), stand still a moment and read the wheel-drop
switches. If either still reads dropped the robot is still on the ridge, and the tree fails so
that a person is asked to lift it off; nothing later in the plan runs on a guess.

The ridge's line is not in the detection (it reports only the robot's cell and its wheel
readings), so it comes from the robot's own map: a doorway within a cell of the stranding is
where a threshold lies, across its passage. Then, once the wheels are down, the crossing is the
doorway responder's: a route off the door cells to the lane's approach cell, a turn square on,
straight across. Stranded away from any doorway, there is no line to cross square on: the
recovery backs off and hands back to coverage (replanned or resumed, as the run says).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.geometry import ROBOT_RADIUS_M
from app.maps import Cell, Doorway, GridMap, find_doorways, nearest_free_cell
from app.pipeline.behaviour.instructions import Instruction
from app.pipeline.control.clearance import ClearanceMap
from app.pipeline.recovery.responders.base import (
    ResponseContext,
    ResponseError,
    ResponsePlan,
    cleaned_along,
    move_steps,
    route,
    trace,
)
from app.pipeline.recovery.responders.doorway import crossing_instructions, plan_crossing
from app.pipeline.robot_io import Pose2D

TREE = "back_off_and_cross_perpendicularly"


@dataclass(frozen=True)
class BackOffParams:
    """The reverse off the ridge."""

    distance_m: float = 0.30
    """How far to reverse: most of a body length, so the belly's flat disc is past a ridge met
    at a shallow angle (the ridge lies along the belly there, not across it)."""
    min_distance_m: float = 0.05
    """Less free floor than this behind the robot: no back-off can be planned."""
    speed: float = 0.10
    """Slow, as on any recovery motion with a wheel hanging."""
    settle_s: float = 0.25
    """Stand still this long before reading the wheel-drop switches (the suspension settles)."""
    wall_margin_m: float = 0.02
    """The rim stays this far off walls behind the robot."""


def reverse_room(
    clearance: ClearanceMap,
    pose: Pose2D,
    max_m: float,
    *,
    radius_m: float = ROBOT_RADIUS_M,
    margin_m: float = 0.02,
    step_m: float = 0.01,
) -> float:
    """How far the robot can reverse along its heading, up to `max_m`, keeping its rim
    `margin_m` off every wall of the map, or where it stands closer than that already (in a
    doorway's lane), no closer than it is now."""
    here = float(clearance.at(np.array([pose.x]), np.array([pose.y]))[0])
    limit = min(radius_m + margin_m, here - 0.005)
    steps = np.arange(1, int(max_m / step_m) + 1) * step_m
    xs = pose.x - steps * math.cos(pose.yaw)
    ys = pose.y - steps * math.sin(pose.yaw)
    blocked = np.flatnonzero(clearance.at(xs, ys) < limit)
    if blocked.size == 0:
        return float(steps[-1]) if steps.size else 0.0
    return float(steps[blocked[0] - 1]) if blocked[0] > 0 else 0.0


def doorway_near(doorways: list[Doorway], cells: tuple[Cell, ...]) -> Doorway | None:
    """The doorway with a cell within one cell (8-neighbourhood) of any of `cells`, the one
    sharing or touching most of them first; None when the stranding is away from every door."""
    best, best_key = None, None
    for door in doorways:
        near = [
            cell
            for cell in cells
            if any(abs(cell[0] - r) <= 1 and abs(cell[1] - c) <= 1 for r, c in door.cells)
        ]
        if not near:
            continue
        key = (sum(cell in door.cells for cell in cells), len(near))
        if best_key is None or key > best_key:
            best, best_key = door, key
    return best


class HighCentredResponder:
    """Responder for `back_off_and_cross_perpendicularly` (cause high_centred)."""

    name = TREE

    def __init__(self, params: BackOffParams | None = None, *, out_cells: int = 2) -> None:
        self.params = params or BackOffParams()
        self.out_cells = out_cells
        self._maps: dict[int, tuple[GridMap, list[Doorway], ClearanceMap]] = {}

    def _map_data(self, grid: GridMap) -> tuple[list[Doorway], ClearanceMap]:
        """Doorways and clearance of `grid`, computed once per map."""
        cached = self._maps.get(id(grid))
        if cached is None or cached[0] is not grid:
            cached = (grid, find_doorways(grid), ClearanceMap(grid))
            self._maps[id(grid)] = cached
        return cached[1], cached[2]

    def plan(self, ctx: ResponseContext) -> ResponsePlan:
        grid, pose, p = ctx.grid, ctx.pose, self.params
        doorways, clearance = self._map_data(grid)
        back = reverse_room(
            clearance, pose, p.distance_m, radius_m=ROBOT_RADIUS_M, margin_m=p.wall_margin_m
        )
        if back < p.min_distance_m:
            raise ResponseError(
                f"only {back:.2f} m of floor behind the robot: no room to back off the ridge"
            )
        back_off = [Instruction.drive(-back, p.speed), Instruction.check_wheels_down(p.settle_s)]
        end_xy = (pose.x - back * math.cos(pose.yaw), pose.y - back * math.sin(pose.yaw))
        end_cell = grid.world_to_cell(*end_xy)
        if not grid.is_reachable(end_cell):
            end_cell = nearest_free_cell(grid, end_xy)
        details: dict[str, object] = {
            "back_off_m": round(back, 3),
            "back_off_cell": list(end_cell),
            "stranded_cell": list(ctx.detection_cell),
        }
        stranded = tuple(dict.fromkeys((*ctx.detection.cells, ctx.detection_cell)))
        door = doorway_near(doorways, stranded)
        instructions = list(back_off)
        details["doorway"] = None
        if door is not None:
            try:
                instructions += self._crossing(ctx, door, end_cell, details)
            except ResponseError as exc:
                # Backing off is still the recovery; coverage then takes the door its own way.
                details["crossing_unplanned"] = str(exc)
        # The trace starts where the back-off ends: reversing over floor just driven adds nothing.
        points, _ = trace(grid, grid.cell_to_world(end_cell), instructions[len(back_off) :])
        return ResponsePlan(
            tree=TREE,
            instructions=tuple(instructions),
            traversed_cells=tuple(cleaned_along(grid, points)),
            details=details,
            failure_message=(
                f"The robot is stranded on a ridge at cell {list(ctx.robot_cell)} and could not "
                "back off it: please lift it off the ridge, then acknowledge"
            ),
        )

    def _crossing(
        self, ctx: ResponseContext, door: Doorway, start: Cell, details: dict[str, object]
    ) -> list[Instruction]:
        """From the back-off's end: off the door cells to the approach cell, square on, across.
        The side to leave from is the one the robot was driving away from (its heading)."""
        grid, pose = ctx.grid, ctx.pose
        ahead = (pose.x + grid.cell_size * math.cos(pose.yaw),
                 pose.y + grid.cell_size * math.sin(pose.yaw))  # fmt: skip
        crossing = plan_crossing(
            grid,
            door,
            start,
            cleaned=ctx.cleaned,
            entering=grid.world_to_cell(*ahead),
            out_cells=self.out_cells,
        )
        path = route(
            grid,
            start,
            crossing.approach_cell,
            blocked=door.cells,
            avoid=ctx.hazard_cells - set(door.cells),
        )
        details.update(
            doorway=[list(c) for c in door.cells],
            passage=door.passage,
            lane=crossing.lane,
            travel=crossing.travel.value,
            approach_cell=list(crossing.approach_cell),
            exit_cell=list(crossing.exit_cell),
        )
        return move_steps(path) + crossing_instructions(crossing)
