"""Test fixtures for the pipeline: small text maps and a kinematic loop without MuJoCo."""

from __future__ import annotations

from collections import deque

from app.maps import Cell, GridMap
from app.pipeline.behaviour.executor import Executor, ExecutorMode
from app.pipeline.behaviour.instructions import Instruction, moves_to_instructions
from app.pipeline.kinematic import KinematicRobot

TWO_ROOMS = """
############
#....#.....#
#....#.....#
#..........#
#..........#
#....#.....#
#.D..#.....#
############
"""


def bfs_path(grid: GridMap, a: Cell, b: Cell) -> list[Cell]:
    """A shortest 4-connected path (test-only stand-in for the planner's A*)."""
    prev: dict[Cell, Cell | None] = {a: None}
    queue = deque([a])
    while queue:
        u = queue.popleft()
        if u == b:
            break
        for n in grid.neighbours(u):
            if n not in prev:
                prev[n] = u
                queue.append(n)
    path = [b]
    while prev[path[-1]] is not None:
        path.append(prev[path[-1]])  # type: ignore[arg-type]
    return path[::-1]


def greedy_plan(grid: GridMap, start: Cell, cleaned: frozenset[Cell]) -> list[Instruction]:
    """Test-only coverage planner: first unvisited neighbour, else BFS to the nearest, then dock."""
    todo = set(grid.reachable_cells()) - set(cleaned) - {start}
    cells = [start]
    while todo:
        here = cells[-1]
        nxt = next((n for n in grid.neighbours(here) if n in todo), None)
        if nxt is not None:
            cells.append(nxt)
            todo.discard(nxt)
            continue
        target = min(todo, key=lambda c: (len(bfs_path(grid, here, c)), c))
        leg = bfs_path(grid, here, target)[1:]
        cells += leg
        todo.difference_update(leg)
    cells += bfs_path(grid, cells[-1], grid.dock)[1:]
    moves = []
    for (r0, c0), (r1, c1) in zip(cells, cells[1:], strict=False):
        moves.append(
            {(-1, 0): "up", (1, 0): "down", (0, -1): "left", (0, 1): "right"}[(r1 - r0, c1 - c0)]
        )
    return moves_to_instructions(start, moves)


def make_executor(grid: GridMap, **kwargs) -> tuple[Executor, KinematicRobot]:
    robot = KinematicRobot(grid)
    executor = Executor(
        robot,
        grid,
        lambda start, cleaned: greedy_plan(grid, start, cleaned),
        lambda a, b: bfs_path(grid, a, b),
        **kwargs,
    )
    return executor, robot


def step(executor: Executor, robot: KinematicRobot, ticks: int = 1) -> None:
    for _ in range(ticks):
        executor.tick()
        robot.advance(0.05)


def run_until(executor: Executor, robot: KinematicRobot, done, max_s: float = 2000.0) -> None:
    while not done() and robot.sim_time < max_s:
        step(executor, robot)


def coverage_running(executor: Executor) -> bool:
    return executor.mode is ExecutorMode.COVERAGE
