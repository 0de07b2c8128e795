"""The behaviour library (the dissertation's Table 4.1), each a small py_trees Behaviour.

Every behaviour polls: `initialise()` sends a goal to the motion controller (or reads the
blackboard), `update()` returns at once with the goal's status, `terminate()` cancels the goal it
started when the behaviour is interrupted. The work itself (following a path, turning) is done by
`MotionController.tick()`, which the executor calls once per control tick after ticking the tree.

Behaviours receive the shared `BehaviourContext` through `setup(context=...)`, as py_trees
recommends for hardware handles, and talk to each other only through the blackboard keys of
`app.pipeline.behaviour.blackboard`, inside the namespace of the tree they belong to.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Access, Status

from app.geometry import ROBOT_RADIUS_M, wrap_angle
from app.maps import Cell, GridMap, without_cells
from app.pipeline.behaviour import blackboard as keys
from app.pipeline.behaviour.instructions import Instruction, InstructionKind
from app.pipeline.control.follower import GoalStatus, MotionController
from app.pipeline.robot_io import RobotIO

RoutePlanner = Callable[[Cell, frozenset[Cell]], list[Instruction]]
"""(start cell, cells already cleaned) -> coverage instructions ending at the dock."""
PathFinder = Callable[[Cell, Cell], list[Cell]]
"""(from cell, to cell) -> the cells of a shortest path, both ends included."""


@dataclass
class BehaviourContext:
    """What behaviours may use: the robot, its controller, the map and the planners.

    `cleaned` is the pipeline's own estimate of the cells cleaned so far (from the pose it is
    given), maintained by the executor; plan_route passes it to the planner when replanning.
    """

    robot: RobotIO
    motion: MotionController
    grid: GridMap
    plan_route: RoutePlanner
    path_to: PathFinder
    cleaned: set[Cell] = field(default_factory=set)
    on_plan: Callable[[Cell, list[Instruction]], None] | None = None
    """Called after plan_route made a plan (the executor publishes an event)."""
    blocked: Callable[[], Collection[Cell]] = frozenset
    """Cells a recovery marked blocked in the robot's map (never targets, never entered)."""

    def cleanable_cells(self) -> list[Cell]:
        """The reachable cells of the robot's map: the map's, less the blocked cells and
        whatever they cut off from the dock."""
        return without_cells(self.grid, self.blocked()).reachable_cells()

    def current_cell(self) -> Cell:
        pose = self.robot.pose()
        return self.grid.world_to_cell(pose.x, pose.y)


@dataclass(frozen=True)
class Goal:
    """What process_route made of the instructions at the cursor, for go_to to execute.

    A PATH goal covers `count` consecutive instructions starting at `first`: MOVE instructions
    are joined into one path so the follower drives through cells without stopping (as Nav2's
    navigate-through-poses does); a GO_TO instruction becomes the shortest path to its cell.
    """

    kind: InstructionKind
    first: int
    count: int
    waypoints: tuple[Cell, ...] = ()
    instruction: Instruction | None = None

    @property
    def is_path(self) -> bool:
        return self.kind in (InstructionKind.MOVE, InstructionKind.GO_TO)


class _PipelineBehaviour(py_trees.behaviour.Behaviour):
    """Base: holds the context given to `setup` and an optional blackboard namespace."""

    def __init__(self, name: str, namespace: str | None = None) -> None:
        super().__init__(name)
        self.namespace = namespace
        self.context: BehaviourContext | None = None
        self.bb: Any = None
        if namespace is not None:
            self.bb = self.attach_blackboard_client(name=name, namespace=namespace)

    def setup(self, **kwargs: Any) -> None:
        context = kwargs.get("context")
        if not isinstance(context, BehaviourContext):
            raise KeyError(f"{self.name}: setup needs context=BehaviourContext")
        self.context = context

    @property
    def ctx(self) -> BehaviourContext:
        if self.context is None:
            raise RuntimeError(f"{self.name}: setup(context=...) was not called")
        return self.context


