"""Doorway recovery (pre-emptive): cross a doorway's threshold perpendicularly.

The dissertation's robot stranded on a raised threshold when its path met it at a shallow angle
(Nav2 cuts corners), so on a doorway detection it took the closest doorway, drove to the cell
on its own side two cells out from it, turned perpendicular and crossed straight (Figure 4.6).
Doorway finding is `app.maps.find_doorways` (gaps of 1-3 cells between wall runs, since real
doors are two cells wide at 0.35 m); this module computes the crossing:

- the doorway: the one holding the detection's cells, else the closest to the robot;
- the lane: the column (vertical passage) or row (horizontal passage) of door cells to cross
  in. A cell only counts as cleaned when the robot's centre passes within 0.4 cell of its
  centre (the executor's rule), so one straight crossing cleans one lane; lanes not yet
  cleaned come first, so a two-cell door is fully cleaned after at most two crossings;
- the crossing line: the lane's centre line. Lanes are ranked by the clearance between the
  robot's rim and the nearer jamb on that line, read from the map's pixels (the real opening
  extends past the free cells: a 0.8 m door leaves 5 cm beside a two-cell door's lane centre);
- approach and exit: the lane cell two out on the robot's side and two out on the far side (one
  out where the floor ends sooner).

Instructions: MOVE steps to the approach cell along a route that keeps off the door cells, a
turn in place to the perpendicular heading, then MOVE steps straight along the lane to the exit.
The last leg is a followed path rather than a blind DRIVE: the follower reaches the approach
cell only to within 5 cm, and on a straight path pure pursuit pulls that error out before the
jambs, where a DRIVE would keep it (a 0.4 m door leaves 2.5 cm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.geometry import ROBOT_RADIUS_M
from app.maps import Cell, Doorway, GridMap, find_doorways
from app.pipeline.behaviour.instructions import Instruction, Move
from app.pipeline.recovery.responders.base import (
    HEADING_OF_MOVE,
    ResponseContext,
    ResponseError,
    ResponsePlan,
    cleaned_along,
    move_steps,
    route,
    trace,
)

TREE = "perpendicular_alignment_to_doorway"


@dataclass(frozen=True)
class DoorwayCrossing:
    """Where and how to cross one doorway."""

    doorway: Doorway
    lane: int
    """Grid column (vertical passage) or row (horizontal passage) crossed in."""
    travel: Move
    """Direction of travel across the doorway."""
    approach_cell: Cell
    exit_cell: Cell
    clearance_m: float
    """Gap between the robot's rim and the nearer jamb on the crossing line."""

    @property
    def heading(self) -> float:
        return HEADING_OF_MOVE[self.travel]

    @property
    def lane_cells(self) -> tuple[Cell, ...]:
        """The door cells of the lane, in travel order."""
        cells = [c for c in self.doorway.cells if c[self._lane_axis] == self.lane]
        along = 1 - self._lane_axis
        return tuple(sorted(cells, key=lambda c: c[along], reverse=self.travel.delta[along] < 0))

    @property
    def _lane_axis(self) -> int:
        return 1 if self.doorway.passage == "vertical" else 0


def choose_doorway(
    doorways: list[Doorway], robot_cell: Cell, anomaly_cells: tuple[Cell, ...] = ()
) -> Doorway | None:
    """The doorway sharing most cells with the anomaly, else the closest to the robot
    (Manhattan distance to its nearest cell; ties keep `find_doorways` order)."""
    if not doorways:
        return None
    marked = set(anomaly_cells)
    if marked:
        overlap = max(doorways, key=lambda d: len(marked.intersection(d.cells)))
        if marked.intersection(overlap.cells):
            return overlap
    r, c = robot_cell
    return min(doorways, key=lambda d: min(abs(r - dr) + abs(c - dc) for dr, dc in d.cells))


