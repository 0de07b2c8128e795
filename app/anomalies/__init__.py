"""Anomaly kinds: one module per kind, collected in one explicit registry.

`ANOMALY_KINDS` maps each kind's one name (the scenario and API `type`) to the object that knows
everything about it (see `app.anomalies.base.AnomalyKind`). Scenarios, the runtime, the referee,
the API and the views loop over this dict; none of them branches on a kind's name.
"""

from __future__ import annotations

from app.anomalies.base import (
    AnomalyEntry,
    AnomalyKind,
    Drawing,
    KindContext,
    Placement,
    PlacementError,
    PlacementRequest,
)
from app.anomalies.box import BOX
from app.anomalies.cable import CABLE
from app.anomalies.cliff import CLIFF
from app.anomalies.doorway import DOORWAY
from app.anomalies.flip import FLIP
from app.anomalies.object import OBJECT
from app.anomalies.rug import RUG
from app.anomalies.slippery_patch import SLIPPERY_PATCH

ANOMALY_KINDS: dict[str, AnomalyKind] = {
    DOORWAY.name: DOORWAY,
    CABLE.name: CABLE,
    FLIP.name: FLIP,
    BOX.name: BOX,
    CLIFF.name: CLIFF,
    SLIPPERY_PATCH.name: SLIPPERY_PATCH,
    OBJECT.name: OBJECT,
    RUG.name: RUG,
}


def kind_of(name: str) -> AnomalyKind:
    """The kind called `name`; KeyError naming the known kinds otherwise."""
    try:
        return ANOMALY_KINDS[name]
    except KeyError:
        known = ", ".join(ANOMALY_KINDS)
        raise KeyError(f"unknown anomaly type {name!r} (known: {known})") from None


__all__ = [
    "ANOMALY_KINDS",
    "AnomalyEntry",
    "AnomalyKind",
    "Drawing",
    "KindContext",
    "Placement",
    "PlacementError",
    "PlacementRequest",
    "kind_of",
]
