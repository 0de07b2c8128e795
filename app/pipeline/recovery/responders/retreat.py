"""The generic recovery: back up, turn away, mark the blocking cells blocked, replan around them.

The answer to an error nobody listed (the progress checker's no_progress) and to the FMEA rows
whose anomaly must not be driven into again (`retreat_and_navigate_around`). It knows nothing
of what stopped the robot, only where: the detection's cells, the ones the robot was trying to
enter. It reverses along its own heading (floor just driven over, so free), turns a quarter
turn towards the side with more room, and marks those cells blocked in the robot's map; the
next coverage plan goes around them, and the run reports them as not cleanable.

Stuck a second time in the same place (the detection memory matched this detection to one
answered before), another retreat would only repeat the first: a person is asked instead,
"Robot stuck, please help", naming the cell. So is a detection whose evidence says no wheel
grips (`no_grip`, the wheel-slippage detector's): the floor under the robot is what holds it,
so its own cell is blocked too, and no back-off or turn can move it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.geometry import ROBOT_RADIUS_M, wrap_angle
from app.maps import GridMap
from app.pipeline.behaviour.instructions import Instruction
from app.pipeline.control.clearance import ClearanceMap
from app.pipeline.recovery.responders.base import ResponseContext, ResponsePlan
from app.pipeline.recovery.responders.manual import TREE as AWAIT_TREE
from app.pipeline.recovery.responders.stranding import reverse_room

TREE = "retreat_and_navigate_around"


@dataclass(frozen=True)
class RetreatParams:
    distance_m: float = 0.20
    """How far to reverse: clear of whatever the front pressed against, with room to turn."""
    min_distance_m: float = 0.03
    """Less free floor behind than this: no back-off (the turn still happens)."""
    speed: float = 0.10
    side_probe_m: float = 0.30
    """How far to each side the room to turn into is compared."""
    stuck_after: int = 2
    """Detections of the same place after which a person is asked."""


class RetreatResponder:
    """Responder for `retreat_and_navigate_around`."""

    name = TREE

    def __init__(self, params: RetreatParams | None = None) -> None:
        self.params = params or RetreatParams()
        self._clearance: dict[int, tuple[GridMap, ClearanceMap]] = {}

    def _clearance_of(self, grid: GridMap) -> ClearanceMap:
        cached = self._clearance.get(id(grid))
        if cached is None or cached[0] is not grid:
            cached = (grid, ClearanceMap(grid))
            self._clearance[id(grid)] = cached
        return cached[1]

    def plan(self, ctx: ResponseContext) -> ResponsePlan:
        grid, pose, p = ctx.grid, ctx.pose, self.params
        # A detection that says no wheel grips (the floor under the robot is what stops it)
        # blocks the robot's own cell too, and no motion can help: a person is asked at once.
        no_grip = bool(ctx.detection.evidence.get("no_grip"))
        spared = (tuple(grid.dock),) if no_grip else (ctx.robot_cell, tuple(grid.dock))
        blocks = tuple(c for c in ctx.detection.cells if c not in spared)
        place = list(blocks[0]) if blocks else list(ctx.detection_cell)
        details: dict[str, object] = {"stuck_cell": list(ctx.detection_cell), "seen": ctx.seen}
        if no_grip or ctx.seen >= p.stuck_after:
            message = f"Robot stuck at cell {place}, please help, then acknowledge"
            if no_grip:
                message = (
                    f"Robot's wheels cannot grip the floor at cell {place}: please set it down "
                    "off the slippery floor, then acknowledge"
                )
            details["message"] = message
            return ResponsePlan(
                tree=AWAIT_TREE, intervention=message, details=details, blocks=blocks, replan=True
            )
        clearance = self._clearance_of(grid)
        back = reverse_room(clearance, pose, p.distance_m, radius_m=ROBOT_RADIUS_M)
        instructions = []
        if back >= p.min_distance_m:
            instructions.append(Instruction.drive(-back, p.speed))
        else:
            back = 0.0
        x, y = pose.x - back * math.cos(pose.yaw), pose.y - back * math.sin(pose.yaw)
        room = {}
        for side in (1, -1):
            heading = pose.yaw + side * math.pi / 2
            px, py = x + p.side_probe_m * math.cos(heading), y + p.side_probe_m * math.sin(heading)
            room[side] = float(clearance.at(np.array([px]), np.array([py]))[0])
        side = max(room, key=lambda k: room[k])
        turn = wrap_angle(pose.yaw + side * math.pi / 2)
        instructions.append(Instruction.turn_to(turn))
        details.update(
            back_off_m=round(back, 3),
            turned_to=round(turn, 3),
            blocked=[list(c) for c in blocks],
        )
        return ResponsePlan(
            tree=TREE,
            instructions=tuple(instructions),
            details=details,
            blocks=blocks,
            replan=True,
            failure_message=f"Robot stuck at cell {place}, please help, then acknowledge",
        )
