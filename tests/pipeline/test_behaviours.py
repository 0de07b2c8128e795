"""Behaviour library: each behaviour ticked on its own against the kinematic robot."""

from __future__ import annotations

import math

import py_trees
from py_trees.common import Status

from app.maps import GridMap
from app.pipeline.behaviour import blackboard as keys
from app.pipeline.behaviour.behaviours import (
    BEHAVIOURS,
    BehaviourContext,
    CancelGoal,
    CheckIfFinished,
    FaceClosestWall,
    FollowWall,
    GoTo,
    MoveForward,
    MoveTowardsObs,
    PlanRoute,
    ProcessRoute,
)
from app.pipeline.behaviour.instructions import Instruction, InstructionKind, Move
from app.pipeline.control.follower import MotionController
from app.pipeline.kinematic import KinematicRobot
from app.pipeline.robot_io import Pose2D

NS = "/test_behaviours"


def setup(behaviour, grid, fakes, pose=None):
    robot = KinematicRobot(grid, pose)
    ctx = BehaviourContext(
        robot=robot,
        motion=MotionController(robot),
        grid=grid,
        plan_route=lambda start, cleaned: fakes.greedy_plan(grid, start, cleaned),
        path_to=lambda a, b: fakes.bfs_path(grid, a, b),
    )
    behaviour.setup(context=ctx)
    return ctx, robot


def tick_until_done(behaviour, ctx, robot, max_ticks=2000):
    for _ in range(max_ticks):
        behaviour.tick_once()
        ctx.motion.tick()
        robot.advance(0.05)
        if behaviour.status is not Status.RUNNING:
            return behaviour.status
    return behaviour.status


def test_table_4_1_is_complete():
    assert sorted(BEHAVIOURS) == [
        "cancel_goal",
        "check_if_finished",
        "face_closest_wall",
        "follow_wall",
        "go_to",
        "move_forward",
        "move_towards_obs",
        "plan_route",
        "process_route",
    ]


