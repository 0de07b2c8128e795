"""Cable recovery: sweep-push a loose cable out of the way (the dissertation's Figure 4.7).

The six steps of section 4.4.3, on the cells the detection reported:

A. Longest accessible side: for each of the four sides of the cable, the cells next to it that
   the robot can stand on, grouped into straight runs; the longest run wins.
B. Push direction: on that side's axis, for each way the cable could be pushed, count the free
   cells (not cleaned) between the cable and the first cleaned cell or wall, column by column;
   the way with the fewest (the smallest area) is chosen, so the cable moves the least. The
   robot stands on the opposite side, on a straight line next to the cable.
C. A* (MOVE steps around the cable, keeping a cell away from it where the floor allows) to the
   end of that line nearer the robot.
D. Sweep-push: passes along the line, back and forth. Each pass moves the push line `push_m`
   further (the measured 0.1 m per pass of docs/simulation.md): at every station the robot
   drives forward to the pass's line (at 0.10 m/s, slow enough that the brush does not draw the
   cable in), backs off `retreat_m` and steps `step_m` along the cable. The passes end once the
   line is where the cable lies in the target: its front `cleaned_margin_m` inside the first
   cleaned cell, or `wall_margin_m` short of the wall.
E. A* back to the cell where the cable was detected (or the free cell nearest to it, when the
   cable now lies there), around the cable's new place, so the remaining original instructions
   carry on from there. With replanning this trip is skipped, a deliberate change: the new plan
   starts wherever the robot is, and when the cable was pushed towards the cleaned side the
   detection cell lies behind it, so going back would only make the new route cross the cable.
F. Replanning is the executor's (`end_error_state(replan=True)`); every cell the sweep passed
   counts as cleaned (the executor tracks the pose; the plan reports the cells it expects).

The plan is built on the cells the detection reported; the sim's cable is a real flexible body,
so it moves only as far as the robot really pushes it.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable
from dataclasses import dataclass
from typing import Any

from app.geometry import ROBOT_RADIUS_M
from app.maps import Cell, Doorway, GridMap
from app.pipeline.behaviour.instructions import Instruction, Move
from app.pipeline.recovery.responders.base import (
    HEADING_OF_MOVE,
    OPPOSITE,
    ResponseContext,
    ResponseError,
    ResponsePlan,
    cleaned_along,
    neighbourhood,
    route,
    trace,
)
from app.pipeline.recovery.responders.doorway import doorways_of, steps_crossing_doors_square_on

TREE = "move_cable"
_FACES = (Move.UP, Move.RIGHT, Move.DOWN, Move.LEFT)
"""The dissertation's search order; ties between equally long sides keep the first."""


@dataclass(frozen=True)
class SweepPushParams:
    """The sweep-push motion (defaults: the sweep measured to move a 20 mm cable; see
    docs/simulation.md)."""

    push_m: float = 0.10
    """How much further each pass pushes the cable."""
    retreat_m: float = 0.05
    """Back-off after each stroke, so stepping along does not drag the cable sideways."""
    step_m: float = 0.20
    """Spacing of the stations along the cable (less than the 0.35 m body: strokes overlap)."""
    push_speed: float = 0.10
    """Stroke speed (0.05-0.15 m/s pushes; the brush jams on a cable at 0.2 m/s and above)."""
    travel_speed: float = 0.15
    """Speed of retreats and steps along the cable."""
    robot_radius_m: float = ROBOT_RADIUS_M
    wall_margin_m: float = 0.03
    """The rim stops this far short of a wall (the cable lies against it)."""
    cleaned_margin_m: float = 0.05
    """The rim pushes the cable this far into the first cleaned cell."""
    back_off_m: float = 0.0
    """A last reverse after the sweep, so coverage does not start at cruise speed with the
    cable at the bevel's foot (the brush would jam on it)."""


