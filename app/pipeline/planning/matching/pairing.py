"""Pairing the odd cells: every degree even, so that an Euler trail exists.

After the merges the odd cells are the path ends of the 2-matching; when the start and the dock
differ, both swap parity too (a trail's two ends have odd degree). They are paired cheapest
first, a greedy T-join: a path end may first slide along alternating edges (add an unmatched
edge, drop the next matched one: the end moves, no move is added), then the pair is joined by a
plain shortest path whose edges are added to the multigraph.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from app.pipeline.planning.matching.grid_graph import (
    DOWN,
    LEFT,
    POPCOUNT,
    RIGHT,
    TURN,
    UP,
    Edge,
    edge_bits,
    grid_edge_arrays,
    grid_graph,
    path_to_source,
    steps,
)

_SLIDE_COST = 1e-3
"""Cost of sliding a path end along an alternating pair of edges (free in moves; the small
cost prefers short slides, which conflict less with other pairs)."""
_SLIDE_TURN_COST = 0.25
"""Cost of a turn a slide adds, in moves."""
_LAYER_COST = 1e-6
"""Cost of leaving the slide layer for the plain-step layer at a cell: next to nothing, so that
moves and slide costs decide."""


def _slide_arcs(
    dirs: np.ndarray, required: np.ndarray, width: int, bridges: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arcs y -> y2 along which a path end at y can slide: add y-x (unmatched), drop x-y2.

    Sliding keeps every degree of the 2-matching except that the deficiency moves from y to
    y2, so a path end can travel to meet another one without adding a move. Returns (tails,
    heads, turns): `turns` estimates the turns a slide adds (x bending where it ran straight,
    y2 cut out of a straight run), so that a chain of slides does not turn straight runs
    into staircases when a plain step would do.
    """
    sides = steps(width)
    turn = np.asarray(TURN)
    cells = np.flatnonzero(required)
    tails, heads, turns = [], [], []
    for off1, bit1, back1 in sides:
        x = cells + off1
        ok = required[x] & ((dirs[cells] & bit1) == 0) & ((bridges[cells] & bit1) == 0)
        y, x = cells[ok], x[ok]
        for off2, bit2, _ in sides:
            if bit2 == back1:
                continue
            keep = (dirs[x] & bit2) > 0
            xk = x[keep]
            y2 = xk + off2
            x_after = (dirs[xk] & ~bit2) | back1
            bent = (turn[x_after] > turn[dirs[xk]]).astype(np.int64)
            cut = ((dirs[y2] == (UP | DOWN)) | (dirs[y2] == (LEFT | RIGHT))).astype(np.int64)
            tails.append(y[keep])
            heads.append(y2)
            turns.append(bent + cut)
    return np.concatenate(tails), np.concatenate(heads), np.concatenate(turns)