class _GoalBehaviour(_PipelineBehaviour):
    """Base of behaviours that run one motion goal: poll it, cancel it when interrupted."""

    def __init__(self, name: str, namespace: str | None = None) -> None:
        super().__init__(name, namespace)
        self._goal_id: int | None = None

    def _own_goal_active(self) -> bool:
        motion = self.ctx.motion
        return self._goal_id is not None and motion.goal_id == self._goal_id and motion.active

    def _goal_status(self) -> Status:
        motion = self.ctx.motion
        if self._goal_id is None or motion.goal_id != self._goal_id:
            # Someone else (cancel_goal, another tree) replaced our goal.
            return Status.FAILURE
        if motion.status is GoalStatus.ACTIVE:
            return Status.RUNNING
        if motion.status is GoalStatus.SUCCEEDED:
            return Status.SUCCESS
        return Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and self.context is not None and self._own_goal_active():
            self.ctx.motion.cancel()
        self._goal_id = None


# -- route handling -------------------------------------------------------------------------


class PlanRoute(_PipelineBehaviour):
    """plan_route: run the coverage planner from the current cell over the cells not cleaned.

    Does nothing (SUCCESS) when the blackboard says the instructions are current (`planned`),
    which is how the executor resumes a paused route without replanning. The planner call is the
    one place a behaviour computes; it takes milliseconds and happens once per (re)plan.
    """

    def __init__(self, namespace: str, name: str = "plan_route") -> None:
        super().__init__(name, namespace)
        for key in (keys.INSTRUCTIONS, keys.CURSOR, keys.PLANNED, keys.GOAL):
            self.bb.register_key(key, access=Access.WRITE)

    def update(self) -> Status:
        if self.bb.exists(keys.PLANNED) and self.bb.get(keys.PLANNED):
            return Status.SUCCESS
        ctx = self.ctx
        start = ctx.current_cell()
        if not ctx.grid.is_reachable(start):
            start = _nearest_reachable(ctx.grid, start)
        try:
            instructions = ctx.plan_route(start, frozenset(ctx.cleaned))
        except ValueError as exc:
            self.feedback_message = f"planner failed: {exc}"
            return Status.FAILURE
        self.bb.set(keys.INSTRUCTIONS, instructions)
        self.bb.set(keys.CURSOR, 0)
        self.bb.set(keys.GOAL, None)
        self.bb.set(keys.PLANNED, True)
        if ctx.on_plan is not None:
            ctx.on_plan(start, instructions)
        self.feedback_message = f"{len(instructions)} instructions from {start}"
        return Status.SUCCESS


class PlanMissed(PlanRoute):
    """plan_missed: once the route is done, plan again over the reachable cells the pipeline's
    own estimate says were never cleaned (the follower cuts corners, and a recovery can leave a
    cell behind); SUCCESS with nothing loaded when there are none. A run that docks with cells
    left dirty is not a success, so one more pass is cheaper than a failed run."""

    def __init__(self, namespace: str, name: str = "plan_missed") -> None:
        super().__init__(namespace, name)

    def update(self) -> Status:
        ctx = self.ctx
        missed = [c for c in ctx.cleanable_cells() if c not in ctx.cleaned]
        if not missed:
            self.feedback_message = "every reachable cell cleaned"
            return Status.SUCCESS
        self.bb.set(keys.PLANNED, False)
        status = super().update()
        if status is Status.SUCCESS:
            self.feedback_message = f"{len(missed)} missed cell(s): {self.feedback_message}"
        return status


