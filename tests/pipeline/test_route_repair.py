"""Route repair (app/pipeline/planning/repair.py): the rest of a route, cut short around what a
recovery cleaned, on hand-made grids; and the executor choosing it over a worse fresh plan."""

from __future__ import annotations

import pytest

from app.maps import GridMap
from app.pipeline.behaviour.executor import Executor, ExecutorMode
from app.pipeline.behaviour.instructions import Instruction, moves_to_instructions
from app.pipeline.events import EventBus
from app.pipeline.kinematic import KinematicRobot
from app.pipeline.planning.coverage import moves_of, shortest_path
from app.pipeline.planning.repair import TURN_COST_MOVES, repair_route, route_cost
from app.pipeline.planning.replan import choose_replan

OPEN = """
########
#......#
#......#
#......#
#D.....#
########
"""


def row(r, c0, c1):
    step = 1 if c1 >= c0 else -1
    return [(r, c) for c in range(c0, c1 + step, step)]


def adjacent_steps(path):
    return all(
        abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip(path, path[1:], strict=False)
    )


@pytest.fixture
def grid():
    return GridMap.from_text(OPEN)


def path_on(grid):
    return lambda a, b: shortest_path(grid, a, b)


def test_route_cost_counts_moves_and_turns():
    assert route_cost([(1, 1)]) == 0
    assert route_cost(row(1, 1, 4)) == 3
    assert route_cost([(1, 1), (1, 2), (2, 2)]) == 2 + TURN_COST_MOVES
    # A reversal is two turns.
    assert route_cost([(1, 1), (1, 2), (1, 1)]) == 2 + 2 * TURN_COST_MOVES
    with pytest.raises(ValueError, match="not 4-adjacent"):
        route_cost([(1, 1), (2, 2)])


def test_a_cleaned_detour_on_the_old_route_is_cut_short(grid):
    # The old route goes along row 1 to the end, back along row 2, then row 3 out and back to
    # the dock's row. A recovery cleaned the far end of rows 1-2: the repaired route skips it.
    walk = row(1, 1, 6) + row(2, 6, 1) + row(3, 1, 6) + row(4, 6, 1)
    cleaned = set(row(1, 4, 6)) | set(row(2, 4, 6))
    to_clean = set(grid.reachable_cells()) - cleaned - {(1, 1)}
    out = repair_route((1, 1), walk, to_clean, path_on(grid), reachable=grid.reachable)
    assert out[0] == (1, 1) and out[-1] == grid.dock == (4, 1)
    assert adjacent_steps(out)
    assert to_clean <= set(out)
    assert not set(out) & (set(row(1, 5, 6)) | set(row(2, 5, 6)))
    assert route_cost(out) < route_cost(walk)


def test_a_stretch_as_short_as_its_shortest_path_is_kept(grid):
    walk = row(1, 1, 6) + [(2, 6), (3, 6)] + row(4, 6, 1)
    to_clean = set(walk) - {(1, 1)}
    out = repair_route((1, 1), walk, to_clean, path_on(grid), reachable=grid.reachable)
    assert out == walk


def test_the_robot_off_the_route_first_goes_to_the_first_dirty_cell(grid):
    walk = row(1, 1, 6) + row(2, 6, 1) + [(3, 1), (4, 1)]
    cleaned = set(row(1, 1, 6))  # the recovery did row 1; the robot now stands at its end
    to_clean = set(walk) - cleaned
    out = repair_route((1, 6), walk, to_clean, path_on(grid), reachable=grid.reachable)
    assert out == [(1, 6), *row(2, 6, 1), (3, 1), (4, 1)]


WITH_CABLE = """
########
#......#
#..#...#
#......#
#D.....#
########
"""
"""OPEN with (2, 3) blocked: what the executor's path_to sees with a pushed cable lying there."""


def test_stretches_over_cells_to_keep_off_are_rerouted(grid):
    # A pushed cable now lies on (2, 3): the old route's steps over it are replaced even though
    # the way round is longer (the path finder is the executor's, which keeps off the cable).
    walk = row(2, 1, 6) + [(3, 6)] + row(4, 6, 1)
    to_clean = {(2, 1), (2, 6), (3, 6)} | set(row(4, 6, 1))
    around = path_on(GridMap.from_text(WITH_CABLE))
    out = repair_route((2, 1), walk, to_clean, around, reachable=grid.reachable, avoid={(2, 3)})
    assert adjacent_steps(out) and to_clean <= set(out) and out[-1] == grid.dock
    assert (2, 3) not in out
    assert route_cost(out) > route_cost(walk)


def test_dirty_cells_the_old_route_never_visits_are_inserted(grid):
    walk = row(1, 1, 6) + [(2, 6), (3, 6)] + row(4, 6, 1)
    to_clean = set(grid.reachable_cells()) - {(1, 1)}
    out = repair_route((1, 1), walk, to_clean, path_on(grid), reachable=grid.reachable)
    assert adjacent_steps(out) and to_clean <= set(out)
    assert out[0] == (1, 1) and out[-1] == grid.dock


