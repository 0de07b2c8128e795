"""The slippery-patch kind: spec, validation, placement by cell and ahead on the route, drawing."""

from __future__ import annotations

import pytest

from app.anomalies import ANOMALY_KINDS, AnomalyEntry, KindContext, PlacementError
from app.anomalies.base import PlacementRequest, cell_corners
from app.anomalies.slippery_patch import (
    SLIPPERY_PATCH,
    SlipperyPatch,
    patches_ahead,
)
from app.maps import GridMap
from app.sim.anomalies import ActiveAnomaly

ROOM = GridMap.from_text(
    "\n".join(["#########", "#.......#", "#.......#", "#D......#", "#.......#", "#########"])
)


def test_the_kind_is_registered_and_raises_wheel_slippage():
    assert ANOMALY_KINDS["slippery_patch"] is SLIPPERY_PATCH
    assert SLIPPERY_PATCH.cause == "wheel_slippage"
    assert SLIPPERY_PATCH.failure_label == "stuck_slipping"


def test_its_spec_is_checked_against_the_map():
    spec = SLIPPERY_PATCH.sim_spec(AnomalyEntry.make("slippery_patch", [[2, 4]]), validate_on=ROOM)
    assert spec == SlipperyPatch((2, 4))
    for cell, message in (((0, 0), "inside a wall"), (ROOM.dock, "is the dock")):
        entry = AnomalyEntry.make("slippery_patch", [cell])
        with pytest.raises(ValueError, match=message):
            SLIPPERY_PATCH.validate(ROOM, entry)


def test_placed_by_cell():
    placement = SLIPPERY_PATCH.place(KindContext(ROOM), PlacementRequest(cell=(2, 4)))
    assert placement.cells == ((2, 4),) and placement.entry.cells == ((2, 4),)
    with pytest.raises(PlacementError, match="inside a wall"):
        SLIPPERY_PATCH.place(KindContext(ROOM), PlacementRequest(cell=(0, 3)))


def test_on_the_route_it_goes_where_the_route_meets_a_wall_square_on_and_turns():
    # Up, east along row 2 to the east wall, then down: (2, 7) is the turn at the wall with
    # floor on both sides; not (2, 1), where straight on is open floor, nor straight cells.
    route = [(3, 1), (2, 1), (2, 2), (2, 3), (2, 4), (2, 5), (2, 6), (2, 7), (3, 7), (3, 6)]
    assert [cell for cell, _ in patches_ahead(KindContext(ROOM), route)] == [(2, 7)]
    placement = SLIPPERY_PATCH.place_on_route(KindContext(ROOM), route)
    assert placement.cells == ((2, 7),)
    with pytest.raises(PlacementError, match="give 'cell'"):
        SLIPPERY_PATCH.place_on_route(KindContext(ROOM), route[:5])


def test_it_is_drawn_as_the_outline_of_its_cell():
    corners = cell_corners(ROOM, (2, 4))
    active = ActiveAnomaly(id=1, spec=SlipperyPatch((2, 4)), added_at=0.0, vertices=corners)
    drawing = SLIPPERY_PATCH.drawing(active)
    assert len(drawing.segments) == 4
    x, y = ROOM.cell_to_world((2, 4))
    xs = [p[0] for seg in drawing.segments for p in seg]
    assert min(xs) == pytest.approx(x - ROOM.cell_size / 2)
    assert max(xs) == pytest.approx(x + ROOM.cell_size / 2)
    assert y - ROOM.cell_size / 2 < drawing.segments[0][0][1] <= y + ROOM.cell_size / 2
