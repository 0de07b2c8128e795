"""The 2-matching: grid edges, at most two per cell, that the closed walk will follow.

Every cell needs two edge ends in the walk, so the fewest moves come from the largest set of grid
edges in which no cell has more than two. The grid graph is bipartite (cells coloured by the
parity of row + column), so completing a 2-matching is a maximum flow (source -> black cell,
black -> white grid edge capacity 1, white cell -> sink, the cells' capacities their missing
degree), solved by scipy's Dinic. It starts from the sweep runs and their linked ends and
augments only near the cells still short of two edges.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_flow

from app.pipeline.planning.matching.grid_graph import DOWN, LEFT, POPCOUNT, RIGHT, UP, edge_bits
from app.pipeline.planning.matching.sweep import sweep_axes

_AUGMENT_REACH = 2
"""Cells a max-flow augmenting path may stray from a deficient cell (measured: 1-2 keeps
turns low at nearly the same number of moves; unbounded paths add staircases)."""


def max_two_matching(required: np.ndarray, width: int, bridges: np.ndarray) -> list[int]:
    """Per-cell direction bits of a 2-matching of the required cells' grid graph, bridges
    excluded.

    The matching starts from every edge along the runs `sweep_axes` picks, links run ends that
    sit side by side, then takes one max-flow over the residual graph restricted to cells within
    `_AUGMENT_REACH` of a cell short of two edges: maximum within that reach, and maximal (no
    free grid edge is left between two cells that both have fewer than two).
    """
    n = required.size
    hor = np.flatnonzero(required[:-1] & required[1:] & ((bridges[:-1] & RIGHT) == 0))
    ver_all = np.flatnonzero(
        required[:-width] & required[width:] & ((bridges[:-width] & DOWN) == 0)
    )
    along_rows = sweep_axes(required, width)
    dirs = np.zeros(n, dtype=np.int64)
    h_init = hor[along_rows[hor] & along_rows[hor + 1]]
    v_init = ver_all[~along_rows[ver_all] & ~along_rows[ver_all + width]]
    dirs[h_init] |= RIGHT
    dirs[h_init + 1] |= LEFT
    dirs[v_init] |= DOWN
    dirs[v_init + width] |= UP
    deg_list = [POPCOUNT[m] for m in dirs.tolist()]
    # Run ends side by side: link them directly (the turn of a boustrophedon).
    for edges_, step, bit_a, bit_b in (
        (ver_all, width, DOWN, UP),
        (hor, 1, RIGHT, LEFT),
    ):
        for a in edges_.tolist():
            if deg_list[a] < 2 and deg_list[a + step] < 2 and not dirs[a] & bit_a:
                dirs[a] |= bit_a
                dirs[a + step] |= bit_b
                deg_list[a] += 1
                deg_list[a + step] += 1
    deg = np.asarray(deg_list, dtype=np.int64)

    idx = np.arange(n)
    rows, cols = idx // width, idx % width
    black = ((rows + cols) % 2 == 0) & required
    white = ((rows + cols) % 2 == 1) & required
    short_black = np.flatnonzero(black & (deg < 2))
    short_white = np.flatnonzero(white & (deg < 2))
    if short_black.size == 0 or short_white.size == 0:
        return dirs.tolist()

    # Residual graph of the current matching: unmatched grid edges black -> white, matched ones
    # white -> black; source and sink arcs carry each cell's remaining degree.
    u = np.concatenate([hor, ver_all])
    v = np.concatenate([hor + 1, ver_all + width])
    bit_u = np.concatenate([np.full(hor.size, RIGHT), np.full(ver_all.size, DOWN)])
    # Only cells near a deficient cell take part: a long augmenting path would zigzag across
    # the straight runs it passes (a staircase of turns); the pairing stage closes those gaps.
    near = np.zeros(n, dtype=bool)
    near[short_black] = True
    near[short_white] = True
    for _ in range(_AUGMENT_REACH):
        grown = near.copy()
        grown[1:] |= near[:-1]
        grown[:-1] |= near[1:]
        grown[width:] |= near[:-width]
        grown[:-width] |= near[width:]
        near = grown & required
    local = near[u] & near[v]
    u, v, bit_u = u[local], v[local], bit_u[local]
    matched = (dirs[u] & bit_u) > 0
    b = np.where(black[u], u, v)
    w = np.where(black[u], v, u)
    src_node, sink_node = n, n + 1
    tails = np.concatenate(
        [np.where(matched, w, b), np.full(short_black.size, src_node), short_white]
    )
    heads = np.concatenate(
        [np.where(matched, b, w), short_black, np.full(short_white.size, sink_node)]
    )
    caps = np.concatenate(
        [np.ones(u.size, dtype=np.int32), 2 - deg[short_black], 2 - deg[short_white]]
    ).astype(np.int32)
    residual = csr_matrix((caps, (tails, heads)), shape=(n + 2, n + 2))
    flow = maximum_flow(residual, src_node, sink_node, method="dinic").flow.tocoo()
    moved = (flow.data > 0) & (flow.row < n) & (flow.col < n)
    out = dirs.tolist()
    for t, h in zip(flow.row[moved].tolist(), flow.col[moved].tolist(), strict=True):
        bit_t, bit_h = edge_bits(t, h, width)
        if black[t]:  # an unmatched black -> white edge carries flow: add it
            out[t] |= bit_t
            out[h] |= bit_h
        else:  # flow back along a matched edge: drop it
            out[t] &= ~bit_t
            out[h] &= ~bit_h
    return out
