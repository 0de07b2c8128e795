"""Cable recovery on hand-made grids: longest side, push direction, sweep-push, the whole plan."""

from __future__ import annotations

import math

import pytest

from app.geometry import ROBOT_RADIUS_M
from app.maps import GridMap
from app.pipeline.behaviour.instructions import InstructionKind, Move
from app.pipeline.detection.base import Cause, Detection
from app.pipeline.recovery.fmea import Solution, SolutionKind
from app.pipeline.recovery.responders.base import ResponseContext, ResponseError, trace
from app.pipeline.recovery.responders.cable import (
    CableResponder,
    SweepPushParams,
    accessible_sides,
    choose_push,
    longest_side,
    pushed_cable_cells,
    sweep_push_instructions,
)
from app.pipeline.robot_io import Pose2D

SOLUTION = Solution(SolutionKind.BT, tree="move_cable")


def figure_4_7_room() -> GridMap:
    """The situation of the dissertation's Figure 4.7: a room seven cells wide (columns 1-7),
    the dock near the top, a cable lying across row 18 from column 3 to the right-hand wall,
    three free rows between it and the bottom wall (row 22), the robot above it at (15, 7)."""
    rows = ["#########", "#.......#", "#D......#"]
    rows += ["#.......#"] * 19
    rows.append("#########")
    return GridMap.from_text("\n".join(rows))


FIG_CABLE = [(18, c) for c in range(3, 8)]


def _ctx(grid, cable, robot, cleaned=frozenset(), replan=False) -> ResponseContext:
    detection = Detection(Cause.CABLE, tuple(cable), {}, 0.0, robot_cell=robot)
    x, y = grid.cell_to_world(robot)
    return ResponseContext(
        grid, detection, SOLUTION, robot, Pose2D(x, y, 0.0), cleaned=cleaned, replan=replan
    )


def test_figure_4_7_a_longest_accessible_side():
    grid = figure_4_7_room()
    sides = accessible_sides(grid, FIG_CABLE)
    assert [(s.face, len(s)) for s in sides] == [(Move.UP, 5), (Move.DOWN, 5), (Move.LEFT, 1)]
    assert longest_side(grid, FIG_CABLE).cells == tuple((17, c) for c in range(3, 8))


def test_figure_4_7_b_push_towards_the_smaller_area():
    grid = figure_4_7_room()
    side = longest_side(grid, FIG_CABLE)
    plan = choose_push(grid, FIG_CABLE, side, robot_cell=(15, 7))
    # Three free rows to the bottom wall against seventeen to the top: push down, from above.
    assert plan.push is Move.DOWN and plan.target == "wall"
    assert plan.gap_cells == (3, 3, 3, 3, 3) and plan.area == 15
    assert plan.line == tuple((17, c) for c in range(3, 8))
    # From row 17 to the wall row 22 is 5 cells; the rim stops 3 cm short of the wall.
    assert plan.depth_cells == 5
    assert plan.distance_m == pytest.approx(4.5 * 0.35 - ROBOT_RADIUS_M - 0.03)


def test_push_direction_prefers_a_nearer_cleaned_area():
    grid = figure_4_7_room()
    cleaned = frozenset((r, c) for r in range(1, 17) for c in range(1, 8))
    side = longest_side(grid, FIG_CABLE)
    plan = choose_push(grid, FIG_CABLE, side, cleaned=cleaned, robot_cell=(16, 7))
    # Row 17 alone lies between the cable and the cleaned rows: push up, standing below.
    assert plan.push is Move.UP and plan.target == "cleaned"
    assert plan.gap_cells == (1, 1, 1, 1, 1)
    assert plan.line == tuple((19, c) for c in range(3, 8))
    assert plan.distance_m == pytest.approx(2.5 * 0.35 - ROBOT_RADIUS_M + 0.05)


def test_a_cable_along_a_wall_is_pushed_against_it_from_the_open_side():
    grid = GridMap.from_text("#######\n#D....#\n#.....#\n#.....#\n#######")
    cable = [(3, 2), (3, 3), (3, 4)]
    side = longest_side(grid, cable)
    assert side.face is Move.UP
    plan = choose_push(grid, cable, side, robot_cell=(1, 3))
    assert plan.push is Move.DOWN and plan.target == "wall" and plan.area == 0
    assert plan.distance_m == pytest.approx(1.5 * 0.35 - ROBOT_RADIUS_M - 0.03)


def test_no_accessible_side_is_a_response_error():
    grid = GridMap.from_text("#####\n#D..#\n#####")
    assert len(longest_side(grid, [(1, 2), (1, 3)])) == 1  # the dock cell beside its end
    with pytest.raises(ResponseError, match="no side"):
        longest_side(grid, [(1, 2), (1, 3)], blocked={(1, 1)})