def test_an_empty_walk_is_an_error(grid):
    with pytest.raises(ValueError, match="empty walk"):
        repair_route((1, 1), [], {(1, 2)}, path_on(grid), reachable=grid.reachable)


# -- the executor's choice ------------------------------------------------------------------


def wandering_replans(fakes, grid):
    """The test planner, except that every plan after the first starts with a there-and-back
    trip to the far corner: a fresh plan the repaired old route beats."""

    def plan(start, cleaned):
        base = fakes.greedy_plan(grid, start, cleaned)
        if not plan.made:
            plan.made.append(base)
            return base
        there = fakes.bfs_path(grid, start, (1, 10))
        plan.made.append(moves_to_instructions(start, moves_of(there + there[::-1][1:])) + base)
        return plan.made[-1]

    plan.made = []
    return plan


def recover_and_replan(fakes, planner, *, before_replan=None):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    robot = KinematicRobot(grid)
    bus = EventBus()
    events = []
    bus.subscribe(events.append)
    plan_route = planner(fakes, grid)
    executor = Executor(robot, grid, plan_route, lambda a, b: fakes.bfs_path(grid, a, b), bus=bus)
    executor.start()
    fakes.step(executor, robot, 20 * 20)
    executor.enter_error_state("test")
    if before_replan is not None:
        before_replan(executor)
    executor.end_error_state(replan=True)
    fakes.step(executor, robot)
    plans = [e for e in events if e.kind == "plan_made"]
    assert len(plans) == 2
    return grid, executor, robot, plans[-1], plan_route


def test_after_a_recovery_a_repaired_route_cheaper_than_the_fresh_plan_is_driven(fakes):
    grid, executor, robot, plan, planner = recover_and_replan(fakes, wandering_replans)
    assert plan.source == "repaired" and executor.last_plan_source == "repaired"
    fresh = planner.made[-1]
    assert plan.moves == len(executor.instructions) < len(fresh)
    assert set(grid.reachable_cells()) - executor.cleaned <= {i.cell for i in executor.instructions}
    fakes.run_until(executor, robot, lambda: executor.mode is not ExecutorMode.COVERAGE)
    assert executor.mode is ExecutorMode.FINISHED
    assert executor.cleaned == set(grid.reachable_cells())


def test_a_fresh_plan_that_costs_the_same_is_kept(fakes):
    def greedy(fakes, grid):
        return lambda start, cleaned: fakes.greedy_plan(grid, start, cleaned)

    # The greedy planner from the robot's own spot on its route plans the rest of that route,
    # which the repair cannot beat: a tie keeps the fresh plan.
    _, executor, _, plan, _ = recover_and_replan(fakes, greedy)
    assert plan.source == "planner" and executor.last_plan_source == "planner"


def steps(start, cells):
    return moves_to_instructions(start, moves_of([start, *cells]))


def test_choose_replan_takes_the_cheaper_and_on_a_tie_the_fresh_plan(grid):
    path_to = path_on(grid)
    to_dock = [(3, 1), (4, 1)]
    # Rows 1-2 are left to clean. The old route snakes them column by column (many turns) and
    # comes back along row 2: every stretch is as short as a shortest path, so the repair
    # keeps it, and the fresh row-by-row plan is cheaper.
    columns = [(1, 2), (2, 2), (2, 3), (1, 3), (1, 4), (2, 4), (2, 5), (1, 5), (1, 6), (2, 6)]
    old_cells = [*columns, *row(2, 5, 1), *to_dock]
    fresh_cells = [*row(1, 2, 6), *row(2, 6, 1), *to_dock]
    cleaned = set(grid.reachable_cells()) - set(fresh_cells)
    old, fresh = steps((1, 1), old_cells), steps((1, 1), fresh_cells)
    route, source = choose_replan((1, 1), fresh, old, grid, cleaned, path_to)
    assert source == "planner" and route == fresh
    # The other way round the repaired old route wins; the same route both ways is a tie,
    # which keeps the fresh plan.
    route, source = choose_replan((1, 1), old, fresh, grid, cleaned, path_to)
    assert source == "repaired" and [i.cell for i in route] == fresh_cells
    route, source = choose_replan((1, 1), old, old, grid, cleaned, path_to)
    assert source == "planner" and route == old


def test_an_old_route_that_cannot_be_walked_leaves_the_fresh_plan(fakes):
    unreachable = (6, 10)

    def first_plan_ends_with_a_go_to(fakes, grid):
        def plan(start, cleaned):
            base = fakes.greedy_plan(grid, start, cleaned)
            first = not plan.made
            plan.made.append(base)
            return [*base, Instruction.go_to(unreachable)] if first else base

        plan.made = []
        return plan

    def no_path_there(executor):
        path_to = executor.context.path_to

        def guarded(a, b):
            if b == unreachable:
                raise ValueError(f"no path from {a} to {b}")
            return path_to(a, b)

        executor.context.path_to = guarded

    _, executor, _, plan, planner = recover_and_replan(
        fakes, first_plan_ends_with_a_go_to, before_replan=no_path_there
    )
    assert plan.source == "planner"
    assert executor.instructions == planner.made[-1]