class ProcessRoute(_PipelineBehaviour):
    """process_route: turn the instruction(s) at the cursor into a goal for go_to.

    FAILURE when there is nothing left to process.
    """

    def __init__(self, namespace: str, name: str = "process_route") -> None:
        super().__init__(name, namespace)
        self.bb.register_key(keys.INSTRUCTIONS, access=Access.READ)
        self.bb.register_key(keys.CURSOR, access=Access.READ)
        self.bb.register_key(keys.GOAL, access=Access.WRITE)

    def update(self) -> Status:
        instructions: list[Instruction] = self.bb.get(keys.INSTRUCTIONS)
        cursor: int = self.bb.get(keys.CURSOR)
        if cursor >= len(instructions):
            self.feedback_message = "no instruction left"
            return Status.FAILURE
        first = instructions[cursor]
        if first.kind is InstructionKind.MOVE:
            end = cursor
            while end < len(instructions) and instructions[end].kind is InstructionKind.MOVE:
                end += 1
            cells = tuple(ins.cell for ins in instructions[cursor:end] if ins.cell is not None)
            goal = Goal(InstructionKind.MOVE, cursor, end - cursor, waypoints=cells)
        elif first.kind is InstructionKind.GO_TO:
            if first.cell is None:
                raise ValueError(f"instruction {cursor}: GO_TO without a cell")
            goal = Goal(InstructionKind.GO_TO, cursor, 1, waypoints=_route(self.ctx, first.cell))
        else:
            goal = Goal(first.kind, cursor, 1, instruction=first)
        self.bb.set(keys.GOAL, goal)
        self.feedback_message = f"{goal.kind} x{goal.count} from #{cursor}"
        return Status.SUCCESS


def _route(ctx: BehaviourContext, target: Cell) -> tuple[Cell, ...]:
    """Waypoints from the robot's cell to `target` along a shortest path (start excluded)."""
    start = ctx.current_cell()
    if not ctx.grid.is_reachable(start):
        start = _nearest_reachable(ctx.grid, start)
    path = ctx.path_to(start, target) if start != target else [target]
    cells = path[1:] if len(path) > 1 else [target]
    return tuple(cells)


def _nearest_reachable(grid: GridMap, cell: Cell) -> Cell:
    """The reachable cell nearest to `cell` (the pose can sit in a wall cell's edge)."""
    cells = np.argwhere(grid.reachable)
    d = np.abs(cells[:, 0] - cell[0]) + np.abs(cells[:, 1] - cell[1])
    r, c = cells[int(np.argmin(d))]
    return int(r), int(c)


class GoTo(_GoalBehaviour):
    """go_to: execute a goal (the Nav2 action request): the blackboard goal, or a fixed cell.

    With `target` set it drives to that cell along a shortest path (return to the dock);
    otherwise it executes the blackboard's goal from process_route and advances the cursor as
    the follower passes each instruction's cell, so a pause keeps exactly the unfinished ones.
    A CHECK_WHEELS_DOWN goal holds still, then fails if a wheel-drop switch still reads dropped.
    """

    def __init__(
        self, namespace: str | None = None, target: Cell | None = None, name: str = "go_to"
    ) -> None:
        super().__init__(name, namespace)
        self.target = target
        self._goal: Goal | None = None
        if namespace is not None and target is None:
            self.bb.register_key(keys.GOAL, access=Access.READ)
            self.bb.register_key(keys.CURSOR, access=Access.WRITE)

    @property
    def goal(self) -> Goal | None:
        """The goal being executed (None before `initialise`)."""
        return self._goal

    def initialise(self) -> None:
        ctx = self.ctx
        if self.target is not None:
            waypoints = _route(ctx, self.target)
            self._goal = Goal(InstructionKind.GO_TO, 0, 0, waypoints=waypoints)
        else:
            self._goal = self.bb.get(keys.GOAL)
        goal = self._goal
        if goal is None:
            self._goal_id = None
            return
        motion = ctx.motion
        if goal.is_path:
            points = [ctx.grid.cell_to_world(c) for c in goal.waypoints]
            self._goal_id = motion.follow_path(points)
        else:
            ins = goal.instruction
            assert ins is not None
            if ins.kind is InstructionKind.DRIVE:
                self._goal_id = motion.drive(ins.distance_m, ins.speed)
            elif ins.kind is InstructionKind.TURN_TO:
                self._goal_id = motion.turn_to(ins.heading)
            else:
                self._goal_id = motion.hold_velocity(0.0, 0.0, ins.duration_s)

    def update(self) -> Status:
        goal = self._goal
        if goal is None:
            self.feedback_message = "no goal"
            return Status.FAILURE
        status = self._goal_status()
        if status is Status.SUCCESS and goal.kind is InstructionKind.CHECK_WHEELS_DOWN:
            dropped = self.ctx.robot.wheel_drop()
            if any(dropped):
                self.feedback_message = f"wheel drop {list(dropped)}: still off the floor"
                return Status.FAILURE
        if self.target is None:
            if status is Status.SUCCESS:
                self.bb.set(keys.CURSOR, goal.first + goal.count)
            elif status is Status.RUNNING and goal.kind is InstructionKind.MOVE:
                passed = self.ctx.motion.progress.waypoints_passed
                self.bb.set(keys.CURSOR, goal.first + min(passed, goal.count))
        self.feedback_message = f"{self.ctx.motion.progress.distance_remaining:.2f} left"
        return status


