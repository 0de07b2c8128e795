"""Figure 5.1's placement rules, on a text map and hand-made paths (no simulator)."""

from __future__ import annotations

import random

from app.eval import placement
from app.maps import GridMap

TWO_ROOMS = """
################
#......#.......#
#......#.......#
#..............#
#..............#
#......#.......#
#.D....#.......#
################
"""
"""One door, cells (3, 7) and (4, 7); its threshold line is x = 2.625, from y 1.04 to 1.76."""


def grid() -> GridMap:
    return GridMap.from_text(TWO_ROOMS)


def line(a: tuple[float, float], b: tuple[float, float], n: int = 20) -> list[tuple[float, float]]:
    return [(a[0] + (b[0] - a[0]) * i / n, a[1] + (b[1] - a[1]) * i / n) for i in range(n + 1)]


def test_a_square_crossing_measures_90_degrees_and_a_slanted_one_less():
    square = placement.strip_crossings(grid(), line((2.2, 1.4), (3.0, 1.4)))
    slanted = placement.strip_crossings(grid(), line((2.4, 1.2), (2.85, 1.6)))
    assert [c.angle_deg for c in square] == [90.0]
    assert len(slanted) == 1 and 45 < slanted[0].angle_deg < 50


def test_the_threshold_goes_in_a_shallowly_crossed_door_and_says_so():
    doorway, note = placement.place_threshold(grid(), line((2.4, 1.2), (2.85, 1.6)))
    assert doorway is not None and doorway.anomaly == {"type": "doorway", "cell": [3, 7]}
    assert "shallow" in doorway.reason and note == ""


def test_a_door_met_square_on_still_gets_its_threshold_with_a_note():
    doorway, note = placement.place_threshold(grid(), line((2.2, 1.4), (3.0, 1.4)))
    assert doorway is not None and "square on" in doorway.reason
    assert "every door" in note


def test_a_route_through_no_door_places_no_threshold():
    doorway, note = placement.place_threshold(grid(), line((0.5, 1.0), (1.5, 1.0)))
    assert doorway is None and "no doorway" in note


def sweep_path(g: GridMap) -> list[tuple[float, float]]:
    """Boustrophedon over the right room's columns 8-14, top to bottom and back."""
    cells = []
    for c in range(8, 15):
        rows = range(1, 7) if c % 2 == 0 else range(6, 0, -1)
        cells += [(r, c) for r in rows]
    return [g.cell_to_world(cell) for cell in cells]


def test_the_cable_runs_six_cells_across_the_route_into_floor_not_yet_cleaned():
    g = grid()
    path = sweep_path(g)
    cable = placement.place_cable(g, path)
    assert cable is not None
    cells = [tuple(c) for c in cable.anomaly["cells"]]
    assert len(cells) == placement.CABLE_CELLS
    route = placement.route_cells(g, path)
    first = min(route.index(c) for c in cells if c in route)
    # The route meets it at its first cell, going along a column; the cable lies along a row.
    assert route[first] == cells[0] and len({r for r, _ in cells}) == 1
    assert all(route.index(c) > first for c in cells[1:] if c in route)
    assert all(abs(r - g.dock[0]) + abs(c - g.dock[1]) >= 4 for r, c in cells)


def test_jitter_is_seeded_and_stays_within_the_rule():
    g = grid()
    path = sweep_path(g)
    first = placement.place_all(g, path, random.Random(3))
    again = placement.place_all(g, path, random.Random(3))
    assert first == again
    flips = {placement.place_flip(random.Random(s)).anomaly["at_s"] for s in range(10)}
    assert len(flips) > 1
    assert all(
        placement.FLIP_AT_S <= t <= placement.FLIP_AT_S + placement.FLIP_JITTER_S for t in flips
    )


def test_a_missing_placement_is_named_and_its_columns_have_no_anomalies():
    g = grid()
    placed = placement.place_all(g, line((0.5, 1.0), (1.5, 1.0)))
    assert placed.doorway is None and placed.for_anomaly("doorway") is None
    assert placed.for_anomaly("mixture") is None
    assert placed.for_anomaly("flip") == [placed.flip.anomaly]
    assert any(m.startswith("doorway") for m in placed.missing)


def test_hand_chosen_placements_parse_with_their_reasons():
    placed = placement.placements_from_dict(
        {"doorway": {"type": "doorway", "cell": [3, 7], "reason": "the kitchen door"}}
    )
    assert placed.doorway is not None and placed.doorway.reason == "the kitchen door"
    assert placed.doorway.anomaly == {"type": "doorway", "cell": [3, 7]}
    assert placed.cable is None and placed.flip.anomaly["type"] == "flip"
