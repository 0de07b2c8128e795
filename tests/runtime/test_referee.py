"""Referee: no-progress watch, tilt, labels from anomaly cells, timeout."""

from __future__ import annotations

from app.geometry import tilt_from_quat as tilt_of
from app.maps import GridMap
from app.pipeline.kinematic import KinematicRobot
from app.pipeline.robot_io import Pose2D
from app.runtime.referee import AnomalyCells, FailureReason, Referee

GRID = GridMap.from_text("########\n#......#\n#..D...#\n#......#\n########")


def watch(referee, robot, seconds, goal_active=True, v=0.0):
    robot.set_body_velocity(v, 0.0)
    for _ in range(int(seconds * 20)):
        robot.advance(0.05)
        verdict = referee.update(robot, goal_active=goal_active)
        if verdict is not None:
            return verdict
    return None


def test_tilt_of_quaternion():
    assert tilt_of((1.0, 0.0, 0.0, 0.0)) == 0.0
    assert abs(tilt_of((0.0, 1.0, 0.0, 0.0)) - 3.14159) < 1e-4


def test_no_progress_for_20_s_with_a_goal_is_stuck():
    robot = KinematicRobot(GRID)
    referee = Referee(GRID)
    assert watch(referee, robot, 19.0) is None
    verdict = watch(referee, robot, 2.0)
    assert verdict is not None and verdict.reason is FailureReason.STUCK
    assert 20.0 <= verdict.sim_time <= 20.2


def test_no_clock_without_a_goal_and_moving_is_progress():
    robot = KinematicRobot(GRID)
    referee = Referee(GRID)
    assert watch(referee, robot, 40.0, goal_active=False) is None
    x, y = GRID.cell_to_world((2, 1))
    robot.place(Pose2D(x, y, 0.0))
    # 0.03 m/s: a new cell every ~12 s, so never 20 s without progress.
    assert watch(referee, robot, 60.0, v=0.03) is None


def test_labels_use_the_anomaly_cells():
    cells = [AnomalyCells(FailureReason.STUCK_ON_DOORWAY, ((1, 4),))]
    referee = Referee(GRID, anomaly_cells=lambda: cells)
    verdict = watch(referee, KinematicRobot(GRID), 21.0)
    assert verdict.reason is FailureReason.STUCK_ON_DOORWAY
    cells = [AnomalyCells(FailureReason.STUCK_ON_CABLE, ((3, 2), (3, 3)))]
    referee = Referee(GRID, anomaly_cells=lambda: cells)
    assert watch(referee, KinematicRobot(GRID), 21.0).reason is FailureReason.STUCK_ON_CABLE
    cells = [AnomalyCells(FailureReason.STUCK_ON_CABLE, ((1, 6),))]
    referee = Referee(GRID, anomaly_cells=lambda: cells)
    assert watch(referee, KinematicRobot(GRID), 21.0).reason is FailureReason.STUCK


def test_tilt_or_no_wheels_is_wheels_off_ground_after_half_a_second():
    robot = KinematicRobot(GRID)
    referee = Referee(GRID)
    robot.tilt = 0.3
    assert watch(referee, robot, 2.0) is None
    robot.tilt = 0.5
    verdict = watch(referee, robot, 1.0)
    assert verdict.reason is FailureReason.WHEELS_OFF_GROUND and verdict.sim_time >= 2.5
    robot = KinematicRobot(GRID)
    referee = Referee(GRID)
    robot.wheels_on_floor = (False, False)
    assert watch(referee, robot, 1.0).reason is FailureReason.WHEELS_OFF_GROUND
    # Upright but beached on a threshold: stuck on the doorway.
    referee = Referee(
        GRID, anomaly_cells=lambda: [AnomalyCells(FailureReason.STUCK_ON_DOORWAY, ((2, 3),))]
    )
    assert watch(referee, robot, 1.0).reason is FailureReason.STUCK_ON_DOORWAY


def test_timeout():
    referee = Referee(GRID, max_sim_s=5.0)
    verdict = watch(referee, KinematicRobot(GRID), 6.0, goal_active=False)
    assert verdict.reason is FailureReason.TIMEOUT
