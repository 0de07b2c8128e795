"""What every standalone responder shares: its input, its output and route helpers.

A responder turns one matched detection into a `ResponsePlan`: the recovery tree to run, the
instructions to hand it, and what the plan expects to happen (the cells the robot will clean on
the way, details for the recovery record). Responders are pure: they read a `ResponseContext`
(map, detection, robot cell, cleaned cells) and never touch the robot or the executor.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

from app.maps import Cell, GridMap, cells_within
from app.pipeline.behaviour.instructions import Instruction, InstructionKind, Move
from app.pipeline.control.footprint import cell_centre_reached
from app.pipeline.detection.base import Detection
from app.pipeline.planning.coverage import shortest_path
from app.pipeline.recovery.fmea import Solution
from app.pipeline.robot_io import Pose2D

HEADING_OF_MOVE: dict[Move, float] = {
    Move.UP: math.pi / 2,
    Move.RIGHT: 0.0,
    Move.DOWN: -math.pi / 2,
    Move.LEFT: math.pi,
}
"""World heading of travel along each grid move (row 0 is the top, world y grows upwards)."""

OPPOSITE: dict[Move, Move] = {
    Move.UP: Move.DOWN,
    Move.DOWN: Move.UP,
    Move.LEFT: Move.RIGHT,
    Move.RIGHT: Move.LEFT,
}


class ResponseError(Exception):
    """The responder cannot make a plan for this situation; the message says why."""


@dataclass(frozen=True)
class ResponseContext:
    """Everything a responder may read.

    `hazard_cells` are the cells of other known anomalies (thresholds, cables): routes avoid
    them when they can. `robot_cell` is the robot's cell now; the detection's own `robot_cell`
    is where it was when the anomaly was detected (the same tick, normally).
    """

    grid: GridMap
    detection: Detection
    solution: Solution
    robot_cell: Cell
    pose: Pose2D
    cleaned: frozenset[Cell] = frozenset()
    planned_cells: tuple[Cell, ...] = ()
    hazard_cells: frozenset[Cell] = frozenset()
    replan: bool = True
    """Coverage will be replanned from wherever the recovery leaves the robot."""
    blocked_cells: frozenset[Cell] = frozenset()
    """Cells blocked in the robot's map (something there it must not drive into): plans never
    enter them."""
    seen: int = 1
    """How many times the pipeline has detected this anomaly, this detection included (the
    detection memory's count): a responder can give up on a place it failed at before."""

    @property
    def detection_cell(self) -> Cell:
        cell = self.detection.robot_cell
        return cell if cell is not None else self.robot_cell


@dataclass(frozen=True)
class ResponsePlan:
    """A responder's answer.

    For a BT solution `tree` and `instructions` go to the executor. A plan with `intervention`
    set asks a person (the manual solution): the tree then only holds the robot still.
    `traversed_cells` are the cells the plan's motion cleans by the executor's rule, in order
    (the executor tracks them itself from the pose; they are reported in the recovery record).
    `keep_clear` asks that, once the plan has succeeded, later routes keep off the anomaly's
    cells (a cable pushed out of the way must not be driven over on the way to the dock).
    """

    tree: str
    instructions: tuple[Instruction, ...] = ()
    traversed_cells: tuple[Cell, ...] = ()
    details: dict[str, Any] = field(default_factory=dict)
    intervention: str | None = None
    keep_clear: bool = False
    failure_message: str | None = None
    """What to ask the person if the tree fails (None: the controller's generic request)."""
    blocks: tuple[Cell, ...] = ()
    """Cells to mark blocked in the robot's map as the recovery starts: no later route
    enters them, and the run reports them as not cleanable."""
    replan: bool | None = None
    """True: coverage is replanned after this recovery whatever the run's setting (a route
    around newly blocked cells needs a new plan); None: the run's setting."""


class Responder(Protocol):
    """A standalone responder for one solution."""

    name: str

    def plan(self, ctx: ResponseContext) -> ResponsePlan:
        """Raises ResponseError when no plan can be made."""
        ...


# ---------------------------------------------------------------------------------------------
# Routes
# ---------------------------------------------------------------------------------------------


def route(
    grid: GridMap,
    start: Cell,
    goal: Cell,
    *,
    blocked: Collection[Cell] = frozenset(),
    avoid: Collection[Cell] = frozenset(),
) -> list[Cell]:
    """A* cells from `start` to `goal` (both included) that never enter `blocked` and keep out
    of `avoid` when some route allows it. Start and goal are never blocked.

    Raises ResponseError when no route exists.
    """
    for extra in (avoid, ()):
        closed = (set(blocked) | set(extra)) - {start, goal}
        try:
            return shortest_path(_without(grid, closed, start), start, goal)
        except ValueError:
            continue
    raise ResponseError(f"no route from {start} to {goal} around the blocked cells")


def _without(grid: GridMap, closed: set[Cell], start: Cell) -> GridMap:
    """The map with `closed` cells made obstacles, reachability taken from `start`."""
    if not grid.is_free(start):
        raise ResponseError(f"route start {start} is not a free cell")
    free = grid.free & grid.reachable
    for cell in closed:
        if grid.in_bounds(cell):
            free[cell] = False
    free[start] = True
    return replace(grid, free=free, dock=start)


def move_steps(cells: Sequence[Cell]) -> list[Instruction]:
    """MOVE instructions walking `cells` (the first cell is where the robot starts).

    Steps rather than one GO_TO: the executor plans a GO_TO's path itself on the bare map, which
    knows nothing of the anomaly the route goes around.
    """
    out = []
    for a, b in zip(cells, cells[1:], strict=False):
        delta = (b[0] - a[0], b[1] - a[1])
        move = next((m for m in Move if m.delta == delta), None)
        if move is None:
            raise ValueError(f"cells {a} and {b} are not 4-adjacent")
        out.append(Instruction.step(move, b))
    return out


def neighbourhood(cells: Iterable[Cell]) -> set[Cell]:
    """The cells 8-adjacent to `cells` (not including them)."""
    cells = set(cells)
    return cells_within(cells) - cells


# ---------------------------------------------------------------------------------------------
# What a plan cleans
# ---------------------------------------------------------------------------------------------


def trace(
    grid: GridMap, start_xy: tuple[float, float], instructions: Sequence[Instruction]
) -> tuple[list[tuple[float, float]], float]:
    """Planned positions of the robot's centre through `instructions`, sampled every <= 2 cm,
    and the final heading. MOVE/GO_TO go cell centre to cell centre (GO_TO straight: callers
    use it only next to its cell), DRIVE along the current heading, TURN_TO turns in place."""
    x, y = start_xy
    heading = 0.0
    points = [(x, y)]

    def go(tx: float, ty: float) -> None:
        nonlocal x, y
        steps = max(1, math.ceil(math.hypot(tx - x, ty - y) / 0.02))
        for k in range(1, steps + 1):
            points.append((x + (tx - x) * k / steps, y + (ty - y) * k / steps))
        x, y = tx, ty

    for ins in instructions:
        if ins.kind in (InstructionKind.MOVE, InstructionKind.GO_TO) and ins.cell is not None:
            tx, ty = grid.cell_to_world(ins.cell)
            if (tx, ty) != (x, y):
                heading = math.atan2(ty - y, tx - x)
            go(tx, ty)
        elif ins.kind is InstructionKind.TURN_TO:
            heading = ins.heading
        elif ins.kind is InstructionKind.DRIVE:
            go(x + ins.distance_m * math.cos(heading), y + ins.distance_m * math.sin(heading))
    return points, heading


def cleaned_along(grid: GridMap, points: Iterable[tuple[float, float]]) -> list[Cell]:
    """Reachable cells whose centre the robot's centre passes close enough to clean them (the
    executor's rule), in the order first reached."""
    out: dict[Cell, None] = {}
    for x, y in points:
        cell = cell_centre_reached(grid, x, y)
        if cell is not None and grid.is_reachable(cell):
            out.setdefault(cell, None)
    return list(out)
