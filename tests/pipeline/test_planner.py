"""Coverage planners: completeness, valid moves, replanning, A* optimality, reference maps."""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.maps import GridMap, load_map
from app.pipeline.planning.coverage import (
    DEFAULT_PLANNER,
    MOVE_DELTAS,
    PLANNERS,
    CoveragePlan,
    count_turns,
    coverage,
    overlap,
    plan_coverage,
    shortest_path,
)

MAPS_SOURCE = Path(__file__).resolve().parents[2] / ".." / "shared" / "maps-source"
REFERENCE_MAPS = {
    # name: (yaml path inside maps-source, dock world xy or None for the map's default)
    "aws_small_house": ("aws-robomaker-small-house-world/map.yaml", None),
    "aws_bookstore": ("aws-robomaker-bookstore-world/map.yaml", None),
    "tb3_house_gmapping": ("turtlebot3_neonavigation/turtlebot3_house.yaml", None),
    "tb3_world": ("turtlebot3/map.yaml", (-2.0, -0.5)),
}

FAST = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)


@st.composite
def grids(draw: st.DrawFn, max_side: int = 9) -> GridMap:
    """A random free mask with a dock on a free cell; reachable = the dock's component."""
    rows = draw(st.integers(1, max_side))
    cols = draw(st.integers(1, max_side))
    bits = draw(st.lists(st.booleans(), min_size=rows * cols, max_size=rows * cols))
    free = np.array(bits, dtype=bool).reshape(rows, cols)
    dock_index = draw(st.integers(0, rows * cols - 1))
    dock = divmod(dock_index, cols)
    free[dock] = True
    return GridMap.from_array(free, dock=dock)


def reachable_cells(grid: GridMap) -> list[tuple[int, int]]:
    return [(int(r), int(c)) for r, c in np.argwhere(grid.reachable)]


def assert_valid_plan(
    grid: GridMap, plan: CoveragePlan, start: tuple[int, int], cleaned: frozenset = frozenset()
) -> None:
    assert plan.cells[0] == start
    assert plan.cells[-1] == grid.dock
    assert plan.returns_to_dock
    assert len(plan.moves) == len(plan.cells) - 1 == plan.length
    for cell in plan.cells:
        assert grid.is_reachable(cell), f"{cell} is not reachable"
    for (r0, c0), move, (r1, c1) in zip(plan.cells, plan.moves, plan.cells[1:], strict=False):
        assert MOVE_DELTAS[move] == (r1 - r0, c1 - c0)
    targets = set(reachable_cells(grid)) - set(cleaned)
    assert targets <= set(plan.cells), f"missed {sorted(targets - set(plan.cells))}"
    assert coverage(plan, grid, cleaned) == 1.0


@pytest.mark.parametrize("planner", sorted(PLANNERS))
@FAST
@given(grid=grids())
def test_every_planner_covers_every_reachable_cell(planner: str, grid: GridMap) -> None:
    plan = plan_coverage(grid, grid.dock, planner=planner)
    assert plan.planner == planner
    assert_valid_plan(grid, plan, grid.dock)
    n = grid.reachable_count
    if n > 1:
        # A closed walk over n cells needs at least n moves, and the grid is bipartite.
        assert plan.length >= n and plan.length % 2 == 0


@pytest.mark.parametrize("planner", sorted(PLANNERS))
@FAST
@given(grid=grids(), data=st.data())
def test_replanning_covers_exactly_the_remainder(planner: str, grid: GridMap, data) -> None:
    cells = reachable_cells(grid)
    start = data.draw(st.sampled_from(cells))
    cleaned = frozenset(data.draw(st.lists(st.sampled_from(cells), max_size=len(cells))))
    plan = plan_coverage(grid, start, cleaned, planner=planner)
    assert_valid_plan(grid, plan, start, cleaned)


def test_start_away_from_dock_ends_at_dock() -> None:
    grid = GridMap.from_text("......\n.####.\n......\n..D...")
    for planner in PLANNERS:
        plan = plan_coverage(grid, (0, 5), planner=planner)
        assert_valid_plan(grid, plan, (0, 5))


