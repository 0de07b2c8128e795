"""The matching planner's stages (app/pipeline/planning/matching/), one invariant each.

Random small grids are drawn as in tests/pipeline/test_planner.py (plus a density, so that some
are mostly free rooms) and padded with a False border, as `cover_walk` receives them; the stages
then run in the planner's order, and each test checks what its stage promises about its output.
The checks use plain reference code (breadth-first components, brute-force bridges, Koenig's
theorem through a simple augmenting-path matching, brute-force pass pairings) rather than the
planner's helpers.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.maps import GridMap
from app.pipeline.planning.matching.bridges import bridge_bits
from app.pipeline.planning.matching.connect import connecting_tree, merge_multigraph
from app.pipeline.planning.matching.euler import drop_redundant_loops, euler_trail
from app.pipeline.planning.matching.grid_graph import DOWN, LEFT, RIGHT, UP, matched_edges
from app.pipeline.planning.matching.merge import merge_components
from app.pipeline.planning.matching.pairing import pair_odd_cells
from app.pipeline.planning.matching.sweep import sweep_axes
from app.pipeline.planning.matching.turns import lower_turns
from app.pipeline.planning.matching.two_matching import max_two_matching

FAST = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)

Edge = tuple[int, int]


# ---------------------------------------------------------------------------------------------
# Inputs
# ---------------------------------------------------------------------------------------------


def free_masks(draw: st.DrawFn, max_side: int, least_density: int = 5) -> np.ndarray:
    """A random rows x cols free mask, from sparse to fully free (dense masks give the large
    rooms where the merging and turn stages have work to do)."""
    rows = draw(st.integers(1, max_side))
    cols = draw(st.integers(1, max_side))
    density = draw(st.integers(least_density, 10))  # tenths of cells free, on average
    cells = draw(st.lists(st.integers(0, 9), min_size=rows * cols, max_size=rows * cols))
    return np.array(cells).reshape(rows, cols) < density


@st.composite
def grids(draw: st.DrawFn, max_side: int = 10, least_density: int = 5) -> GridMap:
    """A random free mask with a dock on a free cell; reachable = the dock's component."""
    free = free_masks(draw, max_side, least_density)
    rows, cols = free.shape
    dock_index = draw(st.integers(0, rows * cols - 1))
    dock = divmod(dock_index, cols)
    free[dock] = True
    return GridMap.from_array(free, dock=dock)


@st.composite
def masks(draw: st.DrawFn, max_side: int = 10) -> tuple[np.ndarray, int]:
    """A random set of cells to clean, possibly in several pieces, padded and flattened."""
    padded = np.pad(free_masks(draw, max_side), 1)
    return padded.ravel(), padded.shape[1]


@dataclass(frozen=True)
class Problem:
    """What `cover_walk` receives: flat padded masks, the padded row length, start and dock."""

    reach: np.ndarray
    required: np.ndarray
    width: int
    s: int
    d: int


@st.composite
def problems(draw: st.DrawFn, rooms: bool = False) -> Problem:
    """A reachable area, a start in it, some cells already cleaned (start and dock required).

    With `rooms`, mostly free grids up to 12 x 12: the turn-lowering pass rarely finds a swap
    in the small fragmented areas of sparse masks.
    """
    grid = draw(grids(12, 8) if rooms else grids())
    padded = np.pad(grid.reachable, 1)
    width = padded.shape[1]
    reach = padded.ravel()
    cells = np.flatnonzero(reach).tolist()
    d = (grid.dock[0] + 1) * width + grid.dock[1] + 1
    s = draw(st.one_of(st.just(d), st.sampled_from(cells)))
    cleaned = draw(st.lists(st.sampled_from(cells), max_size=len(cells)))
    required = reach.copy()
    required[cleaned] = False
    required[[s, d]] = True
    return Problem(reach, required, width, s, d)