class CheckIfFinished(_PipelineBehaviour):
    """check_if_finished: SUCCESS when every instruction is done, else FAILURE."""

    def __init__(self, namespace: str, name: str = "check_if_finished") -> None:
        super().__init__(name, namespace)
        self.bb.register_key(keys.INSTRUCTIONS, access=Access.READ)
        self.bb.register_key(keys.CURSOR, access=Access.READ)

    def update(self) -> Status:
        left = len(self.bb.get(keys.INSTRUCTIONS)) - self.bb.get(keys.CURSOR)
        self.feedback_message = f"{left} instructions left"
        return Status.SUCCESS if left <= 0 else Status.FAILURE


class CancelGoal(_PipelineBehaviour):
    """cancel_goal: cancel whatever the motion controller is doing (Nav2 cancel request)."""

    def __init__(self, name: str = "cancel_goal") -> None:
        super().__init__(name)

    def update(self) -> Status:
        self.ctx.motion.cancel()
        return Status.SUCCESS


# -- motion primitives ----------------------------------------------------------------------


class MoveForward(_GoalBehaviour):
    """move_forward: drive forwards at `speed` m/s for `duration_s` sim seconds."""

    def __init__(self, speed: float, duration_s: float, name: str = "move_forward") -> None:
        super().__init__(name)
        self.speed = speed
        self.duration_s = duration_s

    def initialise(self) -> None:
        self._goal_id = self.ctx.motion.hold_velocity(self.speed, 0.0, self.duration_s)

    def update(self) -> Status:
        return self._goal_status()


class FaceClosestWall(_GoalBehaviour):
    """face_closest_wall: find the nearest lidar return and turn in place to face it."""

    def __init__(self, name: str = "face_closest_wall") -> None:
        super().__init__(name)
        self.wall_bearing: float | None = None

    def initialise(self) -> None:
        scan = self.ctx.robot.lidar()
        # The middle of the rays within 2 cm of the shortest: robust to noise and ties.
        near = scan.ranges <= float(scan.ranges.min()) + 0.02
        angles = scan.angles[near]
        self.wall_bearing = math.atan2(float(np.sin(angles).mean()), float(np.cos(angles).mean()))
        yaw = self.ctx.robot.pose().yaw
        self._goal_id = self.ctx.motion.turn_to(wrap_angle(yaw + self.wall_bearing))

    def update(self) -> Status:
        return self._goal_status()


def _range_at(ranges: np.ndarray, angles: np.ndarray, bearing: float, half_width: float) -> float:
    """Shortest lidar range within `half_width` rad of `bearing` (body frame).

    Ranges are measured from the robot's centre; callers add ROBOT_RADIUS_M to a distance they
    mean from the body's rim.
    """
    diff = np.abs(wrap_angle(angles - bearing))
    sector = ranges[diff <= half_width]
    return float(sector.min()) if sector.size else math.inf