@dataclass(frozen=True)
class CableSide:
    """A straight run of accessible cells along one side of the cable."""

    face: Move
    """Which side of the cable the run lies on (UP: the cells above it)."""
    cells: tuple[Cell, ...]
    """In order of increasing column (UP/DOWN sides) or row (LEFT/RIGHT)."""

    def __len__(self) -> int:
        return len(self.cells)


@dataclass(frozen=True)
class PushPlan:
    """Where the robot stands and how far it pushes (steps A-B)."""

    push: Move
    """Direction the robot pushes the cable."""
    line: tuple[Cell, ...]
    """The robot's start line next to the cable, ordered along the cable."""
    target: str
    """"cleaned" or "wall": what the cable is pushed towards."""
    gap_cells: tuple[int, ...]
    """Free uncleaned cells between the cable and the target, per cell of the line."""
    depth_cells: int
    """Cells from the line to the first target (cleaned or wall) cell, nearest column."""
    distance_m: float
    """How far the robot's centre advances from the line during the sweep."""

    @property
    def area(self) -> int:
        return sum(self.gap_cells)


def _accessible(grid: GridMap, cell: Cell, cable: Collection[Cell], blocked: Collection[Cell]):
    return grid.is_reachable(cell) and cell not in cable and cell not in blocked


def accessible_sides(
    grid: GridMap, cable_cells: Iterable[Cell], *, blocked: Collection[Cell] = frozenset()
) -> list[CableSide]:
    """Every straight run of accessible cells next to the cable (step A), longest first."""
    cable = set(cable_cells)
    sides: list[CableSide] = []
    for face in _FACES:
        dr, dc = face.delta
        cells = {(r + dr, c + dc) for r, c in cable}
        cells = {c for c in cells if _accessible(grid, c, cable, blocked)}
        along = 1 if face in (Move.UP, Move.DOWN) else 0
        for run in _straight_runs(cells, along):
            sides.append(CableSide(face, run))
    order = {face: i for i, face in enumerate(_FACES)}
    return sorted(sides, key=lambda s: (-len(s), order[s.face], s.cells))


def _straight_runs(cells: set[Cell], along: int) -> list[tuple[Cell, ...]]:
    """Maximal runs of cells sharing the other coordinate, consecutive in `along`."""
    runs: list[tuple[Cell, ...]] = []
    for cell in sorted(cells, key=lambda c: (c[1 - along], c[along])):
        if runs and _next_in_run(runs[-1][-1], cell, along):
            runs[-1] = (*runs[-1], cell)
        else:
            runs.append((cell,))
    return runs


def _next_in_run(prev: Cell, cell: Cell, along: int) -> bool:
    return prev[1 - along] == cell[1 - along] and cell[along] == prev[along] + 1


def longest_side(grid: GridMap, cable_cells: Iterable[Cell], **kwargs) -> CableSide:
    """Step A. Raises ResponseError when no side of the cable is accessible."""
    sides = accessible_sides(grid, cable_cells, **kwargs)
    if not sides:
        raise ResponseError("no side of the cable is accessible")
    return sides[0]


def choose_push(
    grid: GridMap, cable_cells: Iterable[Cell], side: CableSide, **kwargs: Any
) -> PushPlan:
    """Step B: push across the cable along the axis of `side`, towards the nearer target.

    Both directions are scored by the free uncleaned cells between the cable and the first
    cleaned cell or wall, summed over the side's span; the smaller wins (ties: a cleaned target,
    then the robot's side of the cable). Keyword arguments are `push_options`'. Raises
    ResponseError when the robot can stand on neither side.
    """
    options = push_options(grid, cable_cells, side, **kwargs)
    if not options:
        raise ResponseError(f"cannot stand beside the cable's side {list(side.cells)}")
    return options[0]