class Stages:
    """The stages of `cover_walk` on one problem, each run (in the planner's order) the first
    time a test asks for its output: a test stops at its own stage, so a broken stage fails its
    test instead of feeding bad input to the later ones."""

    def __init__(self, p: Problem) -> None:
        self.p = p

    @cached_property
    def bridges(self) -> np.ndarray:
        return bridge_bits(self.p.required, self.p.width)

    @cached_property
    def merged(self) -> list[int]:
        p = self.p
        dirs = max_two_matching(p.required, p.width, self.bridges)
        merge_components(dirs, p.required, p.width)
        return dirs

    @cached_property
    def _pairing(self) -> tuple[list[int], list[Edge]]:
        p = self.p
        dirs = self.merged[:]
        odd = [i for i in np.flatnonzero(p.required).tolist() if degree_of(dirs[i]) == 1]
        if p.s != p.d:
            odd = sorted(set(odd) ^ {p.s, p.d})
        joins = pair_odd_cells(dirs, p.reach, p.required, p.width, odd, self.bridges)
        return dirs, joins

    @property
    def paired(self) -> list[int]:
        """The 2-matching after the pairing stage's slides."""
        return self._pairing[0]

    @property
    def joins(self) -> list[Edge]:
        """The edges pairing added."""
        return self._pairing[1]

    @cached_property
    def even(self) -> list[Edge]:
        return matched_edges(self.paired, self.p.width) + self.joins

    @cached_property
    def swapped(self) -> list[Edge]:
        return merge_multigraph(self.even, self.p.required, self.p.width, self.p.s, self.p.d)

    @cached_property
    def connected(self) -> list[Edge]:
        p = self.p
        return self.swapped + connecting_tree(p.reach, p.width, p.required, self.swapped)

    @cached_property
    def lowered(self) -> list[Edge]:
        return lower_turns(self.connected, self.p.reach, self.p.width, self.p.s, self.p.d)

    @cached_property
    def trail(self) -> list[int]:
        return euler_trail(self.lowered, self.p.s, self.p.d)

    @cached_property
    def walk(self) -> list[int]:
        return drop_redundant_loops(self.trail, self.p.required)


# ---------------------------------------------------------------------------------------------
# Reference code
# ---------------------------------------------------------------------------------------------


def degree_of(bits: int) -> int:
    return bin(bits).count("1")


def grid_edges(mask: np.ndarray, width: int) -> set[Edge]:
    """Every grid edge (low, high) between two cells of the flat padded `mask`."""
    cells = np.flatnonzero(mask).tolist()
    return {(a, a + step) for a in cells for step in (1, width) if mask[a + step]}


def bit_edges(dirs: list[int] | np.ndarray, width: int) -> set[Edge]:
    """The edges direction bits describe; fails unless both ends of every edge carry it."""
    sides = ((-width, UP, DOWN), (1, RIGHT, LEFT), (width, DOWN, UP), (-1, LEFT, RIGHT))
    out = set()
    for i, bits in enumerate(int(m) for m in dirs):
        for step, bit, back in sides:
            if bits & bit:
                assert int(dirs[i + step]) & back, f"edge {i}-{i + step} only seen from {i}"
                out.add((min(i, i + step), max(i, i + step)))
    return out


def pieces(nodes: set[int], edges: list[Edge] | set[Edge]) -> int:
    """Number of connected components of the graph on `nodes` plus every edge's ends."""
    adj: dict[int, list[int]] = {v: [] for v in nodes}
    for a, b in edges:
        adj.setdefault(a, []).append(b)
        adj.setdefault(b, []).append(a)
    seen: set[int] = set()
    count = 0
    for root in adj:
        if root in seen:
            continue
        count += 1
        seen.add(root)
        stack = [root]
        while stack:
            for w in adj[stack.pop()]:
                if w not in seen:
                    seen.add(w)
                    stack.append(w)
    return count


def degrees(edges: list[Edge]) -> Counter[int]:
    out: Counter[int] = Counter()
    for a, b in edges:
        out[a] += 1
        out[b] += 1
    return out


def undirected(edges: list[Edge]) -> Counter[Edge]:
    return Counter((min(a, b), max(a, b)) for a, b in edges)


def required_cells(p: Problem) -> set[int]:
    return set(np.flatnonzero(p.required).tolist())


def trail_ends_odd(p: Problem, edges: list[Edge]) -> None:
    """Every degree even, except the start and the dock when they differ (odd there)."""
    deg = degrees(edges)
    ends = {p.s, p.d} if p.s != p.d else set()
    for v in set(deg) | ends:
        assert deg[v] % 2 == (v in ends), f"cell {v} has degree {deg[v]}"


def max_matching(adj: dict[int, list[int]]) -> int:
    """Size of a maximum matching of a bipartite graph (Kuhn's augmenting paths)."""
    mate: dict[int, int] = {}

    def augment(left: int, seen: set[int]) -> bool:
        for right in adj[left]:
            if right in seen:
                continue
            seen.add(right)
            if right not in mate or augment(mate[right], seen):
                mate[right] = left
                return True
        return False

    return sum(augment(left, set()) for left in adj)


def pass_cost(a: int, b: int) -> int:
    """Turns of passing through a cell in on the edge at offset a, out at offset b (0: free)."""
    if a == 0 or b == 0 or a == -b:
        return 0
    return 2 if a == b else 1


