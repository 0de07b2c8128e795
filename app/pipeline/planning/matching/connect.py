"""Connecting the even multigraph: free square swaps, then a tree of doubled shortest paths.

Once every degree is even the multigraph may still fall into several pieces. First, unit-square
swaps between two pieces join them at no cost in moves (no edge of an even graph is a bridge).
The pieces left are joined by a minimum spanning tree whose links are shortest paths, each
walked there and back so that degrees stay even (Mehlhorn's Steiner-tree construction over the
Voronoi regions of the pieces' cells).
"""

from __future__ import annotations

import heapq

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from app.pipeline.planning.matching.grid_graph import (
    DOWN,
    LEFT,
    RIGHT,
    TURN,
    UP,
    Edge,
    count_edges,
    edge_graph,
    grid_edge_arrays,
    grid_graph,
    path_to_source,
    swap_counts,
)
from app.pipeline.planning.matching.union_find import UnionFind


def merge_multigraph(
    edges: list[Edge], required: np.ndarray, width: int, s: int, d: int
) -> list[Edge]:
    """Square swaps between components of the even multigraph, fewest added turns first.

    Once every degree is even (a virtual edge s-d stands for the open trail), no edge is a
    bridge, so swapping one edge of each of two components for the square's other two sides
    always joins them without changing the number of moves.
    """
    n = required.size
    right = [0] * n
    down = [0] * n
    for a, b in edges:
        lo = min(a, b)
        if abs(b - a) == 1:
            right[lo] += 1
        else:
            down[lo] += 1
    n_comps, labels_np = connected_components(edge_graph([*edges, (s, d)], n), directed=False)
    labels = labels_np.tolist()
    comps = UnionFind(n_comps)

    def bits(i: int) -> int:
        return (
            (UP if down[i - width] else 0)
            | (RIGHT if right[i] else 0)
            | (DOWN if down[i] else 0)
            | (LEFT if right[i - 1] else 0)
        )

    def delta(i: int, kind: int) -> int:
        cells = (i, i + 1, i + width, i + width + 1)
        before = sum(TURN[bits(c)] for c in cells)
        swap_counts(right, down, i, width, kind, +1)
        after = sum(TURN[bits(c)] for c in cells)
        swap_counts(right, down, i, width, kind, -1)
        return after - before

    def kind_of(i: int) -> int:
        if right[i] and right[i + width]:
            return 1
        if down[i] and down[i + 1]:
            return 2
        return 0

    def split(i: int, kind: int) -> tuple[int, int]:
        other = i + width if kind == 1 else i + 1
        return comps.find(labels[i]), comps.find(labels[other])

    heap: list[tuple[int, int, int]] = []

    def push(i: int) -> None:
        if not required[i] or i + width + 1 >= n:
            return
        kind = kind_of(i)
        if kind:
            a, b = split(i, kind)
            if a != b:
                heapq.heappush(heap, (delta(i, kind), i, kind))

    # Only squares whose two sides lie in different components are candidates; at the start
    # the union-find is the identity, so the component labels decide.
    r_np, d_np = np.asarray(right), np.asarray(down)
    m = n - width - 1
    lab = labels_np
    kind1 = (r_np[:m] > 0) & (r_np[width : m + width] > 0)
    kind2 = ~kind1 & (d_np[:m] > 0) & (d_np[1 : m + 1] > 0)
    apart = (kind1 & (lab[:m] != lab[width : m + width])) | (kind2 & (lab[:m] != lab[1 : m + 1]))
    for i in np.flatnonzero(apart & required[:m]).tolist():
        push(i)
    while heap:
        cost, i, kind = heapq.heappop(heap)
        if kind_of(i) != kind:
            continue
        a, b = split(i, kind)
        if a == b:
            continue
        now = delta(i, kind)
        if now > cost:
            heapq.heappush(heap, (now, i, kind))
            continue
        swap_counts(right, down, i, width, kind, +1)
        comps.union(a, b)
        for j in (i - 1, i + 1) if kind == 1 else (i - width, i + width):
            push(j)
    return count_edges(right, down, width)


def _voronoi_links(
    graph: csr_matrix, reach: np.ndarray, width: int, sources: list[int], label: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Grid edges joining the Voronoi regions of different labels, cheapest first.

    Returns (u, v, pred, nearest source), sorted by the length of the source-to-source path
    through edge u-v; `label[source]` names the group a source belongs to.
    """
    dist, pred, nearest = dijkstra(
        graph, directed=False, indices=sources, return_predecessors=True, min_only=True
    )
    u, v = grid_edge_arrays(reach, width)
    su, sv = nearest[u], nearest[v]
    ok = (su >= 0) & (sv >= 0)
    u, v, su, sv = u[ok], v[ok], su[ok], sv[ok]
    cross = label[su] != label[sv]
    u, v = u[cross], v[cross]
    weight = dist[u] + dist[v] + 1
    order = np.argsort(weight, kind="stable")
    return u[order], v[order], pred, nearest


def connecting_tree(
    reach: np.ndarray, width: int, required: np.ndarray, edges: list[Edge]
) -> list[Edge]:
    """Doubled shortest paths that join all components (Kruskal over Voronoi links).

    The components are those of `edges` over the cells they touch and the required cells (a
    required cell on no edge is a component of its own); the paths run over `reach`.
    """
    n = reach.size
    on_walk = required.copy()
    if edges:
        a = np.array(edges)
        on_walk[a[:, 0]] = True
        on_walk[a[:, 1]] = True
    _, labels = connected_components(edge_graph(edges, n), directed=False)
    members = np.flatnonzero(on_walk)
    pieces = np.unique(labels[members])
    if pieces.size <= 1:
        return []
    graph = grid_graph(reach, width)
    u, v, pred, nearest = _voronoi_links(graph, reach, width, members.tolist(), labels)
    groups = UnionFind(pieces.tolist())
    out: list[Edge] = []
    for a, b in zip(u.tolist(), v.tolist(), strict=True):
        if not groups.union(int(labels[nearest[a]]), int(labels[nearest[b]])):
            continue
        path = path_to_source(pred, a)[::-1] + path_to_source(pred, b)
        for e in zip(path, path[1:], strict=False):
            out.extend((e, e))
        if groups.count == 1:
            break
    return out
