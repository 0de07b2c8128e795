"""The ``matching`` coverage planner: a near-shortest closed walk from a maximum 2-matching.

A walk that visits every cell to clean and ends at the dock is an Euler trail of a connected
multigraph of grid edges; every cell needs two edge ends (one at the start and at the dock when
they differ), so the fewest moves come from the largest set of grid edges in which no cell has
more than two: a maximum 2-matching. The grid graph is bipartite (cells coloured by the parity of
row + column), so that is a maximum flow (source -> black cell capacity 2, black -> white grid
edge capacity 1, white cell -> sink capacity 2), solved by scipy's C Dinic.

The stages, each cheap, one module each:

0. `bridges`: bridges of the grid graph (Tarjan) are kept out of the matching: a closed walk
   crosses a bridge an even number of times anyway, and a matched path running through a
   one-cell corridor would leave its two odd ends in different rooms.
1. `sweep`, `two_matching`: choose a sweep axis per cell: the fewest maximal row/column runs
   that cover every cell (a minimum vertex cover of the run graph, Koenig via scipy's
   Hopcroft-Karp). Start from every edge along those runs, link run ends that sit side by side,
   then augment towards a maximum 2-matching with one max-flow over the residual graph,
   restricted to cells near a deficient cell: an unrestricted augmenting path zigzags across
   the runs it passes (measured: many more turns for a handful of moves). The restriction means
   the result is maximal (no free edge joins two cells short of an edge), not always maximum:
   on random grids it falls short of the maximum now and then. The components are even cycles
   and paths.
2. `merge`: merge components for free where a unit square holds one matched edge of each of
   two components on opposite sides (drop both, add the other two sides), cheapest change in
   turns first; splice a path into a cycle where its two ends touch two consecutive cells of
   the cycle.
3. `pairing`: make every degree even: pair the odd cells (path ends; start and dock when they
   differ) cheapest first. A path end may first slide along alternating edges (add an
   unmatched edge, drop the next matched one: no move added, a small cost per turn it adds),
   then walk a plain shortest path (a greedy T-join on a two-layer graph).
4. `connect`: square swaps again, now between components of the even multigraph (no edge of an
   even graph is a bridge, so any such swap joins two components at no cost), then connect what
   is left by a minimum spanning tree of shortest paths, each walked there and back (Mehlhorn's
   Steiner-tree construction over Voronoi regions).
5. `turns`: lower turns without adding moves: swap the parallel sides of unit squares (alone,
   or with a neighbouring square's swap when one alone saves nothing) where the corners'
   cheapest pass pairings turn less and the multigraph stays connected.
6. `euler`: walk the multigraph as an Euler trail with few turns (a transition system: each
   cell's cheapest pairing of edge ends, then the closed walks joined by re-pairing at shared
   cells, cheapest first; it often reaches the sum of the cells' cheapest pairings, not always),
   then drop short closed sub-walks that clean nothing new.

All shortest paths are scipy C Dijkstra runs over the reachable cells; cells already cleaned are
walked over but never required. `grid_graph` holds the cell and edge helpers the stages share,
`union_find` the disjoint sets that stages 2, 4, 5 and 6 merge pieces with.
"""

from __future__ import annotations

import numpy as np

from app.maps import Cell, GridMap
from app.pipeline.planning.matching.bridges import bridge_bits
from app.pipeline.planning.matching.connect import connecting_tree, merge_multigraph
from app.pipeline.planning.matching.euler import drop_redundant_loops, euler_trail
from app.pipeline.planning.matching.grid_graph import POPCOUNT, matched_edges
from app.pipeline.planning.matching.merge import merge_components
from app.pipeline.planning.matching.pairing import pair_odd_cells
from app.pipeline.planning.matching.turns import lower_turns
from app.pipeline.planning.matching.two_matching import max_two_matching

__all__ = ["cover_walk", "plan_matching"]


def plan_matching(grid: GridMap, start: Cell, cleaned: frozenset[Cell]) -> list[Cell]:
    """Cell path from `start` over every reachable cell not in `cleaned`, ending at the dock."""
    reachable = np.asarray(grid.reachable, dtype=bool)
    # Work on the bounding box of the reachable cells only (every stage is linear in the array
    # size, and real maps are mostly unknown space), with one cell of padding so that no
    # neighbour index can wrap across a row or leave the array.
    rows_any = np.flatnonzero(reachable.any(axis=1))
    cols_any = np.flatnonzero(reachable.any(axis=0))
    r0, c0 = int(rows_any[0]) - 1, int(cols_any[0]) - 1
    box = reachable[r0 + 1 : int(rows_any[-1]) + 1, c0 + 1 : int(cols_any[-1]) + 1]
    reach = np.pad(box, 1)
    height, width = reach.shape
    required = reach.copy()
    for r, c in cleaned:
        if 0 <= r - r0 < height and 0 <= c - c0 < width:
            required[r - r0, c - c0] = False
    required[start[0] - r0, start[1] - c0] = True
    required[grid.dock[0] - r0, grid.dock[1] - c0] = True
    s = (start[0] - r0) * width + start[1] - c0
    d = (grid.dock[0] - r0) * width + grid.dock[1] - c0
    walk = cover_walk(reach.ravel(), required.ravel(), width, s, d)
    return [(i // width + r0, i % width + c0) for i in walk]


def cover_walk(reach: np.ndarray, required: np.ndarray, width: int, s: int, d: int) -> list[int]:
    """Walk of flat cell indices from s to d over `reach` that visits every `required` cell.

    `reach` and `required` are flattened bool grids with a False border one cell wide; `width`
    is the padded row length; s and d must be required cells.
    """
    bridges = bridge_bits(required, width)
    dirs = max_two_matching(required, width, bridges)
    merge_components(dirs, required, width)
    odd = [int(i) for i in np.flatnonzero(required) if POPCOUNT[dirs[i]] == 1]
    if s != d:
        odd = sorted(set(odd) ^ {s, d})
    joins = pair_odd_cells(dirs, reach, required, width, odd, bridges)
    edges = merge_multigraph(matched_edges(dirs, width) + joins, required, width, s, d)
    edges.extend(connecting_tree(reach, width, required, edges))
    edges = lower_turns(edges, reach, width, s, d)
    walk = euler_trail(edges, s, d)
    return drop_redundant_loops(walk, required)
