"""The fallback for errors nobody listed: the progress checker, the generic recovery, and the
blocked cells in the robot's map. Pure logic: no MuJoCo."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from app.maps import GridMap, without_cells
from app.pipeline.behaviour.instructions import InstructionKind
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.progress import ProgressChecker
from app.pipeline.planning.coverage import plan_coverage
from app.pipeline.planning.route_planners import planners_avoiding
from app.pipeline.recovery.fmea import Solution, SolutionKind
from app.pipeline.recovery.memory import DetectionMemory
from app.pipeline.recovery.responders import ResponseContext, ResponseError, RetreatResponder
from app.pipeline.recovery.responders.manual import ManualResponder
from app.pipeline.recovery.responders.surface import CROSSING_SPEED_M_S, SurfaceChangeResponder
from app.pipeline.robot_io import Contacts, ImuReading, LidarScan, Pose2D

ROOM = "\n".join(["##########"] + ["#........#"] * 2 + ["#D.......#"] + ["#........#"] * 2)
ROOM += "\n##########"
GRID = GridMap.from_text(ROOM, name="room")
TICK = 0.05


def lidar(t: float, object_m: float | None) -> LidarScan:
    """A scan that sees nothing but an object's face `object_m` ahead (within +-10 degrees)."""
    angles = np.linspace(-math.pi, math.pi, 180, endpoint=False)
    ranges = np.full(180, 8.0)
    if object_m is not None:
        ranges[np.abs(angles) <= math.radians(10)] = object_m
    return LidarScan(angles=angles, ranges=ranges, max_range=8.0, sim_time=t)


def observe(
    t: float, x: float, *, goal: bool | None = True, yaw: float = 0.0, object_m: float | None = 0.2
) -> Observation:
    y = GRID.cell_to_world(GRID.dock)[1]
    return Observation(
        tick=round(t / TICK),
        sim_time=t,
        pose=Pose2D(x, y, yaw),
        imu=ImuReading((1.0, 0.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0)),
        contacts=Contacts(True, (True, True)),
        cell=GRID.world_to_cell(x, y),
        odometry=(t * 0.3, t * 0.3),
        lidar=lidar(t, object_m),
        goal_active=goal,
    )


def watch(checker: ProgressChecker, seconds: float, x_of, **kwargs) -> list[Detection]:
    found = []
    for k in range(round(seconds / TICK) + 1):
        d = checker.detect(observe(k * TICK, x_of(k * TICK), **kwargs))
        if d is not None:
            found.append(d)
    return found


def test_no_progress_for_ten_seconds_with_a_goal_fires_and_names_the_object_s_cell():
    checker = ProgressChecker(GRID)
    x0 = GRID.cell_to_world((3, 3))[0]
    (found,) = watch(checker, 12.0, lambda t: x0 + 0.001 * t)
    assert found.cause is Cause.NO_PROGRESS
    assert found.sim_time == 10.0
    assert found.cells == ((3, 4),)  # where the lidar sees a face the map does not have
    assert found.evidence["rule"] == "no_progress" and found.evidence["progress_m"] < 0.1
    assert found.evidence["wheel_travel_m"] > 2.5  # the wheels kept turning


def test_moving_robots_and_robots_without_a_goal_never_fire():
    x0 = GRID.cell_to_world((3, 2))[0]
    assert watch(ProgressChecker(GRID), 30.0, lambda t: x0 + 0.012 * t) == []  # slow but going
    assert watch(ProgressChecker(GRID), 30.0, lambda t: x0, goal=False) == []  # waiting
    assert watch(ProgressChecker(GRID), 30.0, lambda t: x0, goal=None) == []  # nobody said


def test_still_stuck_it_fires_again_one_window_later():
    x0 = GRID.cell_to_world((3, 3))[0]
    found = watch(ProgressChecker(GRID), 21.0, lambda t: x0)
    assert [d.sim_time for d in found] == [10.0, 20.0]


def test_no_cell_is_named_for_a_wall_the_map_has_or_when_nothing_is_seen():
    x = GRID.cell_to_world((3, 8))[0]
    wall = x + 0.5 * GRID.cell_size  # the east wall's face, as the lidar sees it
    (found,) = watch(ProgressChecker(GRID), 10.0, lambda t: x, object_m=wall - x)
    assert found.cells == ()
    x0 = GRID.cell_to_world((3, 3))[0]
    (blind,) = watch(ProgressChecker(GRID), 10.0, lambda t: x0, object_m=None)
    assert blind.cells == ()  # stuck on nothing it can see: no cell is to blame
    assert ProgressChecker(None).blocking_cells(observe(0.0, x0)) == ()  # no map, no cells


def context(seen: int = 1) -> ResponseContext:
    x, y = GRID.cell_to_world((3, 3))
    detection = Detection(Cause.NO_PROGRESS, ((3, 4),), {}, 10.0, robot_cell=(3, 3))
    return ResponseContext(
        grid=GRID,
        detection=detection,
        solution=Solution(SolutionKind.BT, tree="retreat_and_navigate_around"),
        robot_cell=(3, 3),
        pose=Pose2D(x, y, 0.0),
        seen=seen,
    )