def push_options(
    grid: GridMap,
    cable_cells: Iterable[Cell],
    side: CableSide,
    *,
    cleaned: Collection[Cell] = frozenset(),
    robot_cell: Cell | None = None,
    blocked: Collection[Cell] = frozenset(),
    params: SweepPushParams | None = None,
) -> list[PushPlan]:
    """The push plans along the axis of `side` the robot can stand for, best first (the order
    `choose_push` picks by); empty when it can stand on neither side."""
    params = params or SweepPushParams()
    cable = set(cable_cells)
    axis = 0 if side.face in (Move.UP, Move.DOWN) else 1
    lateral = 1 - axis
    span = [cell[lateral] for cell in side.cells]
    options = []
    for robot_face in (side.face, OPPOSITE[side.face]):
        plan = _push_option(grid, cable, span, axis, OPPOSITE[robot_face], cleaned, blocked, params)
        if plan is None:
            continue
        if robot_cell is None:
            distance = 0
        else:
            distance = min(abs(robot_cell[0] - c[0]) + abs(robot_cell[1] - c[1]) for c in plan.line)
        options.append(((plan.area, plan.target != "cleaned", distance), plan))
    options.sort(key=lambda o: o[0])
    return [plan for _, plan in options]


def _push_option(
    grid: GridMap,
    cable: set[Cell],
    span: list[int],
    axis: int,
    push: Move,
    cleaned: Collection[Cell],
    blocked: Collection[Cell],
    params: SweepPushParams,
) -> PushPlan | None:
    s = push.delta[axis]

    def at(index: int, j: int) -> Cell:
        return (index, j) if axis == 0 else (j, index)

    near, far = {}, {}
    for j in span:
        idx = [cell[axis] for cell in cable if cell[1 - axis] == j]
        near[j] = min(idx) if s > 0 else max(idx)
        far[j] = max(idx) if s > 0 else min(idx)
    line_index = min(near.values()) - 1 if s > 0 else max(near.values()) + 1
    # The robot's line, and the floor between it and the cable, must be free of obstacles.
    for j in span:
        for index in range(line_index, near[j], s):
            if not _accessible(grid, at(index, j), cable, blocked):
                return None
    # Per column: free uncleaned cells up to the first cleaned cell or wall (the dissertation's
    # area), the first cleaned index and the wall index.
    gaps, first_cleaned, walls = [], [], []
    for j in span:
        index, gap, cleaned_at = far[j] + s, 0, None
        while grid.is_reachable(at(index, j)) and at(index, j) not in blocked:
            cell = at(index, j)
            if cleaned_at is None and cell in cleaned and cell not in cable:
                cleaned_at = index
            if cleaned_at is None and cell not in cable:
                gap += 1
            index += s
        gaps.append(gap)
        first_cleaned.append(cleaned_at)
        walls.append(index)
    wall_depth = min((w - line_index) * s for w in walls)
    # A cleaned target must hold the whole pushed cable: the line of the deepest first cleaned
    # cell, cleaned across the span and before any wall. Otherwise the cable goes to the wall,
    # where the last pass sweeps the cells it ends on. Cells the cable crosses on the way are
    # swept by the robot, so either way it ends on cleaned floor.
    depth, target = wall_depth, "wall"
    cleaned_depths = [(c - line_index) * s for c in first_cleaned if c is not None]
    if len(cleaned_depths) == len(span):
        deepest = max(cleaned_depths)
        row = line_index + s * deepest
        if deepest < wall_depth and all(at(row, j) in cleaned for j in span):
            depth, target = deepest, "cleaned"
    cell_m = grid.cell_size
    # The rim (radius ahead of the centre) ends at the near edge of the target cell, pushed in
    # by the cleaned margin or held short of the wall.
    edge = (depth - 0.5) * cell_m - params.robot_radius_m
    distance = edge - params.wall_margin_m if target == "wall" else edge + params.cleaned_margin_m
    if distance <= 0:
        return None
    return PushPlan(
        push=push,
        line=tuple(at(line_index, j) for j in span),
        target=target,
        gap_cells=tuple(gaps),
        depth_cells=depth,
        distance_m=distance,
    )


