"""The path follower on a kinematic robot: corner cutting, cusps, corners, primitives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.geometry import wrap_angle
from app.maps import GridMap, load_map
from app.pipeline.control.clearance import ClearanceMap
from app.pipeline.control.follower import FollowerConfig, GoalStatus, MotionController
from app.pipeline.kinematic import KinematicRobot
from app.pipeline.robot_io import Pose2D

OPEN = GridMap.from_array(np.ones((12, 12), dtype=bool), dock=(6, 6))


def drive(motion: MotionController, robot: KinematicRobot, max_s: float = 60.0) -> list[Pose2D]:
    trace = []
    while motion.active and robot.sim_time < max_s:
        motion.tick()
        robot.advance(0.05)
        trace.append(robot.pose())
    return trace


def crossing_angle(trace: list[Pose2D], y_line: float) -> float:
    """Heading (deg) when the robot's centre first crosses y = y_line going up."""
    for a, b in zip(trace, trace[1:], strict=False):
        if a.y < y_line <= b.y:
            return math.degrees(math.atan2(b.y - a.y, b.x - a.x))
    raise AssertionError("never crossed")


def turn_path(k: int) -> tuple[Pose2D, list[tuple[float, float]], float]:
    """Along row 8 to the right, then up column 6; the door cell is k + 1 cells above the turn.

    Returns the start pose, the waypoints and the y of the door cell's entrance edge.
    """
    cells = [(8, c) for c in range(2, 7)] + [(r, 6) for r in range(7, 1, -1)]
    start = OPEN.cell_to_world(cells[0])
    door_edge_y = OPEN.cell_to_world((8 - k, 6))[1] + OPEN.cell_size / 2
    points = [OPEN.cell_to_world(c) for c in cells[1:]]
    return Pose2D(start[0], start[1], 0.0), points, door_edge_y


@pytest.mark.parametrize(
    ("lookahead", "low", "high"), [(0.25, 66, 78), (0.35, 58, 70), (0.5, 49, 61)]
)
def test_corner_cutting_matches_the_measured_approach_angles(lookahead, low, high):
    # DESIGN.md: 71 / 63 / 55 deg at the strip for a 90-degree turn right before the door.
    start, points, edge_y = turn_path(0)
    robot = KinematicRobot(OPEN, start)
    cfg = FollowerConfig(use_velocity_scaled_lookahead=False, lookahead=lookahead)
    motion = MotionController(robot, cfg)
    motion.follow_path(points)
    angle = crossing_angle(drive(motion, robot), edge_y)
    assert low <= angle <= high
    assert motion.status is GoalStatus.SUCCEEDED


def test_a_turn_two_cells_before_the_door_is_nearly_perpendicular():
    start, points, edge_y = turn_path(1)
    robot = KinematicRobot(OPEN, start)
    motion = MotionController(robot)
    motion.follow_path(points)
    assert crossing_angle(drive(motion, robot), edge_y) > 80


def test_progress_counts_waypoints_and_ends_at_the_last():
    start, points, _ = turn_path(0)
    robot = KinematicRobot(OPEN, start)
    motion = MotionController(robot)
    motion.follow_path(points)
    seen = []
    while motion.active:
        motion.tick()
        robot.advance(0.05)
        seen.append(motion.progress.waypoints_passed)
    assert seen == sorted(seen)
    assert motion.progress.waypoints_passed == len(points)
    end = robot.pose()
    assert math.hypot(end.x - points[-1][0], end.y - points[-1][1]) < 0.06


def test_a_dead_end_is_driven_into_before_turning_back():
    # right 3 cells then straight back: the cusp cell must be reached, not cut.
    cells = [(6, 3), (6, 4), (6, 5), (6, 6), (6, 5), (6, 4)]
    x, y = OPEN.cell_to_world(cells[0])
    robot = KinematicRobot(OPEN, Pose2D(x, y, 0.0))
    motion = MotionController(robot)
    motion.follow_path([OPEN.cell_to_world(c) for c in cells[1:]])
    trace = drive(motion, robot)
    cusp_x = OPEN.cell_to_world((6, 6))[0]
    assert max(p.x for p in trace) > cusp_x - 0.06


def test_room_corners_are_reached_but_open_turns_are_cut():
    grid = GridMap.from_text(
        """
        #######
        #.....#
        #.....#
        #.D...#
        #######
        """.replace(" ", "")
    )
    clearance = ClearanceMap(grid)
    # Along the top row into the top-right corner, then down: a wall outside the turn.
    corner = grid.cell_to_world((1, 5))
    x, y = grid.cell_to_world((1, 1))
    robot = KinematicRobot(grid, Pose2D(x, y, 0.0))
    motion = MotionController(robot, clearance=clearance)
    motion.follow_path([grid.cell_to_world(c) for c in [(1, 2), (1, 3), (1, 4), (1, 5), (2, 5)]])
    trace = drive(motion, robot)
    assert min(math.hypot(p.x - corner[0], p.y - corner[1]) for p in trace) < 0.14
    # The same turn in the open (no walls): cut by more than 0.1 m.
    robot = KinematicRobot(OPEN, Pose2D(*OPEN.cell_to_world((4, 2)), 0.0))
    motion = MotionController(robot, clearance=ClearanceMap(OPEN))
    open_corner = OPEN.cell_to_world((4, 6))
    motion.follow_path(
        [OPEN.cell_to_world(c) for c in [(4, 3), (4, 4), (4, 5), (4, 6), (5, 6), (6, 6)]]
    )
    trace = drive(motion, robot)
    assert min(math.hypot(p.x - open_corner[0], p.y - open_corner[1]) for p in trace) > 0.06


def test_waypoints_beside_a_wall_are_shifted_off_it():
    grid = load_map("custom_house")
    clearance = ClearanceMap(grid)
    x, y = grid.cell_to_world((4, 23))  # a wall block directly above, open floor below
    sx, sy = clearance.keep_clear((x, y), 0.215, 0.04)
    assert y - 0.041 < sy < y - 0.01
    assert abs(sx - x) < 0.011
    here = clearance.at(np.array([x]), np.array([y]))[0]
    assert clearance.at(np.array([sx]), np.array([sy]))[0] > here


def test_drive_turn_and_hold_velocity():
    robot = KinematicRobot(OPEN, Pose2D(*OPEN.cell_to_world((6, 6)), 0.0))
    motion = MotionController(robot)
    motion.drive(-0.3, 0.1)
    drive(motion, robot)
    assert robot.pose().x == pytest.approx(OPEN.cell_to_world((6, 6))[0] - 0.3, abs=0.01)
    motion.turn_to(math.pi / 2)
    drive(motion, robot)
    assert abs(wrap_angle(robot.pose().yaw - math.pi / 2)) < 0.05
    t0 = robot.sim_time
    motion.hold_velocity(0.0, 0.0, 1.0)
    drive(motion, robot)
    assert robot.sim_time - t0 == pytest.approx(1.0, abs=0.06)
    assert motion.status is GoalStatus.SUCCEEDED


def test_cancel_stops_the_robot():
    robot = KinematicRobot(OPEN, Pose2D(*OPEN.cell_to_world((6, 2)), 0.0))
    motion = MotionController(robot)
    motion.follow_path([OPEN.cell_to_world((6, 9))])
    for _ in range(20):
        motion.tick()
        robot.advance(0.05)
    assert robot.velocity[0] > 0.1
    motion.cancel()
    assert motion.status is GoalStatus.CANCELLED
    assert robot.velocity == (0.0, 0.0)