def pair_odd_cells(
    dirs: list[int],
    reach: np.ndarray,
    required: np.ndarray,
    width: int,
    odd: list[int],
    bridges: np.ndarray,
) -> list[Edge]:
    """Pair the odd cells: slide path ends together (free), then join them by shortest paths.

    A greedy T-join over a two-layer graph: layer 0 holds the slides of a path end (only cells
    of matching degree <= 1 may start there), layer 1 the plain grid steps, which are added
    moves. Pairs are taken cheapest first; those whose slides would touch cells already changed
    in this round wait for the next round, which searches again on the updated matching.
    Mutates `dirs` (the slides) and returns the added edges.
    """
    n = reach.size
    gu, gv = grid_edge_arrays(reach, width)
    added: list[Edge] = []
    pending = sorted(int(i) for i in odd)
    while len(pending) >= 2:
        arr = np.asarray(dirs)
        st, sh, sturn = _slide_arcs(arr, required, width, bridges)
        # Node i is cell i in the slide layer, i + n in the plain-step layer. Arcs: slides
        # (layer 0), layer 0 -> 1 at every cell, grid steps into layer 1 from either layer.
        # Nothing leads back to layer 0, so a chain is slides first, then plain steps.
        cells = np.arange(n)
        tails = np.concatenate([st, cells[reach], gu, gv, gu + n, gv + n])
        heads = np.concatenate([sh, cells[reach] + n, gv + n, gu + n, gv + n, gu + n])
        weights = np.concatenate(
            [
                _SLIDE_COST + _SLIDE_TURN_COST * sturn,
                np.full(int(reach.sum()), _LAYER_COST),
                np.ones(4 * gu.size),
            ]
        )
        graph = csr_matrix((weights, (tails, heads)), shape=(2 * n, 2 * n))
        starts = [i if POPCOUNT[dirs[i]] <= 1 else i + n for i in pending]
        dist, pred, nearest = dijkstra(
            graph, directed=True, indices=starts, return_predecessors=True, min_only=True
        )
        best = np.where(dist[:n] <= dist[n:], np.arange(n), np.arange(n) + n)
        bd = np.minimum(dist[:n], dist[n:])
        near = nearest[best]
        ok = (near[gu] >= 0) & (near[gv] >= 0) & (near[gu] != near[gv])
        cu, cv = gu[ok], gv[ok]
        order = np.argsort(bd[cu] + bd[cv], kind="stable")
        touched: set[int] = set()
        paired: set[int] = set()
        for a, b in zip(cu[order].tolist(), cv[order].tolist(), strict=True):
            sa, sb = int(near[a]) % n, int(near[b]) % n
            if sa in paired or sb in paired:
                continue
            chain_a = path_to_source(pred, int(best[a]))[::-1]
            chain_b = path_to_source(pred, int(best[b]))[::-1]
            # A slide also changes the cell between its ends: count the neighbours as used.
            cells_used = {
                c % n + off for c in (*chain_a, *chain_b) for off in (0, 1, -1, width, -width)
            }
            if paired and touched & cells_used:
                continue  # computed on a matching another pair has just changed: next round
            snapshot = dirs[:]
            trail = _apply_chain(dirs, chain_a, required, width, n)
            other = _apply_chain(dirs, chain_b, required, width, n) if trail else None
            if trail is None or other is None:
                # The two slides collide (they were searched independently): undo them and
                # join the two odd cells by a plain shortest path instead.
                dirs[:] = snapshot
                path = _plain_path(reach, width, sa, sb)
            else:
                path = trail + other[::-1]
            added.extend(zip(path, path[1:], strict=False))
            touched |= cells_used
            paired.update((sa, sb))
        pending = [i for i in pending if i not in paired]
    return added


def _apply_chain(
    dirs: list[int], chain: list[int], required: np.ndarray, width: int, n: int
) -> list[int] | None:
    """Apply the slides of a layered chain to `dirs`; return the plain trail's cells.

    Returns None (and leaves `dirs` unchanged) if a slide no longer fits the matching.
    """
    saved: dict[int, int] = {}
    trail = [chain[0] % n]
    for u, v in zip(chain, chain[1:], strict=False):
        if u < n and v < n:  # a slide from u to v through their common neighbour x
            x = _slide_middle(dirs, u, v, required, width)
            if x is None:
                for cell, m in saved.items():
                    dirs[cell] = m
                return None
            for cell in (u, x, v):
                saved.setdefault(cell, dirs[cell])
            bu, bx = edge_bits(u, x, width)
            cx, cv = edge_bits(x, v, width)
            dirs[u] |= bu
            dirs[x] = (dirs[x] | bx) & ~cx
            dirs[v] &= ~cv
            trail = [v]
        elif v % n != u % n:
            trail.append(v % n)
    return trail


def _slide_middle(dirs: list[int], y: int, y2: int, required: np.ndarray, width: int) -> int | None:
    """The cell x with y-x unmatched and x-y2 matched (None if the matching changed)."""
    for off in (-width, 1, width, -1):
        x = y + off
        if not required[x] or x == y2:
            continue
        step = y2 - x
        if step not in (-width, 1, width, -1):
            continue
        bit_yx, _ = edge_bits(y, x, width)
        bit_xy2, _ = edge_bits(x, y2, width)
        if not dirs[y] & bit_yx and dirs[x] & bit_xy2 and POPCOUNT[dirs[y]] <= 1:
            return x
    return None


def _plain_path(reach: np.ndarray, width: int, a: int, b: int) -> list[int]:
    """A shortest path of cells from a to b over `reach`."""
    graph = grid_graph(reach, width)
    _, pred = dijkstra(graph, directed=False, indices=a, return_predecessors=True)
    return path_to_source(pred, b)[::-1]