def plan_crossing(
    grid: GridMap,
    doorway: Doorway,
    robot_cell: Cell,
    *,
    cleaned: frozenset[Cell] = frozenset(),
    entering: Cell | None = None,
    out_cells: int = 2,
    min_clearance_m: float = 0.03,
    robot_radius_m: float = ROBOT_RADIUS_M,
    blocked: frozenset[Cell] = frozenset(),
) -> DoorwayCrossing:
    """Choose lane, side, approach and exit cells for crossing `doorway`; a lane through a
    `blocked` cell is never taken.

    Raises ResponseError when no lane has free floor on both sides.
    """
    vertical = doorway.passage == "vertical"
    along, lateral = (0, 1) if vertical else (1, 0)
    depth = sorted({cell[along] for cell in doorway.cells})
    lanes = sorted({cell[lateral] for cell in doorway.cells})
    near_side = _robot_side(robot_cell[along], depth, entering, along)
    travel = _travel(vertical, near_side)
    step = travel.delta[along]
    first, last = (depth[0], depth[-1]) if step > 0 else (depth[-1], depth[0])

    candidates = []
    for lane in lanes:

        def cell_at(index: int, lane: int = lane) -> Cell:
            return (index, lane) if vertical else (lane, index)

        approach = _free_run_end(grid, cell_at, first, -step, out_cells)
        exit_ = _free_run_end(grid, cell_at, last, step, out_cells)
        if approach is None or exit_ is None:
            continue
        if any(
            cell_at(i) in blocked
            for i in range(
                min(approach[along], exit_[along]), max(approach[along], exit_[along]) + 1
            )
        ):
            continue
        clearance = _lane_clearance(grid, doorway, lane, vertical, robot_radius_m)
        lane_cleaned = all(c in cleaned for c in doorway.cells if c[lateral] == lane)
        distance = abs(approach[0] - robot_cell[0]) + abs(approach[1] - robot_cell[1])
        key = (
            lane_cleaned,
            clearance < min_clearance_m,
            entering is None or entering[lateral] != lane,
            distance,
            lane,
        )
        candidates.append((key, lane, approach, exit_, clearance))
    if not candidates:
        raise ResponseError(
            f"doorway {list(doorway.cells)}: no lane has free floor {out_cells} cells out on "
            "both sides"
        )
    _, lane, approach, exit_, clearance = min(candidates)
    return DoorwayCrossing(doorway, lane, travel, approach, exit_, clearance)


def _robot_side(index: int, depth: list[int], entering: Cell | None, along: int) -> int:
    """-1 when the robot is before the door along the passage axis, +1 after it."""
    if index < depth[0]:
        return -1
    if index > depth[-1]:
        return 1
    # On the door itself: the near side is the one the route is not heading to.
    if entering is not None and entering[along] > depth[-1]:
        return -1
    return 1 if entering is not None and entering[along] < depth[0] else -1


def _travel(vertical: bool, near_side: int) -> Move:
    if vertical:
        return Move.DOWN if near_side < 0 else Move.UP
    return Move.RIGHT if near_side < 0 else Move.LEFT


def _free_run_end(grid: GridMap, cell_at, start: int, step: int, out_cells: int) -> Cell | None:
    """The cell `out_cells` (else fewer, at least 1) beyond door index `start`, in direction
    `step`, with every cell up to it reachable."""
    best = None
    for k in range(1, out_cells + 1):
        cell = cell_at(start + step * k)
        if not grid.is_reachable(cell):
            break
        best = cell
    return best