def test_plan_route_writes_instructions_and_skips_when_planned(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    plan = PlanRoute(NS)
    ctx, _ = setup(plan, grid, fakes)
    bb = keys.writer(NS)
    bb.set(keys.PLANNED, False)
    plan.tick_once()
    assert plan.status is Status.SUCCESS
    instructions = bb.get(keys.INSTRUCTIONS)
    assert len(instructions) >= grid.reachable_count - 1 and bb.get(keys.CURSOR) == 0
    bb.set(keys.INSTRUCTIONS, [])
    plan.tick_once()  # planned is now True: nothing changes
    assert bb.get(keys.INSTRUCTIONS) == []


def test_process_route_joins_moves_and_separates_other_kinds(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    process = ProcessRoute(NS)
    setup(process, grid, fakes)
    bb = keys.writer(NS)
    instructions = [
        Instruction.step(Move.RIGHT, (6, 3)),
        Instruction.step(Move.RIGHT, (6, 4)),
        Instruction.turn_to(1.0),
        Instruction.step(Move.UP, (5, 4)),
    ]
    bb.set(keys.INSTRUCTIONS, instructions)
    bb.set(keys.CURSOR, 0)
    process.tick_once()
    goal = bb.get(keys.GOAL)
    assert (goal.kind, goal.first, goal.count, goal.waypoints) == (
        InstructionKind.MOVE,
        0,
        2,
        ((6, 3), (6, 4)),
    )
    bb.set(keys.CURSOR, 2)
    process.tick_once()
    assert bb.get(keys.GOAL).kind is InstructionKind.TURN_TO
    bb.set(keys.CURSOR, 4)
    process.tick_once()
    assert process.status is Status.FAILURE


def test_go_to_advances_the_cursor_cell_by_cell(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    seq = py_trees.composites.Sequence("s", memory=True, children=[ProcessRoute(NS), GoTo(NS)])
    go_to = seq.children[1]
    ctx, robot = setup(seq.children[0], grid, fakes)
    go_to.setup(context=ctx)
    bb = keys.writer(NS)
    cells = [(6, 3), (6, 4), (5, 4), (4, 4)]
    moves = [Move.RIGHT, Move.RIGHT, Move.UP, Move.UP]
    bb.set(keys.INSTRUCTIONS, [Instruction.step(m, c) for m, c in zip(moves, cells, strict=True)])
    bb.set(keys.CURSOR, 0)
    cursors = []
    for _ in range(400):
        seq.tick_once()
        ctx.motion.tick()
        robot.advance(0.05)
        cursors.append(bb.get(keys.CURSOR))
        if seq.status is not Status.RUNNING:
            break
    assert seq.status is Status.SUCCESS
    assert cursors[-1] == 4 and cursors == sorted(cursors) and len(set(cursors)) == 5
    assert grid.world_to_cell(robot.pose().x, robot.pose().y) == (4, 4)


def test_go_to_a_fixed_cell_and_interrupting_it_cancels_the_goal(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    go = GoTo(target=(1, 9))
    ctx, robot = setup(go, grid, fakes)
    for _ in range(10):
        go.tick_once()
        ctx.motion.tick()
        robot.advance(0.05)
    assert ctx.motion.active
    go.stop(Status.INVALID)
    assert not ctx.motion.active
    go.tick_once()  # re-initialises: plans from where it is now
    assert tick_until_done(go, ctx, robot) is Status.SUCCESS
    assert grid.world_to_cell(robot.pose().x, robot.pose().y) == (1, 9)


def test_check_if_finished(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    check = CheckIfFinished(NS)
    setup(check, grid, fakes)
    bb = keys.writer(NS)
    bb.set(keys.INSTRUCTIONS, [Instruction.wait(1.0)])
    bb.set(keys.CURSOR, 0)
    check.tick_once()
    assert check.status is Status.FAILURE
    bb.set(keys.CURSOR, 1)
    check.tick_once()
    assert check.status is Status.SUCCESS


def test_move_forward_and_cancel_goal(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    forward = MoveForward(speed=0.2, duration_s=1.0)
    ctx, robot = setup(forward, grid, fakes)
    x0 = robot.pose().x
    assert tick_until_done(forward, ctx, robot) is Status.SUCCESS
    assert 0.15 < robot.pose().x - x0 < 0.21
    cancel = CancelGoal()
    cancel.setup(context=ctx)
    ctx.motion.hold_velocity(0.2, 0.0, 10.0)
    cancel.tick_once()
    assert cancel.status is Status.SUCCESS and not ctx.motion.active


def test_face_closest_wall_and_move_towards_it(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    face = FaceClosestWall()
    x, y = grid.cell_to_world((1, 2))  # the top wall is half a cell away, the others further
    ctx, robot = setup(face, grid, fakes, Pose2D(x, y, 0.0))
    assert tick_until_done(face, ctx, robot) is Status.SUCCESS
    assert abs(robot.pose().yaw - math.pi / 2) < 0.1
    towards = MoveTowardsObs(bearing=-math.pi / 2, stop_distance=0.1)  # east: the partition
    towards.setup(context=ctx)
    assert tick_until_done(towards, ctx, robot) is Status.SUCCESS
    partition_x = grid.cell_to_world((1, 5))[0] - grid.cell_size / 2
    assert 0.2 < partition_x - robot.pose().x < 0.33


def test_follow_wall_until_it_ends(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    follow = FollowWall(side="left", distance=0.0)
    x, y = grid.cell_to_world((1, 4))
    # Heading south with the partition (column 5) on the left; it ends at the doorway (row 3).
    ctx, robot = setup(follow, grid, fakes, Pose2D(x, y, -math.pi / 2))
    assert tick_until_done(follow, ctx, robot) is Status.SUCCESS
    row, col = grid.world_to_cell(robot.pose().x, robot.pose().y)
    assert col == 4 and row in (2, 3)