def sweep_push_instructions(
    grid: GridMap,
    line: tuple[Cell, ...],
    push: Move,
    distance_m: float,
    params: SweepPushParams | None = None,
) -> list[Instruction]:
    """Step D, from the centre of `line[0]`: passes back and forth along `line`, each pushing
    `push_m` further, until the robot's centre has advanced `distance_m` from the line."""
    params = params or SweepPushParams()
    if distance_m <= 0:
        return []
    push_heading = HEADING_OF_MOVE[push]
    if len(line) > 1:
        delta = (line[1][0] - line[0][0], line[1][1] - line[0][1])
        along = next(m for m in Move if m.delta == delta)
    else:
        along = Move.RIGHT if push in (Move.UP, Move.DOWN) else Move.DOWN
    span_m = (len(line) - 1) * grid.cell_size
    stations = [0.0]
    while span_m - stations[-1] > 1e-6:
        stations.append(min(span_m, stations[-1] + params.step_m))
    if len(stations) > 2 and stations[-1] - stations[-2] < 0.02:
        stations.pop(-2)
    passes = max(1, math.ceil(distance_m / params.push_m - 1e-9))
    out = [Instruction.turn_to(push_heading)]
    depth = 0.0
    for k in range(passes):
        line_depth = min((k + 1) * params.push_m, distance_m)
        order = stations if k % 2 == 0 else stations[::-1]
        step_heading = HEADING_OF_MOVE[along if k % 2 == 0 else OPPOSITE[along]]
        for i, position in enumerate(order):
            stroke = line_depth - depth
            if stroke > 1e-4:
                out.append(Instruction.drive(stroke, params.push_speed))
                depth = line_depth
            out.append(Instruction.drive(-params.retreat_m, params.travel_speed))
            depth -= params.retreat_m
            if i + 1 < len(order):
                out.append(Instruction.turn_to(step_heading))
                out.append(Instruction.drive(abs(order[i + 1] - position), params.travel_speed))
                out.append(Instruction.turn_to(push_heading))
    return out


def pushed_cable_cells(
    grid: GridMap, cable_cells: Iterable[Cell], plan: PushPlan, params: SweepPushParams
) -> set[Cell]:
    """Where the cable is expected to lie after the sweep (for routing around it).

    Each part of the cable in the line's span ends at least at the robot's final rim position;
    parts outside the span are assumed not to have moved.
    """
    cable = set(cable_cells)
    axis = 0 if plan.push in (Move.UP, Move.DOWN) else 1
    s = plan.push.delta[axis]
    line_index = plan.line[0][axis]
    span = {cell[1 - axis] for cell in plan.line}
    front = (plan.distance_m + params.robot_radius_m) / grid.cell_size
    out = {cell for cell in cable if cell[1 - axis] not in span}
    for j in span:
        depths = [(cell[axis] - line_index) * s for cell in cable if cell[1 - axis] == j]
        lo = math.floor(max(min(depths) - 0.5, front) + 0.5)
        hi = math.floor(max(max(depths) + 0.5, front + 0.06) + 0.5)
        for q in range(lo, hi + 1):
            cell = (line_index + s * q, j) if axis == 0 else (j, line_index + s * q)
            if grid.in_bounds(cell):
                out.add(cell)
    return out


