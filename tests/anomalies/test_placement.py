"""Anomaly placement: checks of clicked cells and the automatic choice of cells on the route.

Pure functions of the map and the route (no simulator), through the kinds' own methods."""

from __future__ import annotations

import pytest

from app.anomalies import KindContext, PlacementError, PlacementRequest
from app.anomalies.base import check_request_cell as check_cell
from app.anomalies.cable import CABLE, cable_ahead
from app.anomalies.doorway import DOORWAY, next_doorway
from app.maps import GridMap, find_doorways

ROOMS = GridMap.from_text(
    """
#############
#.....#.....#
#.....#.....#
#D..........#
#.....#.....#
#.....#.....#
#############
"""
)
DOORS = find_doorways(ROOMS)
CTX = KindContext(ROOMS, tuple(DOORS))


def doorway_at(cell):
    return DOORWAY.place(CTX, PlacementRequest(cell=tuple(cell)))


def cable_between(grid, start, end):
    return CABLE.place(KindContext(grid), PlacementRequest(start=tuple(start), end=tuple(end)))


@pytest.mark.parametrize(
    ("cell", "words"),
    [((9, 1), "outside the map"), ((-1, 0), "outside the map"), ((0, 0), "inside a wall"),
     ((3, 1), "the dock")],
)  # fmt: skip
def test_check_cell_names_the_field_and_the_problem(cell, words):
    with pytest.raises(PlacementError) as err:
        check_cell(ROOMS, cell, "start")
    assert err.value.field == "start"
    assert words in str(err.value) and str(err.value).startswith("start:")


def test_unreachable_cell_is_rejected():
    grid = GridMap.from_text("#####\n#D#.#\n#####")
    with pytest.raises(PlacementError, match="cannot be reached"):
        check_cell(grid, (1, 3), "cell")


def test_doorway_at_accepts_only_doorway_cells():
    placed = doorway_at([3, 6])
    assert placed.cells == DOORS[0].cells and placed.entry.cells == ((3, 6),)
    assert placed.entry.type == "doorway"
    with pytest.raises(PlacementError, match="not a doorway cell") as err:
        doorway_at([2, 3])
    assert err.value.field == "cell"


def test_cable_between_gives_the_straight_run_both_ends_included():
    assert cable_between(ROOMS, [1, 2], [4, 2]).cells == ((1, 2), (2, 2), (3, 2), (4, 2))
    assert cable_between(ROOMS, [2, 5], [2, 3]).cells == ((2, 5), (2, 4), (2, 3))


@pytest.mark.parametrize(
    ("start", "end", "field", "words"),
    [([1, 2], [2, 3], "end", "diagonal"), ([1, 2], [1, 2], "end", "two different"),
     ([2, 4], [2, 8], "end", "inside a wall"), ([1, 2], [0, 2], "end", "inside a wall"),
     ([1, 20], [1, 2], "start", "outside")],
)  # fmt: skip
def test_cable_between_rejects(start, end, field, words):
    with pytest.raises(PlacementError) as err:
        cable_between(ROOMS, start, end)
    assert err.value.field == field and words in str(err.value)


def test_cable_longer_than_ten_cells_is_rejected():
    grid = GridMap.from_text("#" * 14 + "\n#D" + "." * 11 + "#\n" + "#" * 14)
    with pytest.raises(PlacementError, match="at most 10"):
        cable_between(grid, [1, 2], [1, 12])


def test_next_doorway_is_the_first_doorway_on_the_route():
    route = [(3, 2), (3, 3), (3, 4), (3, 5), (3, 6), (3, 7)]
    door, index = next_doorway(ROOMS, DOORS, route)
    assert door is DOORS[0] and route[index] == (3, 6)
    placed = DOORWAY.place_on_route(CTX, route)
    assert placed.entry.cells == ((3, 6),) and "4 cells ahead" in placed.reason
    # A doorway the robot is about to enter right now is too late to place a threshold in.
    with pytest.raises(PlacementError) as err:
        next_doorway(ROOMS, DOORS, [(3, 5), (3, 6), (3, 7)])
    assert err.value.field == "type"


def test_next_doorway_skips_the_doorway_the_robot_is_in():
    grid = GridMap.from_text(
        "\n".join(["#############", "#.....#.....#", "#D..........#", "#............#"[:13],
                   "#.....#.....#", "#############"])
    )  # fmt: skip
    doors = find_doorways(grid)
    (door,) = doors
    assert set(door.cells) == {(2, 6), (3, 6)}
    # Crossing the door in its upper lane, the route comes back through the lower lane later,
    # and on through no other door: nothing to place (the threshold would lie under the robot).
    route = [(2, 6), (2, 7), (2, 8), (3, 8), (3, 7), (3, 6), (3, 5)]
    with pytest.raises(PlacementError):
        next_doorway(grid, doors, route)


def test_cable_ahead_lies_across_a_straight_stretch():
    route = [(1, 1), (1, 2), (1, 3), (1, 4), (1, 5), (2, 5), (3, 5), (4, 5), (5, 5)]
    cells, index = cable_ahead(ROOMS, route, robot_cell=(1, 1))
    # The first cell at least three ahead with a straight route through it is (1, 4): the cable
    # runs down its column (row 0 is wall), across the route, up to two cells each side.
    assert cells == ((1, 4), (2, 4), (3, 4)) and index == 3
    placed = CABLE.place_on_route(CTX, route)
    assert placed.entry.cells == cells and placed.cells == cells
    assert "3 cells ahead" in placed.reason


def test_cable_ahead_without_a_straight_stretch_asks_for_cells():
    zigzag = [(1, 1), (1, 2), (2, 2), (2, 3), (3, 3), (3, 4), (4, 4), (4, 5), (5, 5)]
    with pytest.raises(PlacementError, match="give 'start' and 'end'"):
        cable_ahead(ROOMS, zigzag, robot_cell=(1, 1))
