"""Doorway recovery: choice of doorway and lane, the target cells and the crossing instructions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.maps import GridMap, find_doorways, load_map, tile_free
from app.pipeline.behaviour.instructions import InstructionKind, Move
from app.pipeline.detection.base import Cause, Detection
from app.pipeline.recovery.fmea import Solution, SolutionKind
from app.pipeline.recovery.responders.base import ResponseContext, ResponseError, route
from app.pipeline.recovery.responders.doorway import (
    DoorwayResponder,
    choose_doorway,
    crossing_instructions,
    plan_crossing,
    steps_crossing_doors_square_on,
)
from app.pipeline.robot_io import Pose2D

# The situation of the dissertation's Figure 4.6: a house with potential doorways (a one-cell gap
# in the wall between the two upper rooms, a two-cell door down to the hall), the robot 'R'.
HOUSE = """
###############
#......#......#
#......#......#
#.............#
#......#......#
#......#......#
####..#########
#.............#
#D............#
###############
"""
SOLUTION = Solution(SolutionKind.BT, tree="perpendicular_alignment_to_doorway")


def _ctx(grid, robot, cells=(), cleaned=frozenset(), entering=None) -> ResponseContext:
    evidence = {"entering": list(entering)} if entering else {}
    detection = Detection(Cause.DOORWAY_BOUNDARY, tuple(cells), evidence, 0.0, robot_cell=robot)
    x, y = grid.cell_to_world(robot)
    return ResponseContext(grid, detection, SOLUTION, robot, Pose2D(x, y, 0.0), cleaned=cleaned)


def test_find_doorways_on_the_figure_4_6_map():
    grid = GridMap.from_text(HOUSE)
    doors = {d.cells: d.passage for d in find_doorways(grid)}
    assert doors == {((3, 7),): "horizontal", ((6, 4), (6, 5)): "vertical"}


def test_closest_doorway_and_its_target_cell_two_out_on_the_robots_side():
    grid = GridMap.from_text(HOUSE)
    doors = find_doorways(grid)
    robot = (2, 5)
    door = choose_doorway(doors, robot)
    assert door is not None and door.cells == ((3, 7),)
    crossing = plan_crossing(grid, door, robot)
    # Horizontal passage, robot on the left: target T two cells left of the gap, exit two right.
    assert crossing.travel is Move.RIGHT
    assert (crossing.approach_cell, crossing.exit_cell) == ((3, 5), (3, 9))
    assert crossing.heading == 0.0
    plan = DoorwayResponder().plan(_ctx(grid, robot, cells=door.cells))
    kinds = [(i.kind, i.cell, i.move) for i in plan.instructions]
    assert kinds == [
        (InstructionKind.MOVE, (3, 5), Move.DOWN),
        (InstructionKind.TURN_TO, None, None),
        *[(InstructionKind.MOVE, (3, c), Move.RIGHT) for c in range(6, 10)],
    ]
    assert plan.instructions[1].heading == 0.0
    assert plan.tree == "perpendicular_alignment_to_doorway"
    # It crosses the gap itself and ends two cells beyond.
    assert plan.traversed_cells == ((2, 5), (3, 5), (3, 6), (3, 7), (3, 8), (3, 9))


def test_two_cell_door_from_below_crosses_one_lane_straight():
    grid = GridMap.from_text(HOUSE)
    robot = (7, 11)
    plan = DoorwayResponder().plan(_ctx(grid, robot))
    d = plan.details
    assert d["doorway"] == [[6, 4], [6, 5]] and d["travel"] == "up"
    # Both lanes touch a jamb in this cell-exact map; lane 5 is nearer the robot.
    assert d["lane"] == 5 and d["approach_cell"] == [8, 5] and d["exit_cell"] == [4, 5]
    assert d["clearance_m"] == pytest.approx(0.0)
    kinds = [i.kind for i in plan.instructions]
    turn = kinds.index(InstructionKind.TURN_TO)
    assert plan.instructions[turn].heading == pytest.approx(math.pi / 2)
    across = [i.cell for i in plan.instructions[turn + 1 :]]
    assert across == [(7, 5), (6, 5), (5, 5), (4, 5)]
    # The route to the target stays off the door cells; the crossing cleans lane 5 only.
    to_target = [i.cell for i in plan.instructions[:turn]]
    assert to_target[-1] == (8, 5) and not {(6, 4), (6, 5)} & set(to_target)
    assert (6, 5) in plan.traversed_cells and (6, 4) not in plan.traversed_cells


def wide_door_rooms() -> GridMap:
    """Two rooms of 0.35 m cells (7 px of 5 cm) joined by a three-cell door with 15 cm to spare.

    The wall runs along cell row 5; its opening frees cells 4-6 of that row exactly, plus three
    more pixels beyond cell 6 (15 cm of floor between lane 6 and the jamb).
    """
    tile, res = 7, 0.05
    rows, cols = 11, 12
    px = np.ones((rows * tile, cols * tile), dtype=bool)
    px[:tile, :] = px[-tile:, :] = px[:, :tile] = px[:, -tile:] = False
    px[5 * tile : 6 * tile, :] = False
    px[5 * tile : 6 * tile, 4 * tile : 7 * tile + 3] = True
    return GridMap(
        name="wide_door",
        free=tile_free(px, tile),
        dock=(8, 2),
        cell_size=tile * res,
        resolution=res,
        tile_px=tile,
        pixel_free=px,
    )


def test_a_lane_with_room_to_spare_is_crossed_on_its_centre_line():
    grid = wide_door_rooms()
    door = next(d for d in find_doorways(grid) if (5, 6) in d.cells)
    assert door.width_cells == 3
    crossing = plan_crossing(grid, door, (4, 6), entering=(5, 6))
    # Lane 6 of this three-cell door has 15 cm of floor beyond it and lane 5 on the other side.
    assert crossing.lane == 6 and crossing.clearance_m == pytest.approx(0.15)


def test_a_cleaned_lane_gives_way_to_the_other():
    grid = GridMap.from_text(HOUSE)
    door = next(d for d in find_doorways(grid) if len(d.cells) == 2)
    crossing = plan_crossing(grid, door, (7, 11), cleaned=frozenset({(6, 5)}))
    assert crossing.lane == 4 and crossing.approach_cell == (8, 4)
    # The lane the route was entering wins a tie.
    crossing = plan_crossing(grid, door, (7, 11), entering=(6, 4))
    assert crossing.lane == 4


def test_a_lane_through_a_blocked_cell_is_never_taken():
    grid = GridMap.from_text(HOUSE)
    door = next(d for d in find_doorways(grid) if len(d.cells) == 2)
    assert plan_crossing(grid, door, (7, 11), entering=(6, 4)).lane == 4
    # Something the robot cannot pass lies in lane 4's approach: lane 5 even against the tie.
    crossing = plan_crossing(grid, door, (7, 11), entering=(6, 4), blocked=frozenset({(8, 4)}))
    assert crossing.lane == 5
    with pytest.raises(ResponseError, match="no lane"):
        plan_crossing(grid, door, (7, 11), blocked=frozenset(door.cells))


def test_the_doorway_holding_the_anomaly_wins_over_the_closest():
    grid = GridMap.from_text(HOUSE)
    doors = find_doorways(grid)
    assert choose_doorway(doors, (2, 5), ((6, 4), (6, 5))).cells == ((6, 4), (6, 5))
    assert choose_doorway([], (2, 5)) is None


def test_target_one_cell_out_when_the_floor_ends_sooner():
    grid = GridMap.from_text("#########\n#D......#\n#.......#\n###.#####\n#.......#\n#########")
    (door,) = find_doorways(grid)
    assert door.cells == ((3, 3),)
    crossing = plan_crossing(grid, door, (2, 6))
    assert crossing.travel is Move.DOWN
    assert (crossing.approach_cell, crossing.exit_cell) == ((1, 3), (4, 3))
    assert [i.cell for i in crossing_instructions(crossing)[1:]] == [(2, 3), (3, 3), (4, 3)]


def test_robot_on_the_door_itself_crosses_towards_where_its_route_was_going():
    grid = GridMap.from_text(HOUSE)
    door = next(d for d in find_doorways(grid) if len(d.cells) == 2)
    crossing = plan_crossing(grid, door, (6, 4), entering=(5, 4))
    assert crossing.travel is Move.UP and crossing.approach_cell[0] == 8


def test_crossing_a_real_door_uses_the_pixel_opening():
    grid = load_map("custom_house")
    door = next(d for d in find_doorways(grid) if d.cells == ((11, 6), (11, 7)))
    crossing = plan_crossing(grid, door, (13, 6))
    # The opening is 0.8 m (5 cm of free pixels beyond each door cell): 5 cm beside the lane.
    assert crossing.clearance_m == pytest.approx(0.05, abs=1e-6)
    assert crossing.travel is Move.UP
    assert crossing.approach_cell == (13, crossing.lane)
    assert crossing_instructions(crossing)[-1].cell == (9, crossing.lane)


def test_no_doorway_is_a_response_error():
    grid = GridMap.from_text("D....\n.....")
    with pytest.raises(ResponseError, match="no doorway"):
        DoorwayResponder().plan(_ctx(grid, (1, 1)))


def test_a_route_through_a_door_with_a_known_anomaly_crosses_it_square_on_a_free_lane():
    grid = GridMap.from_text(HOUSE)
    doors = find_doorways(grid)
    door = next(d for d in doors if d.passage == "vertical")  # (6, 4), (6, 5)
    path = route(grid, (4, 2), (8, 3))
    assert any(c in door.cells for c in path)
    # Without a known anomaly in the door the path is followed as planned.
    plain = steps_crossing_doors_square_on(grid, path, doors, frozenset())
    assert [i.cell for i in plain] == path[1:]
    # A threshold across it and a cable in its left lane: cross straight down the right lane.
    steps = steps_crossing_doors_square_on(
        grid, path, doors, frozenset(door.cells), blocked=frozenset({(6, 4)})
    )
    turns = [k for k, i in enumerate(steps) if i.kind is InstructionKind.TURN_TO]
    assert len(turns) == 1
    assert steps[turns[0]].heading == pytest.approx(-math.pi / 2)  # facing down the map
    approach = steps[turns[0] - 1].cell
    across = [i.cell for i in steps[turns[0] + 1 :]]
    through = across[: across.index((8, 5)) + 1]
    assert approach == (4, 5) and through == [(5, 5), (6, 5), (7, 5), (8, 5)]
    assert (6, 4) not in [i.cell for i in steps]
    assert steps[-1].cell == (8, 3)
    # The door cells are entered only on the crossing.
    before = [i.cell for i in steps[: turns[0]]]
    assert not set(before) & set(door.cells)
    # A door whose every lane holds the cable cannot be crossed: the plan says so.
    with pytest.raises(ResponseError, match="no lane"):
        steps_crossing_doors_square_on(
            grid, path, doors, frozenset(door.cells), blocked=frozenset(door.cells)
        )