@cache
def cheapest_pairing(ends: tuple[int, ...]) -> int:
    """Fewest turns over every way of pairing a cell's edge ends (offsets) into passes."""
    if not ends:
        return 0
    first, rest = ends[0], ends[1:]
    return min(
        pass_cost(first, rest[k]) + cheapest_pairing(rest[:k] + rest[k + 1 :])
        for k in range(len(rest))
    )


def pairing_turns(p: Problem, edges: list[Edge]) -> int:
    """Sum over cells of their cheapest pass pairing; a trail end pairs with a free end."""
    ends: dict[int, list[int]] = {}
    for a, b in edges:
        ends.setdefault(a, []).append(b - a)
        ends.setdefault(b, []).append(a - b)
    if p.s != p.d:
        for v in (p.s, p.d):
            ends.setdefault(v, []).append(0)
    return sum(cheapest_pairing(tuple(sorted(o))) for o in ends.values())


# ---------------------------------------------------------------------------------------------
# Stage invariants
# ---------------------------------------------------------------------------------------------


@FAST
@given(mask=masks())
def test_bridges_are_exactly_the_edges_whose_removal_disconnects_the_cells(mask) -> None:
    required, width = mask
    cells = set(np.flatnonzero(required).tolist())
    edges = grid_edges(required, width)
    base = pieces(cells, edges)
    expected = {e for e in edges if pieces(cells, edges - {e}) > base}
    assert bit_edges(bridge_bits(required, width), width) == expected


@FAST
@given(mask=masks())
def test_sweep_axes_sweep_the_fewest_runs_that_hold_every_cell(mask) -> None:
    required, width = mask
    cells = np.flatnonzero(required).tolist()
    # Maximal runs: a cell starts a new row (column) run unless its left (upper) cell is free.
    row_run: dict[int, int] = {}
    col_run: dict[int, int] = {}
    for c in cells:
        row_run[c] = row_run[c - 1] if required[c - 1] else c
    for c in sorted(cells, key=lambda c: (c % width, c)):
        col_run[c] = col_run[c - width] if required[c - width] else c
    run_graph: dict[int, list[int]] = {}
    for c in cells:
        run_graph.setdefault(row_run[c], []).append(col_run[c])
    fewest = max_matching(run_graph)  # Koenig: a minimum vertex cover of the run graph
    along = sweep_axes(required, width)
    swept = {("row", row_run[c]) if along[c] else ("col", col_run[c]) for c in cells}
    assert len(swept) == fewest


@FAST
@given(mask=masks())
def test_two_matching_uses_grid_edges_but_no_bridge_and_degree_at_most_two(mask) -> None:
    required, width = mask
    bridges = bridge_bits(required, width)
    dirs = max_two_matching(required, width, bridges)
    edges = bit_edges(dirs, width)
    assert edges <= grid_edges(required, width)
    assert not edges & bit_edges(bridges, width)
    assert all(degree_of(m) <= 2 for m in dirs)


@FAST
@given(mask=masks())
def test_two_matching_leaves_no_free_edge_between_two_cells_short_of_two(mask) -> None:
    required, width = mask
    bridges = bridge_bits(required, width)
    dirs = max_two_matching(required, width, bridges)
    free = grid_edges(required, width) - bit_edges(dirs, width) - bit_edges(bridges, width)
    for a, b in free:
        assert degree_of(dirs[a]) == 2 or degree_of(dirs[b]) == 2, f"{a}-{b} could be added"


@st.composite
def two_matchings(draw: st.DrawFn) -> tuple[np.ndarray, int, list[int]]:
    """(required, width, dirs): the planner's 2-matching of a random mask, or a random one (any
    subset of grid edges with at most two per cell; these leave more paths to splice)."""
    required, width = draw(masks())
    if draw(st.booleans()):
        return required, width, max_two_matching(required, width, bridge_bits(required, width))
    edges = sorted(grid_edges(required, width))
    keep = draw(st.lists(st.booleans(), min_size=len(edges), max_size=len(edges)))
    dirs = [0] * required.size
    for (a, b), k in zip(edges, keep, strict=True):
        if k and degree_of(dirs[a]) < 2 and degree_of(dirs[b]) < 2:
            bit_a, bit_b = (RIGHT, LEFT) if b - a == 1 else (DOWN, UP)
            dirs[a] |= bit_a
            dirs[b] |= bit_b
    return required, width, dirs


@FAST
@given(case=two_matchings())
def test_merging_never_raises_a_degree_above_two_nor_adds_components(case) -> None:
    required, width, dirs = case
    merged = dirs[:]
    merge_components(merged, required, width)
    cells = set(np.flatnonzero(required).tolist())
    assert bit_edges(merged, width) <= grid_edges(required, width)
    for i in cells:
        assert degree_of(dirs[i]) <= degree_of(merged[i]) <= 2, f"cell {i}"
    assert pieces(cells, bit_edges(merged, width)) <= pieces(cells, bit_edges(dirs, width))