class CableResponder:
    """Responder for `move_cable`."""

    name = TREE

    def __init__(self, params: SweepPushParams | None = None) -> None:
        self.params = params or SweepPushParams()
        self._doorways: dict[int, tuple[GridMap, list[Doorway]]] = {}

    def plan(self, ctx: ResponseContext) -> ResponsePlan:
        grid, params = ctx.grid, self.params
        cable = {(int(r), int(c)) for r, c in ctx.detection.cells}
        if not cable:
            raise ResponseError("the cable detection reported no cells")
        start = ctx.robot_cell
        if start in cable or not grid.is_reachable(start):
            raise ResponseError(f"the robot's cell {start} is on the cable or off the floor")
        hazards = set(ctx.hazard_cells) - cable
        keep_off = neighbourhood(cable) | hazards
        # Steps A-C: the longest side first and its best push, falling back to the next push
        # or side while the robot cannot get to the line (a cable across a doorway's far side
        # can only be pushed from the doorway).
        options = (
            option
            for side in accessible_sides(grid, cable, blocked=hazards)
            for option in push_options(
                grid, cable, side, cleaned=ctx.cleaned, robot_cell=start, blocked=hazards,
                params=params,
            )
        )  # fmt: skip
        plan, routes, unreachable = None, [], []
        for option in options:
            routes = _routes_to_line(grid, start, option.line, cable, keep_off)
            if routes:
                plan = option
                break
            unreachable.append(list(option.line))
        if plan is None:
            if unreachable:
                raise ResponseError(
                    f"no route from {start} to an end of any push line {unreachable}"
                )
            raise ResponseError(f"no accessible side to push the cable {sorted(cable)} from")
        # Step C: to the end of the line nearer the robot, a cell away from the cable if possible.
        _, line, to_start = min(routes, key=lambda r: r[0])
        sweep = sweep_push_instructions(grid, line, plan.push, plan.distance_m, params)
        if params.back_off_m > 0:
            sweep.append(Instruction.drive(-params.back_off_m, params.travel_speed))
        doorways = doorways_of(grid, self._doorways)
        crossing = {"doorways": doorways, "hazards": frozenset(hazards), "cleaned": ctx.cleaned}
        instructions = (
            steps_crossing_doors_square_on(grid, to_start, blocked=frozenset(cable), **crossing)
            + sweep
        )
        points, _ = trace(grid, grid.cell_to_world(start), instructions)
        end_cell = grid.world_to_cell(*points[-1])
        # Step E: back to where the cable was detected, around where it lies now.
        moved = pushed_cable_cells(grid, cable, plan, params) - {end_cell}
        home = end_cell
        if not ctx.replan:
            home = _nearest_free(grid, ctx.detection_cell, moved, end_cell)
            back = route(grid, end_cell, home, blocked=moved, avoid=neighbourhood(moved) | hazards)
            back_steps = steps_crossing_doors_square_on(
                grid, back, blocked=frozenset(moved), **crossing
            )
            instructions += back_steps
            points += trace(grid, points[-1], back_steps)[0]
        return ResponsePlan(
            tree=TREE,
            instructions=tuple(instructions),
            traversed_cells=tuple(cleaned_along(grid, points)),
            keep_clear=True,
            details={
                "cable_cells": [list(c) for c in sorted(cable)],
                "line": [list(c) for c in line],
                "push": plan.push.value,
                "target": plan.target,
                "gap_cells": list(plan.gap_cells),
                "distance_m": round(plan.distance_m, 4),
                "passes": math.ceil(plan.distance_m / params.push_m - 1e-9),
                "expected_cable_cells": [list(c) for c in sorted(moved)],
                "return_cell": list(home),
            },
        )


def _routes_to_line(
    grid: GridMap, start: Cell, line: tuple[Cell, ...], cable: set[Cell], keep_off: set[Cell]
) -> list[tuple[int, tuple[Cell, ...], list[Cell]]]:
    """(length, line ordered from that end, route) to each end of `line` the robot can reach."""
    routes = []
    for ordered in (line, line[::-1]):
        try:
            path = route(grid, start, ordered[0], blocked=cable, avoid=keep_off)
        except ResponseError:
            continue
        routes.append((len(path), ordered, path))
    return routes


def _nearest_free(grid: GridMap, cell: Cell, taken: set[Cell], tie_to: Cell) -> Cell:
    """`cell` if free of the cable, else the reachable cell nearest to it that is."""
    if cell not in taken and grid.is_reachable(cell):
        return cell
    best: tuple[int, int, Cell] | None = None
    for other in grid.reachable_cells():
        if other in taken:
            continue
        d = abs(other[0] - cell[0]) + abs(other[1] - cell[1])
        tie = abs(other[0] - tie_to[0]) + abs(other[1] - tie_to[1])
        if best is None or (d, tie) < best[:2]:
            best = (d, tie, other)
    if best is None:
        raise ResponseError("no free cell to return to")
    return best[2]
