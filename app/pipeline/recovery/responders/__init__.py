"""The standalone responders, one per FMEA solution, in an explicit registry.

`RESPONDERS` maps a solution's name (`Solution.name`: the tree name of a BT solution, "manual"
for every MANUAL one) to the responder that plans it. A BT solution whose tree has no entry here
has no responder: the controller raises a manual intervention saying so.
"""

from __future__ import annotations

from app.pipeline.recovery.responders.base import (
    Responder,
    ResponseContext,
    ResponseError,
    ResponsePlan,
)
from app.pipeline.recovery.responders.cable import CableResponder
from app.pipeline.recovery.responders.doorway import DoorwayResponder
from app.pipeline.recovery.responders.manual import ManualResponder
from app.pipeline.recovery.responders.retreat import RetreatResponder
from app.pipeline.recovery.responders.stranding import HighCentredResponder
from app.pipeline.recovery.responders.surface import SurfaceChangeResponder


def default_responders() -> dict[str, Responder]:
    """A fresh registry (responders keep per-map caches, so each run builds its own)."""
    return {
        DoorwayResponder.name: DoorwayResponder(),
        CableResponder.name: CableResponder(),
        HighCentredResponder.name: HighCentredResponder(),
        ManualResponder.name: ManualResponder(),
        RetreatResponder.name: RetreatResponder(),
        SurfaceChangeResponder.name: SurfaceChangeResponder(),
    }


__all__ = [
    "CableResponder",
    "DoorwayResponder",
    "HighCentredResponder",
    "ManualResponder",
    "Responder",
    "ResponseContext",
    "ResponseError",
    "ResponsePlan",
    "RetreatResponder",
    "SurfaceChangeResponder",
    "default_responders",
]