class MoveTowardsObs(_GoalBehaviour):
    """move_towards_obs: turn to `bearing` (body frame, rad), drive until `stop_distance` away.

    FAILURE if nothing is seen within `max_travel_m`.
    """

    def __init__(
        self,
        bearing: float,
        stop_distance: float = 0.1,
        speed: float = 0.15,
        max_travel_m: float = 3.0,
        name: str = "move_towards_obs",
    ) -> None:
        super().__init__(name)
        self.bearing = bearing
        self.stop_distance = stop_distance
        self.speed = speed
        self.max_travel_m = max_travel_m
        self._phase = "turn"
        self._start_xy = (0.0, 0.0)
        self._heading = 0.0

    def initialise(self) -> None:
        pose = self.ctx.robot.pose()
        self._heading = wrap_angle(pose.yaw + self.bearing)
        self._phase = "turn"
        self._goal_id = self.ctx.motion.turn_to(self._heading)

    def update(self) -> Status:
        ctx = self.ctx
        if self._phase == "turn":
            status = self._goal_status()
            if status is not Status.SUCCESS:
                return status
            self._phase = "drive"
            pose = ctx.robot.pose()
            self._start_xy = (pose.x, pose.y)
            self._goal_id = ctx.motion.drive(self.max_travel_m, self.speed)
        scan = ctx.robot.lidar()
        front = _range_at(scan.ranges, scan.angles, 0.0, math.radians(10))
        if front <= self.stop_distance + ROBOT_RADIUS_M:
            ctx.motion.cancel()
            self._goal_id = None
            return Status.SUCCESS
        status = self._goal_status()
        if status is Status.SUCCESS:
            self.feedback_message = "no obstacle within reach"
            return Status.FAILURE
        return status


class FollowWall(_GoalBehaviour):
    """follow_wall: keep the wall on `side` at `distance` m (from the rim) until it ends.

    SUCCESS when the wall ends (the side range opens up); FAILURE when something blocks the way
    ahead or `max_travel_m` is driven without the wall ending.
    """

    def __init__(
        self,
        side: str = "right",
        distance: float = 0.05,
        speed: float = 0.15,
        max_travel_m: float = 5.0,
        name: str = "follow_wall",
    ) -> None:
        super().__init__(name)
        if side not in ("left", "right"):
            raise ValueError(f"follow_wall: side must be 'left' or 'right', got {side!r}")
        self.side = side
        self.distance = distance
        self.speed = speed
        self.max_travel_m = max_travel_m
        self._travelled = 0.0
        self._last_xy: tuple[float, float] | None = None

    def initialise(self) -> None:
        self._travelled = 0.0
        self._last_xy = None

    def update(self) -> Status:
        ctx = self.ctx
        pose = ctx.robot.pose()
        if self._last_xy is not None:
            self._travelled += math.hypot(pose.x - self._last_xy[0], pose.y - self._last_xy[1])
        self._last_xy = (pose.x, pose.y)
        scan = ctx.robot.lidar()
        sign = 1.0 if self.side == "left" else -1.0
        side = _range_at(scan.ranges, scan.angles, sign * math.pi / 2, math.radians(5))
        ahead = _range_at(scan.ranges, scan.angles, sign * math.pi / 4, math.radians(5))
        front = _range_at(scan.ranges, scan.angles, 0.0, math.radians(15))
        target = self.distance + ROBOT_RADIUS_M
        if side > target + 0.2:
            ctx.motion.cancel()
            self._goal_id = None
            return Status.SUCCESS
        if front < target or self._travelled > self.max_travel_m:
            ctx.motion.cancel()
            self._goal_id = None
            self.feedback_message = "blocked" if front < target else "wall never ended"
            return Status.FAILURE
        # Steer on the distance error, and on the wall's angle while the 45-degree ray still
        # sees the wall (where the wall ends, do not turn round its end: that is the goal).
        err = side - target
        w = 2.0 * err
        wall_ahead = (target + 0.2) * math.sqrt(2)
        if ahead < wall_ahead:
            w += 1.0 * math.atan2(ahead * math.cos(math.pi / 4) - side, side)
        w = sign * max(-0.5, min(0.5, w))
        self._goal_id = ctx.motion.hold_velocity(self.speed, w, 0.2)
        return Status.RUNNING


BEHAVIOURS: dict[str, type[py_trees.behaviour.Behaviour]] = {
    "cancel_goal": CancelGoal,
    "check_if_finished": CheckIfFinished,
    "face_closest_wall": FaceClosestWall,
    "follow_wall": FollowWall,
    "go_to": GoTo,
    "move_forward": MoveForward,
    "move_towards_obs": MoveTowardsObs,
    "plan_route": PlanRoute,
    "process_route": ProcessRoute,
}
"""Table 4.1 of the dissertation: behaviour name -> class."""
