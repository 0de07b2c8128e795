"""The box kind: scenario fields, placement by hand and ahead on the route, drawing."""

from __future__ import annotations

import numpy as np
import pytest

from app.anomalies import (
    ANOMALY_KINDS,
    AnomalyEntry,
    KindContext,
    PlacementError,
    PlacementRequest,
)
from app.anomalies.box import BOX, Box, box_corners
from app.anomalies.object import OBJECT, OBJECT_HEIGHT_M
from app.maps import GridMap, find_doorways
from app.scenario import Scenario, ScenarioError

TWO_ROOMS = """
############
#....#.....#
#....#.....#
#..........#
#..........#
#....#.....#
#.D..#.....#
############
"""
GRID = GridMap.from_text(TWO_ROOMS)
CTX = KindContext(GRID, tuple(find_doorways(GRID)))


def test_a_box_is_one_cell_with_an_optional_size():
    assert ANOMALY_KINDS["box"] is BOX and BOX.cause == "no_progress"
    data = {"map": "custom_house", "anomalies": [{"type": "box", "cell": [3, 3], "size_m": 0.2}]}
    (entry,) = Scenario.from_dict(data).anomalies
    assert entry.cells == ((3, 3),) and entry.param("size_m") == 0.2
    assert BOX.sim_spec(entry).size_m == 0.2
    with pytest.raises(ScenarioError, match="size_m"):
        Scenario.from_dict(
            {"map": "custom_house", "anomalies": [{"type": "box", "cell": [3, 3], "size_m": -1}]}
        )


def test_a_box_is_placed_by_hand_on_floor_only():
    placed = BOX.place(CTX, PlacementRequest(cell=(1, 1)))
    assert placed.cells == ((1, 1),)
    with pytest.raises(PlacementError) as wall:
        BOX.place(CTX, PlacementRequest(cell=(0, 0)))
    assert wall.value.field == "cell"
    with pytest.raises(PlacementError, match="dock"):
        BOX.place(CTX, PlacementRequest(cell=GRID.dock))


def test_a_box_ahead_on_the_route_is_never_in_a_doorway():
    door_cells = {c for door in CTX.doorways for c in door.cells}
    assert door_cells
    row = 3
    route = [(row, c) for c in range(1, 11)]
    cells = [p.cells[0] for p in BOX.route_candidates(CTX, route)]
    assert cells and all(c not in door_cells for c in cells)
    assert cells[0] == route[3] or route.index(cells[0]) >= 3
    with pytest.raises(PlacementError, match="no cell"):
        list(BOX.route_candidates(CTX, route[:3]))


def test_a_box_is_drawn_as_its_live_outline():
    corners = box_corners(1.0, 2.0, 0.0, 0.1)
    assert np.allclose(corners.mean(axis=0), [1.0, 2.0])
    active = type("Active", (), {"vertices": np.column_stack([corners, np.full(4, 0.3)])})()
    drawing = BOX.drawing(active)
    assert len(drawing.segments) == 4
    assert drawing.segments[-1][1] == drawing.segments[0][0]  # closed


def test_an_object_is_a_low_box_a_person_removes_and_its_height_is_checked():
    assert ANOMALY_KINDS["object"] is OBJECT
    assert OBJECT.cause == "semi_static_object" and OBJECT.removed_by_person
    spec = OBJECT.sim_spec(AnomalyEntry.make("object", [[2, 4]]))
    assert spec.height_m == OBJECT_HEIGHT_M and spec.mass_kg == Box((2, 4)).mass_kg
    assert OBJECT.parse_params({"height_m": 0.07}, "anomalies[0]") == {"height_m": 0.07}
    for bad in (0.03, 0.2):
        with pytest.raises(ValueError, match="anomalies\\[0\\].height_m"):
            OBJECT.parse_params({"height_m": bad}, "anomalies[0]")
