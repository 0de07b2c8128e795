"""The rug kind: spec, validation, placement by cell and ahead on the route."""

from __future__ import annotations

import pytest

from app.anomalies import ANOMALY_KINDS, AnomalyEntry, KindContext, PlacementError
from app.anomalies.base import PlacementRequest
from app.anomalies.rug import RUG, RUG_FRICTION, Rug
from app.maps import GridMap

ROOM = GridMap.from_text(
    "\n".join(["#########", "#.......#", "#.......#", "#D......#", "#.......#", "#########"])
)


def test_the_kind_is_registered_and_raises_small_surface_change():
    assert ANOMALY_KINDS["rug"] is RUG
    assert RUG.cause == "small_surface_change"
    assert RUG.failure_label == "stuck_on_rug"
    assert not RUG.removed_by_person


def test_its_spec_is_checked_against_the_map():
    spec = RUG.sim_spec(AnomalyEntry.make("rug", [[2, 4]]), validate_on=ROOM)
    assert spec == Rug((2, 4)) and spec.height_m == 0.01 and spec.friction == RUG_FRICTION
    thick = RUG.sim_spec(AnomalyEntry.make("rug", [[2, 4]], height_m=0.012), validate_on=ROOM)
    assert thick.height_m == 0.012
    with pytest.raises(ValueError, match="height_m must be in"):
        RUG.sim_spec(AnomalyEntry.make("rug", [[2, 4]], height_m=0.03), validate_on=ROOM)
    for cell, message in (((0, 0), "inside a wall"), (ROOM.dock, "is the dock")):
        with pytest.raises(ValueError, match=message):
            RUG.validate(ROOM, AnomalyEntry.make("rug", [cell]))


def test_placed_by_cell_and_ahead_on_the_route():
    placement = RUG.place(KindContext(ROOM), PlacementRequest(cell=(2, 4)))
    assert placement.cells == ((2, 4),)
    route = [(3, 1), (2, 1), (2, 2), (2, 3), (2, 4), (2, 5), (2, 6), (2, 7)]
    assert RUG.place_on_route(KindContext(ROOM), route).cells == ((2, 3),)  # 3 cells ahead
    with pytest.raises(PlacementError, match="give 'cell'"):
        RUG.place_on_route(KindContext(ROOM), route[:3])
