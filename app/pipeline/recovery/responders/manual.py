"""Manual solution: ask a person for help and hold the robot still until they have given it.

The dissertation's answer to a flipped robot (and to any MANUAL row of the FMEA table): broadcast
a request for assistance, and once the robot is upright again carry on with the mission instead
of failing it. The plan names the `await_manual_intervention` tree, which only holds the robot
still; the responder controller raises the intervention with the row's message, waits for its
acknowledgement and an upright robot, then ends the error state. A `{cell}` in the message is
replaced by where the anomaly was sensed (its cells, or the robot's cell when it names none), so
"Remove object at {cell}" sends the person to the right place.
"""

from __future__ import annotations

from app.pipeline.recovery.responders.base import ResponseContext, ResponseError, ResponsePlan

TREE = "await_manual_intervention"


class ManualResponder:
    """Responder for every MANUAL solution (registry key "manual")."""

    name = "manual"

    def plan(self, ctx: ResponseContext) -> ResponsePlan:
        message = ctx.solution.message
        if not message:
            raise ResponseError("a manual solution needs a message for the person")
        if CELL_FIELD in message:
            message = message.replace(CELL_FIELD, where(ctx))
        return ResponsePlan(tree=TREE, intervention=message, details={"message": message})


CELL_FIELD = "{cell}"


def where(ctx: ResponseContext) -> str:
    """The detection's cells as the person reads them: "[4, 6]", "[4, 6] and [4, 7]"."""
    cells = [list(c) for c in ctx.detection.cells] or [list(ctx.detection_cell)]
    return " and ".join(str(c) for c in cells)