def test_merging_splices_a_path_whose_ends_touch_a_cycle_into_it() -> None:
    # Rows 0-1: a 4-cycle; rows 2-3: a path (2,0)-(3,0)-(3,1)-(2,1) whose ends sit under the
    # cycle's bottom edge. No unit square holds a side of each, so only a splice joins them.
    required = np.pad(np.ones((4, 2), dtype=bool), 1)
    width = required.shape[1]
    required = required.ravel()

    def cell(r: int, c: int) -> int:
        return (r + 1) * width + c + 1

    cycle = [((0, 0), (0, 1)), ((0, 1), (1, 1)), ((1, 1), (1, 0)), ((1, 0), (0, 0))]
    path = [((2, 0), (3, 0)), ((3, 0), (3, 1)), ((3, 1), (2, 1))]
    dirs = [0] * required.size
    for a, b in cycle + path:
        i, j = cell(*a), cell(*b)
        for step, bit, back in ((1, RIGHT, LEFT), (width, DOWN, UP)):
            if abs(j - i) == step:
                dirs[min(i, j)] |= bit
                dirs[max(i, j)] |= back
    merge_components(dirs, required, width)
    cells = set(np.flatnonzero(required).tolist())
    assert all(degree_of(dirs[i]) == 2 for i in cells)
    assert pieces(cells, bit_edges(dirs, width)) == 1
    assert (cell(1, 0), cell(1, 1)) not in bit_edges(dirs, width)


@FAST
@given(p=problems())
def test_pairing_leaves_every_degree_even_but_the_trail_ends(p: Problem) -> None:
    run = Stages(p)
    trail_ends_odd(p, run.even)
    assert set(undirected(run.joins)) <= grid_edges(p.reach, p.width)
    # Slides only move matched edges around: still a 2-matching on the required cells.
    assert bit_edges(run.paired, p.width) <= grid_edges(p.required, p.width)
    assert all(degree_of(m) <= 2 for m in run.paired)


@FAST
@given(p=problems())
def test_multigraph_swaps_keep_every_degree_and_never_add_pieces(p: Problem) -> None:
    run = Stages(p)
    assert degrees(run.swapped) == degrees(run.even)
    assert set(undirected(run.swapped)) <= grid_edges(p.reach, p.width)
    cells = required_cells(p)
    assert pieces(cells, run.swapped) <= pieces(cells, run.even)


@FAST
@given(p=problems())
def test_connecting_tree_leaves_one_piece_over_every_required_cell_with_even_degrees(
    p: Problem,
) -> None:
    run = Stages(p)
    assert pieces(required_cells(p), run.connected) == 1
    trail_ends_odd(p, run.connected)
    assert set(undirected(run.connected)) <= grid_edges(p.reach, p.width)


@FAST
@given(p=problems(rooms=True))
def test_turn_lowering_keeps_moves_degrees_coverage_and_one_piece(p: Problem) -> None:
    run = Stages(p)
    assert len(run.lowered) == len(run.connected)  # one move per edge
    assert degrees(run.lowered) == degrees(run.connected)
    assert set(undirected(run.lowered)) <= grid_edges(p.reach, p.width)
    assert pieces(required_cells(p), run.lowered) == 1


@FAST
@given(p=problems(rooms=True))
def test_turn_lowering_never_increases_the_cells_cheapest_pairing_turns(p: Problem) -> None:
    # The pass scores swaps by this sum (what a least-turn trail through the cells costs);
    # the Euler trail built afterwards is measured to reach it in most cases, not all.
    run = Stages(p)
    assert pairing_turns(p, run.lowered) <= pairing_turns(p, run.connected)


@FAST
@given(p=problems())
def test_euler_trail_uses_each_edge_exactly_once_from_start_to_dock(p: Problem) -> None:
    run = Stages(p)
    assert run.trail[0] == p.s and run.trail[-1] == p.d
    steps = list(zip(run.trail, run.trail[1:], strict=False))
    assert undirected(steps) == undirected(run.lowered)


@FAST
@given(p=problems())
def test_dropping_loops_keeps_a_walk_from_start_to_dock_over_every_required_cell(
    p: Problem,
) -> None:
    run = Stages(p)
    walk = run.walk
    assert walk[0] == p.s and walk[-1] == p.d
    assert len(walk) <= len(run.trail)
    assert required_cells(p) <= set(walk)
    steps = undirected(list(zip(walk, walk[1:], strict=False)))
    assert set(steps) <= grid_edges(p.reach, p.width)
