"""The behaviour-tree executor (the dissertation's executor node), with its error-state mode.

The executor owns the motion controller and ticks the active tree once per control tick (20 Hz
sim time; the run loop calls `tick()`): first the tree, whose behaviours poll and send goals,
then the controller, which turns the current goal into one velocity command. It also keeps the
pipeline's own estimate of the cells cleaned so far, from the pose `RobotIO` gives it.

Error-state API (what the recovery controller uses)::

    executor.enter_error_state("cable")       # pause coverage: tree stopped, robot stopped,
                                              # the unfinished instructions are kept
    executor.run_tree("move_cable", instrs)   # tick a named tree from the registry with
                                              # these instructions (only in error state)
    executor.error_tree_status                # poll each tick: RUNNING, then SUCCESS/FAILURE
                                              # (a TreeFinished event is published as well)
    executor.end_error_state(replan=True)     # resume coverage with a new plan over the cells
                                              # not yet cleaned (replan=False: the remaining
                                              # instructions, after a GO_TO back onto the route)

In error state with no tree running (e.g. awaiting a person) the robot is held still and the
coverage route stays paused; `run_tree` may be called several times before ending the state.
Trees come from the registry passed in (`{**TREES, **RECOVERY_TREES}`); a builder is a pure
function of a `TreeSpec`. Instructions with `cleans=False` do not add to the cleaned estimate.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Mapping, Sequence
from enum import StrEnum

import py_trees
from py_trees.common import Status

from app.maps import Cell, GridMap, cells_within
from app.pipeline.behaviour import blackboard as keys
from app.pipeline.behaviour.behaviours import BehaviourContext, GoTo
from app.pipeline.behaviour.instructions import Instruction, InstructionKind
from app.pipeline.behaviour.trees import TREES, VACUUM_COVERAGE, TreeBuilder, TreeSpec
from app.pipeline.control.clearance import ClearanceMap
from app.pipeline.control.follower import DriveStall, FollowerConfig, MotionController
from app.pipeline.control.footprint import body_ahead_touches, cell_centre_reached
from app.pipeline.events import (
    ErrorStateEnded,
    ErrorStateEntered,
    Event,
    EventBus,
    PlanMade,
    TreeFinished,
    TreeStarted,
)
from app.pipeline.planning.replan import choose_replan, reroute_around
from app.pipeline.robot_io import RobotIO

CONTROL_HZ = 20.0
"""Control and tree tick rate in sim time (the run loop steps 25 x 2 ms of physics per tick)."""

CAUTION_SPEED = 0.15
"""m/s: the speed cap while the robot's footprint ahead touches a keep-clear cell (a cable a
recovery pushed aside). A brush roll draws a cable in when it meets it at speed (the sim's jam
rule: 0.2 m/s forward); routes keep off those cells, but the follower cuts corners and a
recovery can end beside the cable, so near one the robot slows as a careful vacuum does."""


class ExecutorMode(StrEnum):
    """What the executor is doing."""

    IDLE = "idle"
    """Not started (or stopped): no tree is ticked and the robot is held still."""
    COVERAGE = "coverage"
    """Ticking the coverage tree."""
    PAUSED = "paused"
    """Coverage paused by a person (`pause()`); `resume()` continues the same route."""
    ERROR = "error"
    """Error state, no tree running: the route is paused and the robot held still."""
    ERROR_TREE = "error_tree"
    """Error state, ticking a named tree with the instructions it was given."""
    FINISHED = "finished"
    """The coverage tree succeeded: every instruction done, robot back at the dock."""
    FAILED = "failed"
    """The coverage tree failed (a goal could not be reached or planning failed)."""


class Executor:
    """Ticks the coverage tree, or in error state another named tree; tracks cleaned cells."""

    def __init__(
        self,
        robot: RobotIO,
        grid: GridMap,
        plan_route: Callable[[Cell, frozenset[Cell]], list[Instruction]],
        path_to: Callable[[Cell, Cell], list[Cell]],
        *,
        trees: Mapping[str, TreeBuilder] = TREES,
        coverage_tree: str = VACUUM_COVERAGE,
        follower: FollowerConfig | None = None,
        bus: EventBus | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        if coverage_tree not in trees:
            raise KeyError(f"coverage tree {coverage_tree!r} is not in the tree registry")
        self.robot = robot
        self.grid = grid
        self.trees = dict(trees)
        self.coverage_tree_name = coverage_tree
        self.motion = MotionController(robot, follower, ClearanceMap(grid))
        self.bus = bus
        self._wall_clock = wall_clock
        self.id = keys.new_executor_id()
        self.context = BehaviourContext(
            robot=robot,
            motion=self.motion,
            grid=grid,
            plan_route=self._plan_route,
            path_to=path_to,
            on_plan=self._on_plan,
        )
        self.mode = ExecutorMode.IDLE
        self.error_reason = ""
        self.error_tree_name: str | None = None
        self.error_tree_status = Status.INVALID
        """Status of the last tree started with `run_tree` (INVALID before any)."""
        self.plans = 0
        """How many coverage plans plan_route has made."""
        self.skip_cleaned_on_resume = False
        """end_error_state(replan=False) drops the leading remaining instructions whose cells are
        cleaned already (the recovery did them). The run with the recovery pipeline sets it:
        without it a doorway recovery that crossed the door is followed by a GO_TO back across
        the door to the old route, which meets the threshold again, for ever."""
        self.keep_clear: Callable[[], Collection[Cell]] | None = None
        """Cells to keep off (the recovery controller's keep-clear cells: where a pushed cable
        lies now). When set, resuming the remaining instructions routes around them and the
        follower slows to CAUTION_SPEED while its footprint ahead touches one."""
        self._caution_of: Collection[Cell] | None = None
        self._caution: set[Cell] = set()
        self.ticks = 0
        self._planner = plan_route
        self._resume_route_after: list[Instruction] | None = None
        """Set by end_error_state(replan=True): the coverage instructions left when the
        recovery started, the route `_plan_route` repairs and scores against a fresh plan."""
        self.last_plan_source = ""
        """Where the last coverage plan came from: "planner" or "repaired" (see _plan_route)."""
        self._coverage_ns = keys.tree_namespace(self.id, coverage_tree)
        self._coverage_bb = keys.writer(self._coverage_ns, name=f"executor_{self.id}")
        self._coverage_root = self._build(coverage_tree, self._coverage_ns)
        self._error_root: py_trees.behaviour.Behaviour | None = None
        self._error_bb: py_trees.blackboard.Client | None = None

    # -- construction ---------------------------------------------------------------------

    def _build(self, name: str, namespace: str) -> py_trees.behaviour.Behaviour:
        spec = TreeSpec(name=name, namespace=namespace, dock=self.grid.dock)
        root = self.trees[name](spec)
        for node in root.iterate():
            node.setup(context=self.context)
        return root

    def _publish(self, event_type: type[Event], **fields: object) -> None:
        if self.bus is not None:
            self.bus.publish(
                event_type(sim_time=self.robot.sim_time, wall_time=self._wall_clock(), **fields)
            )

    def _on_plan(self, start: Cell, instructions: list[Instruction]) -> None:
        self.plans += 1
        self._publish(
            PlanMade,
            start=start,
            moves=len(instructions),
            cleaned_before=len(self.cleaned),
            source=self.last_plan_source,
        )

    def _plan_route(self, start: Cell, cleaned: frozenset[Cell]) -> list[Instruction]:
        """The coverage plan from `start`: the planner's, or after a recovery (replanning) the
        cheaper of a fresh plan and the old route repaired (`choose_replan`)."""
        fresh = self._planner(start, cleaned)
        old, self._resume_route_after = self._resume_route_after, None
        self.last_plan_source = "planner"
        if not old or self.context.blocked():
            # The repair keeps the old route's targets, some of which a blocked cell may now
            # hide or cut off: with blocked cells only a fresh plan on the robot's map will do.
            return fresh
        route, self.last_plan_source = choose_replan(
            start, fresh, old, self.grid, cleaned, self.context.path_to,
            avoid=self._cleaned_keep_clear(cleaned),
        )  # fmt: skip
        return route

    # -- state ----------------------------------------------------------------------------

    @property
    def drive_stalls(self) -> list[DriveStall]:
        """DRIVE goals that stalled short of their distance (the motion controller's)."""
        return self.motion.stalls

    @property
    def cleaned(self) -> set[Cell]:
        """The pipeline's estimate of the cells cleaned so far (from the pose it is given)."""
        return self.context.cleaned

    @property
    def instructions(self) -> list[Instruction]:
        """The coverage route's instructions (empty before the first plan)."""
        return list(self._route())

    def _route(self) -> Sequence[Instruction]:
        """The blackboard's instruction list itself, not a copy: for reading every tick."""
        bb = self._coverage_bb
        return bb.get(keys.INSTRUCTIONS) if bb.exists(keys.INSTRUCTIONS) else ()

    @property
    def cursor(self) -> int:
        bb = self._coverage_bb
        return int(bb.get(keys.CURSOR)) if bb.exists(keys.CURSOR) else 0

    @property
    def remaining_instructions(self) -> list[Instruction]:
        """The coverage instructions not yet done."""
        return self.instructions[self.cursor :]

    @property
    def in_error_state(self) -> bool:
        return self.mode in (ExecutorMode.ERROR, ExecutorMode.ERROR_TREE)

    @property
    def active_tree_name(self) -> str | None:
        if self.mode is ExecutorMode.ERROR_TREE:
            return self.error_tree_name
        if self.mode is ExecutorMode.COVERAGE:
            return self.coverage_tree_name
        return None

    @property
    def active_root(self) -> py_trees.behaviour.Behaviour | None:
        if self.mode is ExecutorMode.ERROR_TREE:
            return self._error_root
        if self.mode in (ExecutorMode.COVERAGE, ExecutorMode.FINISHED, ExecutorMode.FAILED):
            return self._coverage_root
        return None

    @property
    def goal_active(self) -> bool:
        """Whether the robot is meant to be moving (a motion goal is being executed)."""
        return self.motion.active

    @property
    def coverage_goal_active(self) -> bool:
        """A coverage goal is being driven (not a recovery's motion, not paused or waiting)."""
        return self.mode is ExecutorMode.COVERAGE and self.motion.active

    @property
    def returning(self) -> bool:
        """Coverage is running its final leg: every target cell cleaned, or docking."""
        if self.mode is not ExecutorMode.COVERAGE:
            return False
        tip = self._coverage_root.tip()
        if tip is not None and tip.name == "return_to_dock":
            return True
        return bool(self._route()) and self.grid.reachable_count <= len(self.cleaned)

    def planned_cells(self, count: int = 3) -> list[Cell]:
        """The next cells the coverage tree will drive to, nearest first, at most `count`.

        The cells of the goal being followed that the robot has not passed yet (MOVE cells,
        a GO_TO path or the return-to-dock path), then the MOVE cells of the instructions after
        it. The robot's own cell leads the list until it is cleaned (the robot is still driving
        to its centre), then is left out: a look-ahead of two cells thus fires in the cell before
        a doorway only once that cell is cleaned. Measured: firing as soon as the robot's centre
        crossed into the cell left a cell beside a door dirty, and every route back to it
        crossed the door again (custom_house, a livelock). Empty outside coverage (error state,
        paused): a recovery's own motion is not watched by the detectors that look ahead.
        """
        if self.mode is not ExecutorMode.COVERAGE:
            return []
        here = self.context.current_cell()
        cells: list[Cell] = []
        tip = self._coverage_root.tip()
        goal = tip.goal if isinstance(tip, GoTo) and tip.status is Status.RUNNING else None
        following = goal is not None and goal.is_path and self.motion.active
        route = self._route()
        after = self.cursor
        if following and goal is not None:
            passed = self.motion.progress.waypoints_passed
            # One more than `count`: the robot's own cell may lead and be dropped.
            cells.extend(goal.waypoints[passed : passed + count + 1])
            if tip is not None and tip.name == "return_to_dock":
                after = len(route)
            else:
                after = goal.first + goal.count
        for k in range(after, len(route)):
            ins = route[k]
            if len(cells) >= count + 1 or ins.kind is not InstructionKind.MOVE:
                break
            if ins.cell is not None:
                cells.append(ins.cell)
        ahead = [(int(r), int(c)) for r, c in cells]
        if here in self.cleaned:
            while ahead and ahead[0] == here:
                ahead.pop(0)
        elif not ahead or ahead[0] != here:
            ahead.insert(0, here)
        return ahead[:count]

    def node_statuses(self) -> list[tuple[str, str]]:
        """(name, status) of every node of the active tree, depth first (for snapshots)."""
        root = self.active_root
        if root is None:
            return []
        return [(node.name, node.status.value) for node in root.iterate()]

    # -- control --------------------------------------------------------------------------

    def start(self, instructions: list[Instruction] | None = None) -> None:
        """Start the coverage tree: plan first, or work through `instructions` if given."""
        if instructions is None:
            self._coverage_bb.set(keys.PLANNED, False)
        else:
            self._load(self._coverage_bb, instructions)
        self.mode = ExecutorMode.COVERAGE
        self._publish(
            TreeStarted, tree=self.coverage_tree_name, instructions=len(instructions or [])
        )

    def tick(self) -> None:
        """One control tick: update the cleaned estimate, tick the active tree, send a command."""
        self.ticks += 1
        self._track_cleaned()
        if self.mode is ExecutorMode.COVERAGE:
            self._coverage_root.tick_once()
            status = self._coverage_root.status
            if status in (Status.SUCCESS, Status.FAILURE):
                self.mode = (
                    ExecutorMode.FINISHED if status is Status.SUCCESS else ExecutorMode.FAILED
                )
                self._publish(TreeFinished, tree=self.coverage_tree_name, status=status.value)
        elif self.mode is ExecutorMode.ERROR_TREE and self._error_root is not None:
            self._error_root.tick_once()
            status = self._error_root.status
            self.error_tree_status = status
            if status in (Status.SUCCESS, Status.FAILURE):
                self.mode = ExecutorMode.ERROR
                self.motion.cancel()
                self._publish(TreeFinished, tree=self.error_tree_name or "", status=status.value)
        self.motion.speed_cap = CAUTION_SPEED if self._near_keep_clear() else None
        self.motion.tick()

    def _near_keep_clear(self) -> bool:
        """Whether the body, now or just ahead, overlaps a keep-clear cell or one next to it
        (body_ahead_touches). The margin is for where the pipeline does not know the cable to
        be: a pushed cable is known where the recovery expected to leave it or where it was last
        sensed, and the robot's own passes drag its ends on by up to a cell (measured: a tail
        dragged into the doorway cell beside it and run over at cruise speed jammed the brush,
        two-room map)."""
        if self.keep_clear is None or not self.motion.active:
            return False
        cells = self.keep_clear()
        if not cells:
            return False
        if cells is not self._caution_of:
            self._caution_of = cells
            self._caution = cells_within(cells)
        return body_ahead_touches(self.grid, self.robot.pose(), self._caution)

    def _track_cleaned(self) -> None:
        if self.mode is ExecutorMode.ERROR_TREE:
            if not self._error_instruction_cleans():
                return
        elif self.mode is not ExecutorMode.COVERAGE:
            # Held still (paused, error state, finished): nothing new is being cleaned.
            return
        pose = self.robot.pose()
        cell = cell_centre_reached(self.grid, pose.x, pose.y)
        if cell is not None and self.grid.is_reachable(cell):
            self.cleaned.add(cell)

    def _error_instruction_cleans(self) -> bool:
        bb = self._error_bb
        if bb is None or not bb.exists(keys.INSTRUCTIONS):
            return True
        instructions = bb.get(keys.INSTRUCTIONS)
        cursor = bb.get(keys.CURSOR)
        # All done: the robot stands where the last instruction left it.
        return cursor < len(instructions) and instructions[cursor].cleans

    def stop(self) -> None:
        """Stop everything (end of run): trees stopped, robot stopped, mode IDLE."""
        self._halt_trees()
        self.mode = ExecutorMode.IDLE

    def _halt_trees(self) -> None:
        if self._coverage_root.status is Status.RUNNING:
            self._coverage_root.stop(Status.INVALID)
        if self._error_root is not None and self._error_root.status is Status.RUNNING:
            self._error_root.stop(Status.INVALID)
        self.motion.cancel()

    def pause(self) -> None:
        """Pause coverage (a person pressed pause): the route is kept, the robot stops."""
        if self.mode is ExecutorMode.COVERAGE:
            self._halt_trees()
            self.mode = ExecutorMode.PAUSED

    def resume(self) -> None:
        """Continue the paused route where it stopped."""
        if self.mode is ExecutorMode.PAUSED:
            self._resume_route()
            self.mode = ExecutorMode.COVERAGE

    # -- error state ------------------------------------------------------------------------

    def enter_error_state(self, reason: str) -> None:
        """Pause the coverage instructions and hold the robot; keeps what is not yet done."""
        if self.in_error_state:
            self.error_reason = reason
            return
        self._halt_trees()
        self.mode = ExecutorMode.ERROR
        self.error_reason = reason
        self.error_tree_name = None
        self.error_tree_status = Status.INVALID
        self._publish(
            ErrorStateEntered,
            reason=reason,
            remaining_instructions=len(self.remaining_instructions),
        )

    def run_tree(self, name: str, instructions: list[Instruction]) -> None:
        """In error state: tick tree `name` from the registry with `instructions` from now on.

        Raises:
            RuntimeError: not in error state.
            KeyError: no tree of that name in the registry.
        """
        if not self.in_error_state:
            raise RuntimeError("run_tree is only allowed in error state (enter_error_state first)")
        if name not in self.trees:
            raise KeyError(f"unknown tree {name!r} (known: {', '.join(sorted(self.trees))})")
        if self._error_root is not None and self._error_root.status is Status.RUNNING:
            self._error_root.stop(Status.INVALID)
            self.motion.cancel()
        self._release(self._error_root)
        namespace = keys.tree_namespace(self.id, name)
        self._error_bb = keys.writer(namespace, name=f"executor_{self.id}_{name}")
        self._load(self._error_bb, instructions)
        self._error_root = self._build(name, namespace)
        self.error_tree_name = name
        self.error_tree_status = Status.RUNNING
        self.mode = ExecutorMode.ERROR_TREE
        self._publish(TreeStarted, tree=name, instructions=len(instructions))

    def end_error_state(self, *, replan: bool) -> None:
        """Leave error state and resume the coverage tree.

        Args:
            replan: True plans a new route from the current cell over the cells not yet cleaned;
                False continues with the remaining instructions (after a GO_TO back to the
                route if the robot was moved off it).
        """
        if not self.in_error_state:
            return
        if self._error_root is not None and self._error_root.status is Status.RUNNING:
            self._error_root.stop(Status.INVALID)
        self.motion.cancel()
        blocked = self.context.blocked()
        if not replan and any(ins.cell in blocked for ins in self.remaining_instructions):
            replan = True  # the rest of the old route runs into a cell marked blocked
        if replan:
            self._resume_route_after = self.remaining_instructions
            self._coverage_bb.set(keys.PLANNED, False)
        else:
            self._resume_route(skip_cleaned=self.skip_cleaned_on_resume)
        self.mode = ExecutorMode.COVERAGE
        self.error_reason = ""
        count = 0 if replan else len(self.remaining_instructions)
        self._publish(ErrorStateEnded, replan=replan, instructions=count)

    def _resume_route(self, *, skip_cleaned: bool = False) -> None:
        """Reload the remaining instructions, prefixed by a GO_TO if the robot left the route.

        `skip_cleaned` (after a recovery) first drops the leading instructions whose cells are
        cleaned already: the recovery did that part of the route (crossed the doorway, swept
        the cable's cells), and driving back to redo it would only meet the anomaly again.
        """
        remaining = self.remaining_instructions
        if not self.instructions:
            self._coverage_bb.set(keys.PLANNED, False)
            return
        if skip_cleaned:
            while (
                remaining
                and remaining[0].kind in (InstructionKind.MOVE, InstructionKind.GO_TO)
                and remaining[0].cell in self.cleaned
            ):
                remaining = remaining[1:]
        here = self.context.current_cell()
        avoid = self._cleaned_keep_clear(self.cleaned)
        if avoid:
            remaining = reroute_around(here, remaining, avoid)
        elif remaining:
            nxt = remaining[0]
            if nxt.kind is InstructionKind.MOVE and nxt.cell is not None and nxt.move is not None:
                dr, dc = nxt.move.delta
                start = (nxt.cell[0] - dr, nxt.cell[1] - dc)
                if here not in (start, nxt.cell):
                    remaining = [Instruction.go_to(nxt.cell), *remaining[1:]]
        self._load(self._coverage_bb, remaining)

    def _cleaned_keep_clear(self, cleaned: Collection[Cell]) -> frozenset[Cell]:
        """The keep-clear cells a resumed or repaired route must keep off: the cleaned ones.
        Keep-clear cells not yet cleaned stay on the route, driven at CAUTION_SPEED."""
        if self.keep_clear is None:
            return frozenset()
        return frozenset(self.keep_clear()) & frozenset(cleaned)

    @staticmethod
    def _load(bb: py_trees.blackboard.Client, instructions: list[Instruction]) -> None:
        bb.set(keys.INSTRUCTIONS, list(instructions))
        bb.set(keys.CURSOR, 0)
        bb.set(keys.GOAL, None)
        bb.set(keys.PLANNED, True)

    @staticmethod
    def _release(root: py_trees.behaviour.Behaviour | None) -> None:
        # Blackboard clients register process-wide; drop the ones of a discarded tree.
        if root is None:
            return
        for node in root.iterate():
            for client in node.blackboards:
                client.unregister(clear=False)
