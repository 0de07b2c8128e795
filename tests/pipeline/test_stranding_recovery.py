"""High-centred recovery: the responder's plan from a hand-made detection, and the tree's sensed
check of its own outcome through the real executor on the kinematic robot."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from app.maps import GridMap, tile_free
from app.pipeline.behaviour.executor import Executor, ExecutorMode
from app.pipeline.behaviour.instructions import InstructionKind
from app.pipeline.behaviour.recovery_trees import all_trees, known_tree_names
from app.pipeline.detection.bank import DetectorBank
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.kinematic import KinematicRobot
from app.pipeline.recovery.controller import RecoveryController, ResponderState
from app.pipeline.recovery.fmea import Solution, SolutionKind, load_fmea
from app.pipeline.recovery.records import ResponseOutcome
from app.pipeline.recovery.responders import default_responders
from app.pipeline.recovery.responders.base import ResponseContext, ResponseError
from app.pipeline.recovery.responders.stranding import HighCentredResponder
from app.pipeline.robot_io import Pose2D

FMEA = load_fmea(Path(__file__).resolve().parents[2] / "fmea.json", known_trees=known_tree_names())
SOLUTION = Solution(SolutionKind.BT, tree="back_off_and_cross_perpendicularly")

# Two rooms joined by a two-cell door in row 6 (a vertical passage: the threshold runs along
# the row, left to right).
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
DOOR = ((6, 4), (6, 5))


def house() -> GridMap:
    """HOUSE at 5 cm pixels (7 to a cell), so the map's walls are where a real map has them."""
    coarse = GridMap.from_text(HOUSE)
    tile = 7
    pixel_free = np.kron(coarse.free, np.ones((tile, tile), dtype=bool))
    return GridMap(
        name="house",
        free=tile_free(pixel_free, tile),
        dock=coarse.dock,
        cell_size=coarse.cell_size,
        resolution=coarse.cell_size / tile,
        tile_px=tile,
        pixel_free=pixel_free,
    )


def stranded(grid: GridMap, cell, yaw: float) -> ResponseContext:
    """The detection the high-centred detector makes: the robot's cell, its wheel readings."""
    detection = Detection(
        Cause.HIGH_CENTRED,
        (cell,),
        {"rule": "wheel_drop_no_progress", "wheel_drop": [True, True]},
        12.0,
        robot_cell=cell,
    )
    x, y = grid.cell_to_world(cell)
    return ResponseContext(grid, detection, SOLUTION, cell, Pose2D(x, y, yaw))


def test_stranded_in_a_doorway_it_backs_off_checks_the_wheels_then_crosses_square_on():
    grid = house()
    # Heading down and left through the door, 30 degrees off its threshold (came from the right).
    plan = HighCentredResponder().plan(stranded(grid, (6, 4), -math.radians(150)))
    kinds = [ins.kind for ins in plan.instructions]
    assert kinds[:2] == [InstructionKind.DRIVE, InstructionKind.CHECK_WHEELS_DOWN]
    back = plan.instructions[0]
    assert -0.30 <= back.distance_m < -0.05 and 0 < back.speed <= 0.10
    # Then off the door cells to the approach cell, a turn square on, and straight across.
    turn = kinds.index(InstructionKind.TURN_TO)
    assert set(kinds[2:turn]) <= {InstructionKind.MOVE}
    assert all(ins.cell not in DOOR for ins in plan.instructions[2:turn])
    assert plan.instructions[turn].heading == pytest.approx(-math.pi / 2)  # down, across
    across = [ins.cell for ins in plan.instructions[turn + 1 :]]
    assert len({c for _, c in across}) == 1 and {(6, across[0][1])} <= set(DOOR)
    assert across[-1][0] > 6  # ends in the hall below, where the robot was heading
    assert plan.details["doorway"] == [list(c) for c in DOOR]
    assert plan.details["travel"] == "down"


def test_stranded_away_from_any_doorway_it_backs_off_and_hands_back_to_coverage():
    grid = house()
    plan = HighCentredResponder().plan(stranded(grid, (2, 3), 0.0))
    assert [ins.kind for ins in plan.instructions] == [
        InstructionKind.DRIVE,
        InstructionKind.CHECK_WHEELS_DOWN,
    ]
    assert plan.instructions[0].distance_m == pytest.approx(-0.30)
    assert plan.details["doorway"] is None


def test_with_a_wall_right_behind_it_the_back_off_cannot_be_planned():
    grid = house()
    # In the left column, facing east: the wall is behind the robot.
    with pytest.raises(ResponseError, match="no room to back off"):
        HighCentredResponder().plan(stranded(grid, (2, 1), 0.0))


def recover(fakes, freed_by_backing_off: bool):
    """A robot stranded in the doorway; the real executor and controller take it from there.
    `freed_by_backing_off`: the wheels come down once it reverses (else the ridge holds it)."""
    grid = house()
    x, y = grid.cell_to_world((6, 4))
    robot = KinematicRobot(grid, pose=Pose2D(x, y, -math.radians(150)))
    ex = Executor(
        robot,
        grid,
        lambda start, cleaned: fakes.greedy_plan(grid, start, cleaned),
        lambda a, b: fakes.bfs_path(grid, a, b),
        trees=all_trees(),
    )
    bank = DetectorBank({})
    ctl = RecoveryController(FMEA, default_responders(), ex, grid, replan=True, detectors=bank)
    ex.start()
    robot.held, robot.wheels_dropped = True, (True, True)
    # What the high-centred detector reports (tests/pipeline/test_sensor_detectors.py).
    bank.inject(Cause.HIGH_CENTRED, [(6, 4)], evidence={"rule": "wheel_drop_no_progress"})
    for tick in range(2000):
        obs = Observation.read(robot, grid, tick=tick, planned_cells=ex.planned_cells())
        ctl.tick(obs, bank.run(obs))
        reversing = ex.motion.command[0] < 0
        if freed_by_backing_off and ctl.state is ResponderState.RECOVERING and reversing:
            robot.held, robot.wheels_dropped = False, (False, False)
        ex.tick()
        robot.advance(0.05)
        if ctl.responses and (ctl.responses[0].outcome is not None or ctl.pending_intervention):
            if ctl.state is not ResponderState.RECOVERING:
                break
    return ex, ctl


def test_backed_off_with_its_wheels_down_the_recovery_succeeds_and_coverage_goes_on(fakes):
    ex, ctl = recover(fakes, freed_by_backing_off=True)
    (record,) = ctl.responses
    assert record.detection.cause is Cause.HIGH_CENTRED
    assert record.tree == "back_off_and_cross_perpendicularly"
    assert record.outcome is ResponseOutcome.SUCCEEDED
    assert ctl.interventions == [] and ex.mode is ExecutorMode.COVERAGE


def test_still_on_the_ridge_after_backing_off_the_recovery_fails_and_asks_honestly(fakes):
    ex, ctl = recover(fakes, freed_by_backing_off=False)
    (record,) = ctl.responses
    assert record.outcome is ResponseOutcome.FAILED
    (intervention,) = ctl.interventions
    assert intervention.cause == "high_centred"
    assert "stranded on a ridge" in intervention.message and "lift it off" in intervention.message
    assert "upright" not in intervention.message
    assert ctl.state is ResponderState.AWAITING_INTERVENTION