def _lane_clearance(
    grid: GridMap, doorway: Doorway, lane: int, vertical: bool, radius: float
) -> float:
    """Gap between the rim and the nearer jamb for a robot on the lane's centre line.

    The opening is read from the pixel layer: across every pixel line through the door's
    thickness, the free run through the lane's centre; the opening is the narrowest of them.
    """
    n, res = grid.tile_px, grid.resolution
    pixels = np.asarray(grid.pixel_free, dtype=bool)
    if not vertical:
        pixels = pixels.T
    along = 0 if vertical else 1
    depth = sorted({cell[along] for cell in doorway.cells})
    centre_px = lane * n + n / 2.0
    centre_i = int(lane * n + n // 2)
    lo_edge, hi_edge = -math.inf, math.inf
    for line in range(depth[0] * n, (depth[-1] + 1) * n):
        row = pixels[line]
        if not row[centre_i]:
            continue
        blocked_lo = np.flatnonzero(~row[:centre_i])
        blocked_hi = np.flatnonzero(~row[centre_i:])
        lo = float(blocked_lo[-1] + 1) if blocked_lo.size else 0.0
        hi = float(centre_i + blocked_hi[0]) if blocked_hi.size else float(row.size)
        lo_edge, hi_edge = max(lo_edge, lo), min(hi_edge, hi)
    if not math.isfinite(lo_edge) or not math.isfinite(hi_edge):
        return -radius
    return min(centre_px - lo_edge, hi_edge - centre_px) * res - radius


def crossing_instructions(crossing: DoorwayCrossing) -> list[Instruction]:
    """From the approach cell: face across, then follow the lane straight to the exit."""
    a, b = crossing.approach_cell, crossing.exit_cell
    dr, dc = crossing.travel.delta
    cells = [(a[0] + dr * k, a[1] + dc * k) for k in range(abs(b[0] - a[0]) + abs(b[1] - a[1]) + 1)]
    return [Instruction.turn_to(crossing.heading), *move_steps(cells)]


def steps_crossing_doors_square_on(
    grid: GridMap,
    path: list[Cell],
    doorways: list[Doorway],
    hazards: frozenset[Cell],
    *,
    blocked: frozenset[Cell] = frozenset(),
    cleaned: frozenset[Cell] = frozenset(),
    out_cells: int = 2,
) -> list[Instruction]:
    """MOVE steps along `path`, except where it passes a doorway holding a known anomaly (a
    hazard cell: a threshold, a cable): there the robot goes to the approach cell, turns
    perpendicular and crosses straight, on a lane free of `blocked` cells, then goes on to the
    path's end. A responder's route otherwise meets a threshold wherever A* enters the door
    (measured: a cable sweep's trip to its push line went through a thresholded door cell at
    an angle and stranded, again after each lift, on the two-room map).

    Raises ResponseError when such a doorway has no free lane (crossing it strands)."""
    start, goal = path[0], path[-1]
    known = hazards | blocked
    door = next(
        (
            d for d in doorways
            if known & set(d.cells) and start not in d.cells and goal not in d.cells
            and any(c in d.cells for c in path)
        ),
        None,
    )  # fmt: skip
    if door is None:
        return move_steps(path)
    crossing = plan_crossing(
        grid, door, start, cleaned=cleaned, out_cells=out_cells, blocked=blocked
    )
    around = frozenset(blocked | set(door.cells))
    to_approach = route(
        grid, start, crossing.approach_cell, blocked=around, avoid=hazards - set(door.cells)
    )
    onwards = route(grid, crossing.exit_cell, goal, blocked=around, avoid=hazards - set(door.cells))
    rest = [d for d in doorways if d is not door]
    return (
        steps_crossing_doors_square_on(
            grid, to_approach, rest, hazards, blocked=blocked, cleaned=cleaned,
            out_cells=out_cells,
        )
        + crossing_instructions(crossing)
        + steps_crossing_doors_square_on(
            grid, onwards, rest, hazards, blocked=blocked, cleaned=cleaned, out_cells=out_cells
        )
    )  # fmt: skip


def doorways_of(grid: GridMap, cache: dict[int, tuple[GridMap, list[Doorway]]]) -> list[Doorway]:
    """`find_doorways(grid)`, computed once per map into `cache`."""
    cached = cache.get(id(grid))
    if cached is None or cached[0] is not grid:
        cached = (grid, find_doorways(grid))
        cache[id(grid)] = cached
    return cached[1]


class DoorwayResponder:
    """Responder for `perpendicular_alignment_to_doorway`."""

    name = TREE

    def __init__(self, *, out_cells: int = 2) -> None:
        self.out_cells = out_cells
        self._doorways: dict[int, tuple[GridMap, list[Doorway]]] = {}

    def doorways(self, grid: GridMap) -> list[Doorway]:
        """`find_doorways(grid)`, computed once per map."""
        return doorways_of(grid, self._doorways)

    def plan(self, ctx: ResponseContext) -> ResponsePlan:
        grid = ctx.grid
        door = choose_doorway(self.doorways(grid), ctx.robot_cell, ctx.detection.cells)
        if door is None:
            raise ResponseError(f"map {grid.name!r} has no doorway to align with")
        entering_raw = ctx.detection.evidence.get("entering")
        entering = (int(entering_raw[0]), int(entering_raw[1])) if entering_raw else None
        crossing = plan_crossing(
            grid,
            door,
            ctx.robot_cell,
            cleaned=ctx.cleaned,
            entering=entering,
            out_cells=self.out_cells,
            blocked=ctx.blocked_cells,
        )
        path = route(
            grid,
            ctx.robot_cell,
            crossing.approach_cell,
            blocked=set(door.cells) | ctx.blocked_cells,
            avoid=ctx.hazard_cells - set(door.cells),
        )
        instructions = move_steps(path) + crossing_instructions(crossing)
        points, _ = trace(grid, grid.cell_to_world(ctx.robot_cell), instructions)
        return ResponsePlan(
            tree=TREE,
            instructions=tuple(instructions),
            traversed_cells=tuple(cleaned_along(grid, points)),
            details={
                "doorway": [list(c) for c in door.cells],
                "passage": door.passage,
                "lane": crossing.lane,
                "travel": crossing.travel.value,
                "approach_cell": list(crossing.approach_cell),
                "exit_cell": list(crossing.exit_cell),
                "clearance_m": round(crossing.clearance_m, 4),
            },
        )