def test_figure_4_7_c_sweep_push_instructions():
    grid = figure_4_7_room()
    line = tuple((17, c) for c in range(7, 2, -1))  # start at the end nearer the robot
    params = SweepPushParams()
    distance = 0.40
    instructions = sweep_push_instructions(grid, line, Move.DOWN, distance, params)
    push, left, right = -math.pi / 2, math.pi, 0.0
    assert instructions[0].kind is InstructionKind.TURN_TO and instructions[0].heading == push
    # Station pattern: stroke, back off 5 cm, turn along, step 20 cm, turn back to push.
    first = [(i.kind.value, round(i.distance_m or i.heading, 4)) for i in instructions[1:6]]
    assert first == [
        ("drive", 0.1),
        ("drive", -0.05),
        ("turn_to", round(left, 4)),
        ("drive", 0.2),
        ("turn_to", round(push, 4)),
    ]
    drives = [i for i in instructions if i.kind is InstructionKind.DRIVE]
    strokes = [d for d in drives if d.speed == params.push_speed]
    assert all(d.distance_m > 0 for d in strokes)
    assert max(d.distance_m for d in strokes) == pytest.approx(params.push_m + params.retreat_m)
    # Four passes of 10 cm: 0.1, 0.2, 0.3, then 0.4; the steps alternate direction per pass.
    turns = [i.heading for i in instructions if i.kind is InstructionKind.TURN_TO]
    along = [h for h in turns if h != push]
    stations = 8  # 1.4 m at 0.2 m spacing
    assert along == [left] * (stations - 1) + [right] * (stations - 1) + [left] * (stations - 1) + [
        right
    ] * (stations - 1)
    points, heading = trace(grid, grid.cell_to_world(line[0]), instructions)
    x0, y0 = grid.cell_to_world(line[0])
    x1, y1 = points[-1]
    # Four passes end back at the start end, retreated 5 cm from the final line.
    assert (x1 - x0, y0 - y1) == (pytest.approx(0.0, abs=1e-9), pytest.approx(0.35))
    assert heading == push


def test_figure_4_7_whole_plan_and_d_cells_cleaned():
    grid = figure_4_7_room()
    plan = CableResponder().plan(_ctx(grid, FIG_CABLE, (15, 7)))
    d = plan.details
    assert plan.tree == "move_cable" and plan.keep_clear
    assert d["push"] == "down" and d["target"] == "wall"
    assert d["line"][0] == [17, 7]  # the end of the line nearer the robot
    assert d["passes"] == 14
    kinds = [i.kind for i in plan.instructions]
    moves = [i.cell for i in plan.instructions if i.kind is InstructionKind.MOVE]
    assert kinds[:3] == [InstructionKind.MOVE, InstructionKind.MOVE, InstructionKind.TURN_TO]
    assert moves[:2] == [(16, 7), (17, 7)]
    back = [i.cell for i in plan.instructions[kinds.index(InstructionKind.DRIVE) :] if i.cell]
    assert back[-1] == (15, 7)  # back to the detection cell, over the cells the cable left
    assert not set(back) & set(map(tuple, d["expected_cable_cells"]))
    # Image D: every cell between the line and the wall, across the cable, was swept.
    swept = {(r, c) for r in range(17, 22) for c in range(3, 8)}
    assert swept <= set(plan.traversed_cells)
    assert set(map(tuple, d["expected_cable_cells"])) <= {(21, c) for c in range(3, 8)}


def test_with_replanning_the_robot_does_not_go_back():
    grid = figure_4_7_room()
    plan = CableResponder().plan(_ctx(grid, FIG_CABLE, (15, 7), replan=True))
    assert plan.instructions[-1].kind is InstructionKind.DRIVE
    assert plan.details["return_cell"] != [15, 7]


def test_cable_pushed_into_the_cleaned_area_is_routed_around():
    grid = GridMap.from_text(
        "\n".join(["#########", "#D......#"] + ["#.......#"] * 6 + ["#########"])
    )
    cable = [(4, c) for c in range(2, 7)]
    cleaned = frozenset((r, c) for r in range(1, 4) for c in range(1, 8))
    plan = CableResponder().plan(_ctx(grid, cable, (2, 4), cleaned=cleaned))
    assert plan.details["push"] == "up" and plan.details["target"] == "cleaned"
    moved = {tuple(c) for c in plan.details["expected_cable_cells"]}
    assert moved == {(3, c) for c in range(2, 7)}
    # It goes round the cable's end to stand below it, and comes back round the new place.
    kinds = [i.kind for i in plan.instructions]
    first_drive = kinds.index(InstructionKind.DRIVE)
    there = [i.cell for i in plan.instructions[:first_drive] if i.cell]
    back = [i.cell for i in plan.instructions[first_drive:] if i.cell]
    assert there[-1][0] == 5 and not set(there) & set(cable)
    assert back[-1] == (2, 4) and not set(back) & moved


def test_pushed_cable_cells_follow_the_rim():
    grid = figure_4_7_room()
    plan = choose_push(grid, FIG_CABLE, longest_side(grid, FIG_CABLE), robot_cell=(15, 7))
    cells = pushed_cable_cells(grid, FIG_CABLE, plan, SweepPushParams())
    assert cells == {(21, c) for c in range(3, 8)}


def test_robot_on_the_cable_cannot_plan():
    grid = figure_4_7_room()
    with pytest.raises(ResponseError, match="on the cable"):
        CableResponder().plan(_ctx(grid, FIG_CABLE, (18, 4)))


DOORWAY_ROOMS = """
##############
#......#.....#
#......#.....#
#D...........#
#............#
#......#.....#
##############
"""


def test_a_push_line_the_robot_cannot_reach_falls_back_to_one_it_can():
    # A cable just beyond a doorway, the robot on the near side: the best push stands on the
    # far side, which only the blocked doorway leads to; pushing from the doorway itself works.
    grid = GridMap.from_text(DOORWAY_ROOMS)
    cable = [(3, 8), (4, 8)]
    cleaned = frozenset(grid.reachable_cells()) - {
        (r, c) for r in range(1, 6) for c in range(8, 13)
    }
    plan = CableResponder().plan(_ctx(grid, cable, (3, 6), cleaned=cleaned))
    assert plan.details["push"] == "right"
    assert {tuple(c) for c in plan.details["line"]} == {(3, 7), (4, 7)}