def test_the_generic_recovery_backs_up_turns_away_and_blocks_the_cell():
    plan = RetreatResponder().plan(context())
    kinds = [ins.kind.value for ins in plan.instructions]
    assert kinds == ["drive", "turn_to"]
    assert plan.instructions[0].distance_m < 0
    assert abs(abs(plan.instructions[1].heading) - math.pi / 2) < 1e-9  # a quarter turn
    assert plan.blocks == ((3, 4),) and plan.replan is True
    assert "Robot stuck at cell [3, 4]" in (plan.failure_message or "")


def test_stuck_twice_in_one_place_asks_a_person_naming_the_cell():
    plan = RetreatResponder().plan(context(seen=2))
    assert plan.tree == "await_manual_intervention"
    assert plan.intervention == "Robot stuck at cell [3, 4], please help, then acknowledge"
    assert plan.blocks == ((3, 4),)


def test_memory_keeps_blocked_cells_per_anomaly():
    memory = DetectionMemory()
    entry = memory.remember(Detection(Cause.NO_PROGRESS, ((3, 4),), {}, 10.0))
    memory.block(entry, [(3, 4)])
    again = Detection(Cause.NO_PROGRESS, ((2, 4),), {}, 30.0)
    assert memory.match(again) is entry  # a cell away: the same place
    assert memory.blocked() == {(3, 4)}
    assert entry.to_dict()["blocked"] == [[3, 4]]


def test_plans_never_enter_blocked_cells_and_drop_what_they_cut_off():
    blocked = {(1, 4), (2, 4), (3, 4), (4, 4), (5, 4)}  # a wall of boxes across the room
    plan_route, path_to = planners_avoiding(GRID, frozenset, blocked=lambda: blocked)
    instructions = plan_route(GRID.dock, frozenset())
    visited = {ins.cell for ins in instructions if ins.cell is not None}
    assert not visited & blocked
    assert max(c for _, c in visited) == 3  # the far side is cut off: no target there
    robots_map = without_cells(GRID, blocked)
    assert set(robots_map.reachable_cells()) == {c for c in GRID.reachable_cells() if c[1] < 4}
    assert set(plan_coverage(robots_map, GRID.dock).cells) == set(robots_map.reachable_cells())
    assert not set(path_to(GRID.dock, (1, 1))) & blocked


def test_a_manual_message_names_where_the_anomaly_was_sensed():
    ctx = context()
    row = Solution(SolutionKind.MANUAL, message="Remove object at {cell}")
    plan = ManualResponder().plan(dataclasses.replace(ctx, solution=row))
    assert plan.intervention == "Remove object at [3, 4]"
    # No cells sensed: the robot's cell when it was detected.
    nowhere = dataclasses.replace(ctx.detection, cells=())
    plan = ManualResponder().plan(dataclasses.replace(ctx, solution=row, detection=nowhere))
    assert plan.intervention == "Remove object at [3, 3]"
    plain = Solution(SolutionKind.MANUAL, message="Place robot upright")
    assert ManualResponder().plan(dataclasses.replace(ctx, solution=plain)).intervention == (
        "Place robot upright"
    )


def test_a_surface_change_is_crossed_square_on_and_slowly_from_where_the_route_meets_it():
    x, y = GRID.cell_to_world((3, 2))
    rug = Detection(Cause.SMALL_SURFACE_CHANGE, ((3, 5),), {}, 10.0, robot_cell=(3, 2))
    ctx = ResponseContext(
        grid=GRID,
        detection=rug,
        solution=Solution(SolutionKind.BT, tree="perpendicular_alignment_and_speed"),
        robot_cell=(3, 2),
        pose=Pose2D(x, y, 0.0),
        planned_cells=((3, 3), (3, 4), (3, 5), (3, 6)),
    )
    plan = SurfaceChangeResponder().plan(ctx)
    kinds = [i.kind for i in plan.instructions]
    assert kinds == [
        InstructionKind.MOVE,
        InstructionKind.MOVE,
        InstructionKind.TURN_TO,
        InstructionKind.DRIVE,
    ]
    turn, drive = plan.instructions[-2:]
    assert turn.heading == 0.0  # east, square on to the rug's west edge
    assert drive.speed == CROSSING_SPEED_M_S and drive.distance_m == 2 * GRID.cell_size
    assert plan.details["approach_cell"] == [3, 4]
    assert plan.details["crossed_cells"] == [[3, 5], [3, 6]]
    assert (3, 5) in plan.traversed_cells
    # Off the route: from the free side nearest the robot.
    off = SurfaceChangeResponder().plan(dataclasses.replace(ctx, planned_cells=()))
    assert off.details["approach_cell"] == [3, 4]
    with pytest.raises(ResponseError):
        SurfaceChangeResponder().plan(
            dataclasses.replace(ctx, detection=dataclasses.replace(rug, cells=()))
        )
