"""The cliff detector on the kinematic robot: a hole in the fake's floor under a front sensor."""

from __future__ import annotations

import math

import pytest

from app.maps import GridMap
from app.pipeline.detection.base import Cause, Observation
from app.pipeline.detection.cliff import CLEAR_TICKS, DROP_M, CliffDetector, depth_below_floor
from app.pipeline.kinematic import KinematicRobot
from app.pipeline.robot_io import CLIFF_SENSOR_POSITIONS, CliffScan, Pose2D

ROOM = GridMap.from_text(
    "\n".join(["#########", "#D......#", "#.......#", "#.......#", "#########"])
)
TICK = 0.05


def drive(robot: KinematicRobot, detector: CliffDetector, seconds: float, speed: float = 0.3):
    found = []
    robot.set_body_velocity(speed, 0.0)
    for tick in range(round(seconds / TICK)):
        obs = Observation.read(robot, ROOM, tick=tick, sensing=True)
        detection = detector.detect(obs)
        if detection is not None:
            found.append((detection, obs.pose))
        robot.advance(TICK)
    return found


def robot_at(cell: tuple[int, int], yaw: float = 0.0) -> KinematicRobot:
    x, y = ROOM.cell_to_world(cell)
    return KinematicRobot(ROOM, Pose2D(x, y, yaw))


def test_a_hole_ahead_fires_once_with_its_cell_before_the_centre_reaches_it():
    robot, detector = robot_at((2, 1)), CliffDetector(ROOM)
    robot.holes = {(2, 4)}
    found = drive(robot, detector, 3.0)
    (detection, pose) = found[0]
    assert detection.cause is Cause.SHEAR_CLIFF
    assert detection.cells == ((2, 4),)
    assert detection.evidence["sensors"] == [1, 2]  # the two inner sensors, head on
    edge_x = ROOM.cell_to_world((2, 4))[0] - ROOM.cell_size / 2
    reach = max(x for x, _, _ in CLIFF_SENSOR_POSITIONS)
    assert edge_x - reach <= pose.x < edge_x - reach + 0.3 * TICK + 1e-9
    # The fake drives on over the hole: still one detection for the one episode.
    assert len(found) == 1


def test_it_rearms_after_half_a_second_over_floor():
    robot, detector = robot_at((2, 2)), CliffDetector(ROOM)
    robot.holes = {(2, 4)}
    assert len(drive(robot, detector, 1.3)) == 1
    # Standing with the sensors over the edge: the same episode.
    assert drive(robot, detector, 0.5, speed=0.0) == []
    robot.holes = set()  # floor again under every sensor, as after a retreat
    assert drive(robot, detector, (CLEAR_TICKS - 1) * TICK, speed=0.0) == []
    robot.holes = {(2, 4)}
    assert drive(robot, detector, TICK, speed=0.0) == []  # one tick short of re-arming
    robot.holes = set()
    assert drive(robot, detector, CLEAR_TICKS * TICK, speed=0.0) == []
    robot.holes = {(2, 4)}
    assert len(drive(robot, detector, 0.5, speed=0.0)) == 1


def test_a_hole_beside_the_lane_is_never_read_and_a_tipped_robot_is_not_a_cliff():
    robot, detector = robot_at((1, 1)), CliffDetector(ROOM)
    robot.holes = {(2, c) for c in range(2, 8)}
    assert drive(robot, detector, 2.0) == []
    tipped = robot_at((2, 3))
    tipped.holes, tipped.tilt = {(2, 4)}, 1.2
    assert drive(tipped, CliffDetector(ROOM), 0.5, speed=0.0) == []


def test_without_the_cliff_sensors_it_refuses():
    obs = Observation.read(robot_at((2, 2)), ROOM, tick=0)
    with pytest.raises(ValueError, match="sensing=True"):
        CliffDetector(ROOM).detect(obs)


def pitch_quat(pitch: float) -> tuple[float, float, float, float]:
    """Nose up by `pitch` (rad): a rotation about the body's y axis, (w, x, y, z)."""
    return (math.cos(-pitch / 2.0), 0.0, math.sin(-pitch / 2.0), 0.0)


def test_a_reading_is_judged_at_the_robots_pitch():
    level = (0.028,) * 4
    assert depth_below_floor(CliffScan(CLIFF_SENSOR_POSITIONS, level, 0.1), pitch_quat(0.0)) == (
        pytest.approx([0.0] * 4, abs=1e-12)
    )
    # The wheels up a threshold, nose up 0.21 rad, as the sim reads it at 0.3 m/s: the front
    # readings lengthen to 0.080-0.088 m and end under 3 cm below the plane through the body
    # origin, more than DROP_M below it judged level.
    climbing = CliffScan(CLIFF_SENSOR_POSITIONS, (0.080, 0.088, 0.088, 0.080), 0.1)
    assert max(depth_below_floor(climbing, pitch_quat(0.21))) < 0.03
    assert min(depth_below_floor(climbing, pitch_quat(0.0))) > DROP_M


def test_a_pitched_robot_rides_without_a_cliff_and_still_finds_a_hole():
    robot, detector = robot_at((2, 1)), CliffDetector(ROOM)
    robot.pitch = -0.2  # nose up (the fake pitches nose down for positive angles)
    obs = Observation.read(robot, ROOM, tick=0, sensing=True)
    assert obs.cliff is not None and max(obs.cliff.ranges) > 0.04  # longer than level
    assert drive(robot, detector, 0.5, speed=0.0) == []
    robot.holes = {(2, 4)}
    (detection, _), *_ = drive(robot, detector, 3.0)
    assert detection.cells == ((2, 4),)