def test_open_rectangle_is_a_hamiltonian_cycle() -> None:
    # 4 x 6 cells: a Hamiltonian cycle exists, so the best plan has exactly 24 moves.
    grid = GridMap.from_text("D.....\n......\n......\n......")
    plan = plan_coverage(grid, grid.dock)
    assert plan.length == 24
    assert overlap(plan, grid) == pytest.approx(24 / 23)


def test_dissertation_planner_takes_first_free_neighbour_in_fixed_order() -> None:
    # From the dock the order up, right, down, left sends it up first, then right.
    grid = GridMap.from_text("...\n.D.\n...")
    plan = plan_coverage(grid, grid.dock, planner="dissertation")
    assert plan.moves[:3] == ["up", "right", "down"]


def test_unreachable_start_is_rejected() -> None:
    grid = GridMap.from_text("D.#.\n..#.")
    with pytest.raises(ValueError, match="not reachable"):
        plan_coverage(grid, (0, 3))
    with pytest.raises(ValueError, match="outside"):
        plan_coverage(grid, (5, 5))
    with pytest.raises(ValueError, match="unknown planner"):
        plan_coverage(grid, grid.dock, planner="nope")


def test_turns_count_reversals_twice() -> None:
    assert count_turns(["up", "up", "right", "down", "up"]) == 1 + 1 + 2
    assert count_turns([]) == 0


def bfs_distance(grid: GridMap, a: tuple[int, int], b: tuple[int, int]) -> int | None:
    seen = {a: 0}
    queue = deque([a])
    while queue:
        cell = queue.popleft()
        if cell == b:
            return seen[cell]
        for n in grid.neighbours(cell):
            if n not in seen:
                seen[n] = seen[cell] + 1
                queue.append(n)
    return None


@FAST
@given(grid=grids(), data=st.data())
def test_shortest_path_is_optimal(grid: GridMap, data) -> None:
    cells = reachable_cells(grid)
    a = data.draw(st.sampled_from(cells))
    b = data.draw(st.sampled_from(cells))
    path = shortest_path(grid, a, b)
    assert path[0] == a and path[-1] == b
    assert len(path) - 1 == bfs_distance(grid, a, b)
    for (r0, c0), (r1, c1) in zip(path, path[1:], strict=False):
        assert abs(r0 - r1) + abs(c0 - c1) == 1
        assert grid.is_reachable((r1, c1))


def test_shortest_path_errors() -> None:
    grid = GridMap.from_text("D.#.\n..#.")
    with pytest.raises(ValueError, match="goal"):
        shortest_path(grid, (0, 0), (0, 3))
    with pytest.raises(ValueError, match="start"):
        shortest_path(grid, (0, 2), (0, 0))


def reference_grid(name: str) -> GridMap:
    if not MAPS_SOURCE.is_dir():
        pytest.skip(f"reference maps not present at {MAPS_SOURCE}")
    rel, dock_xy = REFERENCE_MAPS[name]
    return load_map(MAPS_SOURCE / rel, dock_xy=dock_xy)


@pytest.mark.parametrize("name", sorted(REFERENCE_MAPS))
def test_default_planner_on_reference_maps(name: str) -> None:
    grid = reference_grid(name)
    plan = plan_coverage(grid, grid.dock, planner=DEFAULT_PLANNER)
    assert_valid_plan(grid, plan, grid.dock)
    # Deterministic quality figure (the benchmark also reports it): within 5 % of the bound.
    assert overlap(plan, grid) <= 1.05


def test_replanning_on_a_reference_map_stays_complete() -> None:
    grid = reference_grid("aws_small_house")
    rng = np.random.default_rng(7)
    first = plan_coverage(grid, grid.dock)
    stop = int(rng.integers(len(first.cells) // 4, len(first.cells) // 2))
    cleaned = frozenset(first.cells[: stop + 1])
    again = plan_coverage(grid, first.cells[stop], cleaned)
    assert_valid_plan(grid, again, first.cells[stop], cleaned)
    remaining = grid.reachable_count - len(cleaned)
    assert again.length <= 1.2 * remaining + 60
