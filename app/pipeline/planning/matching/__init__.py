"""The ``matching`` coverage planner: a near-shortest closed walk from a maximum 2-matching.

A walk that visits every cell to clean and ends at the dock is an Euler trail of a connected
multigraph of grid edges; every cell needs two edge ends (one at the start and at the dock when
they differ), so the fewest moves come from the largest set of grid edges in which no cell has
more than two: a maximum 2-matching. The grid graph is bipartite (cells coloured by the parity of
row + column), so that is a maximum flow (source -> black cell capacity 2, black -> white grid
edge capacity 1, white cell -> sink capacity 2), solved by scipy's C Dinic.

The stages, each cheap:

0. Bridges of the grid graph (Tarjan) are kept out of the matching: a closed walk crosses a
   bridge an even number of times anyway, and a matched path running through a one-cell
   corridor would leave its two odd ends in different rooms.
1. Choose a sweep axis per cell: the fewest maximal row/column runs that cover every cell (a
   minimum vertex cover of the run graph, Koenig via scipy's Hopcroft-Karp). Start from every
   edge along those runs, link run ends that sit side by side, then augment to a maximum
   2-matching with one max-flow over the residual graph, restricted to cells near a deficient
   cell: an unrestricted augmenting path zigzags across the runs it passes (measured: many
   more turns for a handful of moves). The components are even cycles and paths.
2. Merge components for free where a unit square holds one matched edge of each of two
   components on opposite sides (drop both, add the other two sides), cheapest change in turns
   first (union-find); splice a path into a cycle where its two ends touch two consecutive
   cells of the cycle.
3. Make every degree even: pair the odd cells (path ends; start and dock when they differ)
   cheapest first. A path end may first slide along alternating edges (add an unmatched edge,
   drop the next matched one: no move added, a small cost per turn it adds), then walk a plain
   shortest path (a greedy T-join over Voronoi regions, on a two-layer graph).
4. Square swaps again, now between components of the even multigraph (no edge of an even
   graph is a bridge, so any such swap joins two components at no cost), then connect what is
   left by a minimum spanning tree of shortest paths, each walked there and back (Mehlhorn's
   Steiner-tree construction over Voronoi regions).
5. Lower turns without adding moves: swap the parallel sides of unit squares (alone, or with
   a neighbouring square's swap when one alone saves nothing) where the corners' cheapest
   pass pairings turn less and the multigraph stays connected.
6. Walk the multigraph as an Euler trail with few turns (a transition system: each cell's
   cheapest pairing of edge ends, then the closed walks joined by re-pairing at shared cells,
   cheapest first; measured to reach the sum of the cells' cheapest pairings), then drop short
   closed sub-walks that clean nothing new.

All shortest paths are scipy C Dijkstra runs over the reachable cells; cells already cleaned are
walked over but never required.
"""

from __future__ import annotations

import heapq

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import (
    connected_components,
    dijkstra,
    maximum_bipartite_matching,
    maximum_flow,
)

from app.maps import GridMap
from app.pipeline.planning.matching.union_find import UnionFind

Cell = tuple[int, int]

_UP, _RIGHT, _DOWN, _LEFT = 1, 2, 4, 8
"""Direction bits of a cell's matched edges."""

_TURN = [1 if m in (3, 6, 9, 12) else 0 for m in range(16)]
"""1 for a cell whose two matched edges are perpendicular (the walk turns there)."""

_POPCOUNT = [bin(m).count("1") for m in range(16)]

_LOOP_WINDOW = 12
"""Longest closed sub-walk (moves) the clean-up step checks for removal."""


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
    n = reach.size
    bridges = _bridges(required, width)
    dirs = _max_two_matching(required, width, bridges)
    _merge_components(dirs, required, width)
    odd = [int(i) for i in np.flatnonzero(required) if _POPCOUNT[dirs[i]] == 1]
    if s != d:
        odd = sorted(set(odd) ^ {s, d})
    joins = _pair_odd_cells(dirs, reach, required, width, odd, bridges)
    edges = _merge_multigraph(_matched_edges(dirs, width) + joins, required, width, s, d)
    graph = _grid_graph(reach, width)
    edges.extend(_connecting_tree(graph, reach, width, required, edges, n))
    edges = _lower_turns(edges, reach, width, s, d)
    walk = _euler_trail(edges, s, d)
    return _drop_redundant_loops(walk, required)


# ---------------------------------------------------------------------------------------------
# Stage 1: maximum 2-matching
# ---------------------------------------------------------------------------------------------


def _bridges(required: np.ndarray, width: int) -> np.ndarray:
    """Direction bits of the bridges of the required cells' grid graph (Tarjan, iterative).

    Any closed walk crosses a bridge an even number of times, so the planner never puts one in
    the 2-matching (where it would let a path run from one side into the other and leave its
    two odd ends far apart); the connecting tree walks bridges there and back instead.
    """
    n = required.size
    req = required.tolist()
    disc = [0] * n
    low = [0] * n
    bits = [0] * n
    steps = ((-width, _UP, _DOWN), (1, _RIGHT, _LEFT), (width, _DOWN, _UP), (-1, _LEFT, _RIGHT))
    clock = 0
    for root in np.flatnonzero(required).tolist():
        if disc[root]:
            continue
        clock += 1
        disc[root] = low[root] = clock
        stack = [[root, -1, 0]]
        while stack:
            frame = stack[-1]
            v, parent, k = frame
            if k < 4:
                frame[2] = k + 1
                w = v + steps[k][0]
                if not req[w] or w == parent:
                    continue
                if disc[w]:
                    if disc[w] < low[v]:
                        low[v] = disc[w]
                else:
                    clock += 1
                    disc[w] = low[w] = clock
                    stack.append([w, v, 0])
                continue
            stack.pop()
            if parent >= 0:
                if low[v] < low[parent]:
                    low[parent] = low[v]
                if low[v] > disc[parent]:
                    bit_p, bit_v = _bits(parent, v, width)
                    bits[parent] |= bit_p
                    bits[v] |= bit_v
    return np.asarray(bits, dtype=np.int64)


def _sweep_axes(required: np.ndarray, width: int) -> np.ndarray:
    """True where a cell is swept along its row, False along its column.

    Every cell lies on one maximal row run and one maximal column run; a boustrophedon turns
    about twice per run it sweeps, so the runs to sweep are a minimum set of runs covering
    every cell: a minimum vertex cover of the bipartite run graph (one edge per cell), which by
    Koenig's theorem follows from a maximum bipartite matching (scipy, Hopcroft-Karp).
    """
    n = required.size
    height = n // width
    flat_t = required.reshape(height, width).T.ravel()
    h_start = required & ~np.concatenate([[False], required[:-1]])
    v_start = flat_t & ~np.concatenate([[False], flat_t[:-1]])
    h_id = np.cumsum(h_start) - 1
    v_id_t = np.cumsum(v_start) - 1
    v_id = v_id_t.reshape(width, height).T.ravel()
    cells = np.flatnonzero(required)
    hc, vc = h_id[cells], v_id[cells]
    n_h, n_v = int(h_start.sum()), int(v_start.sum())
    bi = csr_matrix((np.ones(cells.size, dtype=np.int8), (hc, vc)), shape=(n_h, n_v))
    match_of_h = maximum_bipartite_matching(bi, perm_type="column")
    match_of_v = np.full(n_v, -1, dtype=np.int64)
    matched_h = np.flatnonzero(match_of_h >= 0)
    match_of_v[match_of_h[matched_h]] = matched_h
    # Koenig: from the unmatched row runs, alternate (any edge to a column run, its matching
    # edge back); cover = row runs not reached + column runs reached.
    indptr, indices = bi.indptr.tolist(), bi.indices.tolist()
    mv = match_of_v.tolist()
    seen_h = bytearray(n_h)
    seen_v = bytearray(n_v)
    queue = np.flatnonzero(match_of_h < 0).tolist()
    for h in queue:
        seen_h[h] = 1
    while queue:
        nxt = []
        for h in queue:
            for v in indices[indptr[h] : indptr[h + 1]]:
                if not seen_v[v]:
                    seen_v[v] = 1
                    m = mv[v]
                    if m >= 0 and not seen_h[m]:
                        seen_h[m] = 1
                        nxt.append(m)
        queue = nxt
    h_cover = np.frombuffer(bytes(seen_h), dtype=np.uint8) == 0
    v_cover = np.frombuffer(bytes(seen_v), dtype=np.uint8) == 1
    along = np.zeros(n, dtype=bool)
    # A cell on two covering runs keeps the row (either works); one on neither cannot exist.
    along[cells] = h_cover[hc] | ~v_cover[vc]
    return along


def _max_two_matching(required: np.ndarray, width: int, bridges: np.ndarray) -> list[int]:
    """Per-cell direction bits of a maximum 2-matching of the required cells' grid graph,
    bridges excluded.

    The matching starts from the straight runs `_sweep_axes` picks, so a narrow corridor is
    swept along its length and a wide room across its short side, as a boustrophedon would.
    """
    n = required.size
    hor = np.flatnonzero(required[:-1] & required[1:] & ((bridges[:-1] & _RIGHT) == 0))
    ver_all = np.flatnonzero(
        required[:-width] & required[width:] & ((bridges[:-width] & _DOWN) == 0)
    )
    along_rows = _sweep_axes(required, width)
    dirs = np.zeros(n, dtype=np.int64)
    h_init = hor[along_rows[hor] & along_rows[hor + 1]]
    v_init = ver_all[~along_rows[ver_all] & ~along_rows[ver_all + width]]
    dirs[h_init] |= _RIGHT
    dirs[h_init + 1] |= _LEFT
    dirs[v_init] |= _DOWN
    dirs[v_init + width] |= _UP
    deg_list = [_POPCOUNT[m] for m in dirs.tolist()]
    # Run ends side by side: link them directly (the turn of a boustrophedon).
    for edges_, step, bit_a, bit_b in (
        (ver_all, width, _DOWN, _UP),
        (hor, 1, _RIGHT, _LEFT),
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
    bit_u = np.concatenate([np.full(hor.size, _RIGHT), np.full(ver_all.size, _DOWN)])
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
        bit_t, bit_h = _bits(t, h, width)
        if black[t]:  # an unmatched black -> white edge carries flow: add it
            out[t] |= bit_t
            out[h] |= bit_h
        else:  # flow back along a matched edge: drop it
            out[t] &= ~bit_t
            out[h] &= ~bit_h
    return out


def _bits(a: int, b: int, width: int) -> tuple[int, int]:
    """Direction bits (seen from a, seen from b) of the grid edge a-b."""
    step = b - a
    if step == 1:
        return _RIGHT, _LEFT
    if step == -1:
        return _LEFT, _RIGHT
    if step == width:
        return _DOWN, _UP
    return _UP, _DOWN


def _matched_edges(dirs: list[int], width: int) -> list[tuple[int, int]]:
    arr = np.asarray(dirs)
    hor = np.flatnonzero(arr & _RIGHT)
    ver = np.flatnonzero(arr & _DOWN)
    tails = np.concatenate([hor, ver]).tolist()
    heads = np.concatenate([hor + 1, ver + width]).tolist()
    return list(zip(tails, heads, strict=True))


# ---------------------------------------------------------------------------------------------
# Stage 2: free merges
# ---------------------------------------------------------------------------------------------


class _Components:
    """Union-find over matching components, tracking which are cycles."""

    def __init__(self, dirs: list[int], required: np.ndarray, width: int) -> None:
        edges = _matched_edges(dirs, width)
        n = len(dirs)
        if edges:
            a = np.array(edges)
            adj = csr_matrix((np.ones(len(a), dtype=np.int8), (a[:, 0], a[:, 1])), shape=(n, n))
        else:
            adj = csr_matrix((n, n), dtype=np.int8)
        n_comps, labels = connected_components(adj, directed=False)
        deg = np.array([_POPCOUNT[m] for m in dirs])
        not_two = np.bincount(labels[required], weights=(deg[required] != 2), minlength=n_comps)
        self.label = labels.tolist()
        self.sets = UnionFind(n_comps)
        self.cycle = (not_two == 0).tolist()
        """Whether a component is a cycle, kept at its union-find root."""

    def find(self, x: int) -> int:
        return self.sets.find(x)

    def of_cell(self, cell: int) -> int:
        return self.sets.find(self.label[cell])

    def union(self, a: int, b: int, cycle: bool) -> None:
        """Merge components a and b (b's root stays the root) into a cycle or a path."""
        self.sets.union(a, b)
        self.cycle[self.sets.find(b)] = cycle


def _square_delta(dirs: list[int], i: int, width: int, horizontal: bool) -> int:
    """Change in turn count if the two parallel matched edges of square i are swapped."""
    a, b, c, e = i, i + 1, i + width, i + width + 1
    if horizontal:  # edges a-b, c-e become a-c, b-e
        new = (
            (dirs[a] & ~_RIGHT) | _DOWN,
            (dirs[b] & ~_LEFT) | _DOWN,
            (dirs[c] & ~_RIGHT) | _UP,
            (dirs[e] & ~_LEFT) | _UP,
        )
    else:  # edges a-c, b-e become a-b, c-e
        new = (
            (dirs[a] & ~_DOWN) | _RIGHT,
            (dirs[b] & ~_DOWN) | _LEFT,
            (dirs[c] & ~_UP) | _RIGHT,
            (dirs[e] & ~_UP) | _LEFT,
        )
    old = _TURN[dirs[a]] + _TURN[dirs[b]] + _TURN[dirs[c]] + _TURN[dirs[e]]
    return sum(_TURN[m] for m in new) - old


def _square_kind(dirs: list[int], i: int, width: int) -> int:
    """1 if square i holds two matched horizontal sides, 2 for two vertical sides, else 0."""
    if dirs[i] & _RIGHT and dirs[i + width] & _RIGHT:
        return 1
    if dirs[i] & _DOWN and dirs[i + 1] & _DOWN:
        return 2
    return 0


def _merge_components(dirs: list[int], required: np.ndarray, width: int) -> None:
    """Zero-cost merges in place: square swaps (fewest added turns first), then path splices."""
    comps = _Components(dirs, required, width)
    arr = np.asarray(dirs)
    sq = required[: -width - 1] & required[1:-width] & required[width:-1] & required[width + 1 :]
    hh = sq & ((arr[: -width - 1] & _RIGHT) > 0) & ((arr[width:-1] & _RIGHT) > 0)
    vv = sq & ((arr[: -width - 1] & _DOWN) > 0) & ((arr[1:-width] & _DOWN) > 0)
    heap: list[tuple[int, int, int]] = []
    for kind, mask in ((1, hh), (2, vv)):
        for i in np.flatnonzero(mask).tolist():
            a, b = comps.of_cell(i), comps.of_cell(i + width if kind == 1 else i + 1)
            if a != b and (comps.cycle[a] or comps.cycle[b]):
                heapq.heappush(heap, (_square_delta(dirs, i, width, kind == 1), i, kind))
    while heap:
        delta, i, kind = heapq.heappop(heap)
        if _square_kind(dirs, i, width) != kind:
            continue
        other = i + width if kind == 1 else i + 1
        a, b = comps.of_cell(i), comps.of_cell(other)
        if a == b or not (comps.cycle[a] or comps.cycle[b]):
            continue
        now = _square_delta(dirs, i, width, kind == 1)
        if now > delta:
            heapq.heappush(heap, (now, i, kind))
            continue
        _swap_square(dirs, i, width, kind)
        comps.union(a, b, comps.cycle[a] and comps.cycle[b])
        # The new sides may now pair with matched edges of the neighbouring squares.
        for j in (i - 1, i + 1) if kind == 1 else (i - width, i + width):
            if not (required[j] and required[j + 1] and required[j + width]):
                continue
            if not required[j + width + 1]:
                continue
            k = _square_kind(dirs, j, width)
            if k:
                heapq.heappush(heap, (_square_delta(dirs, j, width, k == 1), j, k))
    _splice_paths(dirs, required, width, comps)


def _swap_square(dirs: list[int], i: int, width: int, kind: int) -> None:
    a, b, c, e = i, i + 1, i + width, i + width + 1
    if kind == 1:
        dirs[a] = (dirs[a] & ~_RIGHT) | _DOWN
        dirs[b] = (dirs[b] & ~_LEFT) | _DOWN
        dirs[c] = (dirs[c] & ~_RIGHT) | _UP
        dirs[e] = (dirs[e] & ~_LEFT) | _UP
    else:
        dirs[a] = (dirs[a] & ~_DOWN) | _RIGHT
        dirs[b] = (dirs[b] & ~_DOWN) | _LEFT
        dirs[c] = (dirs[c] & ~_UP) | _RIGHT
        dirs[e] = (dirs[e] & ~_UP) | _LEFT


def _splice_paths(dirs: list[int], required: np.ndarray, width: int, comps: _Components) -> None:
    """Close a path into a cycle where its ends p, q touch consecutive cycle cells x, y."""
    steps = ((-width, _UP, _DOWN), (1, _RIGHT, _LEFT), (width, _DOWN, _UP), (-1, _LEFT, _RIGHT))
    ends: dict[int, list[int]] = {}
    for i in np.flatnonzero(required).tolist():
        if _POPCOUNT[dirs[i]] == 1:
            ends.setdefault(comps.of_cell(i), []).append(i)
    for root, pair in ends.items():
        if len(pair) != 2 or comps.find(root) != root or comps.cycle[root]:
            continue
        p, q = pair
        done = False
        for dp, bit_p, bit_px in steps:
            x = p + dp
            if done or not required[x] or _POPCOUNT[dirs[x]] != 2:
                continue
            cx = comps.of_cell(x)
            if cx == root or not comps.cycle[cx]:
                continue
            for dx, bit_x, bit_xy in steps:
                if not dirs[x] & bit_x:
                    continue
                y = x + dx
                dq = y - q
                match = next((st for st in steps if st[0] == dq), None)
                if match is None or y == p:
                    continue
                _, bit_q, bit_qy = match
                # Drop cycle edge x-y, add p-x and q-y: the path becomes part of the cycle.
                dirs[x] &= ~bit_x
                dirs[y] &= ~bit_xy
                dirs[p] |= bit_p
                dirs[x] |= bit_px
                dirs[q] |= bit_q
                dirs[y] |= bit_qy
                comps.union(root, cx, True)
                done = True
                break


def _merge_multigraph(
    edges: list[tuple[int, int]], required: np.ndarray, width: int, s: int, d: int
) -> list[tuple[int, int]]:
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
    pairs = np.array([*edges, (s, d)])
    adj = csr_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels_np = connected_components(adj, directed=False)
    labels = labels_np.tolist()
    comps = UnionFind(n)

    def bits(i: int) -> int:
        return (
            (_UP if down[i - width] else 0)
            | (_RIGHT if right[i] else 0)
            | (_DOWN if down[i] else 0)
            | (_LEFT if right[i - 1] else 0)
        )

    def delta(i: int, kind: int) -> int:
        cells = (i, i + 1, i + width, i + width + 1)
        before = sum(_TURN[bits(c)] for c in cells)
        _swap_counts(right, down, i, width, kind, +1)
        after = sum(_TURN[bits(c)] for c in cells)
        _swap_counts(right, down, i, width, kind, -1)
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
        _swap_counts(right, down, i, width, kind, +1)
        comps.union(a, b)
        for j in (i - 1, i + 1) if kind == 1 else (i - width, i + width):
            push(j)
    return _count_edges(right, down, width)


def _count_edges(right: list[int], down: list[int], width: int) -> list[tuple[int, int]]:
    """The edge list of a multigraph given as edge counts to the right and below each cell."""
    r_np, d_np = np.asarray(right), np.asarray(down)
    idx = np.arange(r_np.size)
    hor = np.repeat(idx, r_np)
    ver = np.repeat(idx, d_np)
    tails = np.concatenate([hor, ver]).tolist()
    heads = np.concatenate([hor + 1, ver + width]).tolist()
    return list(zip(tails, heads, strict=True))


def _swap_counts(
    right: list[int], down: list[int], i: int, width: int, kind: int, sign: int
) -> None:
    """Swap square i's two horizontal sides for its vertical ones (kind 1) or back (kind 2);
    sign -1 undoes the swap."""
    step = sign if kind == 1 else -sign
    right[i] -= step
    right[i + width] -= step
    down[i] += step
    down[i + 1] += step


# ---------------------------------------------------------------------------------------------
# Stages 3 and 4: even degrees, one component
# ---------------------------------------------------------------------------------------------


def _grid_graph(reach: np.ndarray, width: int) -> csr_matrix:
    n = reach.size
    hor = np.flatnonzero(reach[:-1] & reach[1:])
    ver = np.flatnonzero(reach[:-width] & reach[width:])
    u = np.concatenate([hor, ver])
    v = np.concatenate([hor + 1, ver + width])
    return csr_matrix((np.ones(u.size), (u, v)), shape=(n, n))


def _grid_edge_arrays(reach: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    hor = np.flatnonzero(reach[:-1] & reach[1:])
    ver = np.flatnonzero(reach[:-width] & reach[width:])
    return np.concatenate([hor, ver]), np.concatenate([hor + 1, ver + width])


def _path_to_source(pred: np.ndarray, cell: int) -> list[int]:
    out = [cell]
    while pred[out[-1]] >= 0:
        out.append(int(pred[out[-1]]))
    return out


def _voronoi_links(
    graph: csr_matrix, reach: np.ndarray, width: int, sources: list[int], label: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Grid edges joining the Voronoi regions of different labels, cheapest first.

    Returns (u, v, weight, pred, nearest source); weight is the length of the source-to-source
    path through edge u-v, and `label[source]` names the group a source belongs to.
    """
    dist, pred, nearest = dijkstra(
        graph, directed=False, indices=sources, return_predecessors=True, min_only=True
    )
    u, v = _grid_edge_arrays(reach, width)
    su, sv = nearest[u], nearest[v]
    ok = (su >= 0) & (sv >= 0)
    u, v, su, sv = u[ok], v[ok], su[ok], sv[ok]
    cross = label[su] != label[sv]
    u, v = u[cross], v[cross]
    weight = dist[u] + dist[v] + 1
    order = np.argsort(weight, kind="stable")
    return u[order], v[order], weight[order], pred, nearest


_SLIDE_COST = 1e-3
"""Cost of sliding a path end along an alternating pair of edges (free in moves; the small
cost prefers short slides, which conflict less with other pairs)."""
_SLIDE_TURN_COST = 0.25
"""Cost of a turn a slide adds, in moves."""
_LAYER_COST = 1e-6
_AUGMENT_REACH = 2
"""Cells a max-flow augmenting path may stray from a deficient cell (measured: 1-2 keeps
turns low at nearly the same number of moves; unbounded paths add staircases)."""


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
    offsets = ((-width, _UP), (1, _RIGHT), (width, _DOWN), (-1, _LEFT))
    opposite = {_UP: _DOWN, _DOWN: _UP, _LEFT: _RIGHT, _RIGHT: _LEFT}
    turn = np.asarray(_TURN)
    cells = np.flatnonzero(required)
    tails, heads, turns = [], [], []
    for off1, bit1 in offsets:
        x = cells + off1
        ok = required[x] & ((dirs[cells] & bit1) == 0) & ((bridges[cells] & bit1) == 0)
        y, x = cells[ok], x[ok]
        for off2, bit2 in offsets:
            if bit2 == opposite[bit1]:
                continue
            keep = (dirs[x] & bit2) > 0
            xk = x[keep]
            y2 = xk + off2
            x_after = (dirs[xk] & ~bit2) | opposite[bit1]
            bent = (turn[x_after] > turn[dirs[xk]]).astype(np.int64)
            cut = ((dirs[y2] == (_UP | _DOWN)) | (dirs[y2] == (_LEFT | _RIGHT))).astype(np.int64)
            tails.append(y[keep])
            heads.append(y2)
            turns.append(bent + cut)
    return np.concatenate(tails), np.concatenate(heads), np.concatenate(turns)


def _pair_odd_cells(
    dirs: list[int],
    reach: np.ndarray,
    required: np.ndarray,
    width: int,
    odd: list[int],
    bridges: np.ndarray,
) -> list[tuple[int, int]]:
    """Pair the odd cells: slide path ends together (free), then join them by shortest paths.

    A greedy T-join over a two-layer graph: layer 0 holds the slides of a path end (only cells
    of matching degree <= 1 may start there), layer 1 the plain grid steps, which are added
    moves. Pairs are taken cheapest first; those whose slides would touch cells already changed
    in this round wait for the next round, which searches again on the updated matching.
    Mutates `dirs` (the slides) and returns the added edges.
    """
    n = reach.size
    gu, gv = _grid_edge_arrays(reach, width)
    added: list[tuple[int, int]] = []
    pending = sorted(int(i) for i in odd)
    while len(pending) >= 2:
        arr = np.asarray(dirs)
        st, sh, sturn = _slide_arcs(arr, required, width, bridges)
        cells = np.arange(n)
        tails = np.concatenate([st, cells[reach], gu, gv, gu + n, gv + n, gu, gv])
        heads = np.concatenate([sh, cells[reach] + n, gv + n, gu + n, gv + n, gu + n, gv, gu])
        weights = np.concatenate(
            [
                _SLIDE_COST + _SLIDE_TURN_COST * sturn,
                np.full(int(reach.sum()), _LAYER_COST),
                np.ones(4 * gu.size),
                np.full(2 * gu.size, np.inf),
            ]
        )
        keep = np.isfinite(weights)
        graph = csr_matrix((weights[keep], (tails[keep], heads[keep])), shape=(2 * n, 2 * n))
        starts = [i if _POPCOUNT[dirs[i]] <= 1 else i + n for i in pending]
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
            chain_a = _chain(pred, int(best[a]), n)
            chain_b = _chain(pred, int(best[b]), n)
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


def _chain(pred: np.ndarray, node: int, n: int) -> list[int]:
    """Layered nodes from the search source to `node`."""
    out = [node]
    while pred[out[-1]] >= 0:
        out.append(int(pred[out[-1]]))
    out.reverse()
    return out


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
            bu, bx = _bits(u, x, width)
            cx, cv = _bits(x, v, width)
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
        bit_yx, _ = _bits(y, x, width)
        bit_xy2, _ = _bits(x, y2, width)
        if not dirs[y] & bit_yx and dirs[x] & bit_xy2 and _POPCOUNT[dirs[y]] <= 1:
            return x
    return None


def _plain_path(reach: np.ndarray, width: int, a: int, b: int) -> list[int]:
    graph = _grid_graph(reach, width)
    _, pred = dijkstra(graph, directed=False, indices=a, return_predecessors=True)
    return _path_to_source(pred, b)[::-1]


def _connecting_tree(
    graph: csr_matrix,
    reach: np.ndarray,
    width: int,
    required: np.ndarray,
    edges: list[tuple[int, int]],
    n: int,
) -> list[tuple[int, int]]:
    """Doubled shortest paths that join all components (Kruskal over Voronoi links)."""
    on_walk = required.copy()
    if edges:
        a = np.array(edges)
        on_walk[a[:, 0]] = True
        on_walk[a[:, 1]] = True
        adj = csr_matrix((np.ones(len(a), dtype=np.int8), (a[:, 0], a[:, 1])), shape=(n, n))
    else:
        adj = csr_matrix((n, n), dtype=np.int8)
    _, labels = connected_components(adj, directed=False)
    members = np.flatnonzero(on_walk)
    if np.unique(labels[members]).size <= 1:
        return []
    u, v, _, pred, nearest = _voronoi_links(graph, reach, width, members.tolist(), labels)
    groups = UnionFind(np.unique(labels[members]).tolist())
    out: list[tuple[int, int]] = []
    for a, b in zip(u.tolist(), v.tolist(), strict=True):
        if not groups.union(int(labels[nearest[a]]), int(labels[nearest[b]])):
            continue
        path = _path_to_source(pred, a)[::-1] + _path_to_source(pred, b)
        for e in zip(path, path[1:], strict=False):
            out.extend((e, e))
        if groups.count == 1:
            break
    return out


# ---------------------------------------------------------------------------------------------
# Stage 5: the walk
# ---------------------------------------------------------------------------------------------


_TURN_ROUNDS = 6
"""Sweeps of the turn-lowering square swaps (each after the first revisits only the squares
next to a swap of the one before; measured: rarely more than three change anything)."""
_TURN_SLACK = 1
"""Turns a square swap may add when a neighbouring swap then saves more."""
_TURN_SEARCH = 400
"""Cells a connectivity check of a swap may search (measured: 400 keeps nearly every
improving swap on the reference maps at a fraction of the time of an unbounded search)."""


def _cell_turns(up: int, right: int, down: int, left: int) -> int:
    """Fewest turns of the passes through a cell with these edge counts per side.

    Straight pairs cost nothing; what is left lies on at most one vertical side (v ends) and
    one horizontal side (h ends): min(v, h) turns across, then reversals (two turns each) of
    the rest among themselves, max(v, h) turns in all.
    """
    v, h = abs(up - down), abs(left - right)
    return v if v > h else h


def _swap_deltas(right: np.ndarray, down: np.ndarray, width: int) -> tuple[np.ndarray, ...]:
    """Per square (by its top-left cell): the change in `_cell_turns` over its four corners of
    a kind-1 swap (horizontal sides become vertical) and of a kind-2 swap (the reverse)."""
    w = width
    up = np.zeros_like(down)
    up[w:] = down[:-w]
    left = np.zeros_like(right)
    left[1:] = right[:-1]

    def turns(u: np.ndarray, r: np.ndarray, d: np.ndarray, lf: np.ndarray) -> np.ndarray:
        return np.maximum(np.abs(u - d), np.abs(lf - r))

    m = right.size - w - 1
    corners = (slice(0, m), slice(1, m + 1), slice(w, m + w), slice(w + 1, m + w + 1))
    a, b, c, e = ((up[k], right[k], down[k], left[k]) for k in corners)
    before = turns(*a) + turns(*b) + turns(*c) + turns(*e)
    # Kind 1 drops a-b and c-e, adds a-c and b-e; kind 2 the reverse.
    kind1 = (
        turns(a[0], a[1] - 1, a[2] + 1, a[3])
        + turns(b[0], b[1], b[2] + 1, b[3] - 1)
        + turns(c[0] + 1, c[1] - 1, c[2], c[3])
        + turns(e[0] + 1, e[1], e[2], e[3] - 1)
    )
    kind2 = (
        turns(a[0], a[1] + 1, a[2] - 1, a[3])
        + turns(b[0], b[1], b[2] - 1, b[3] + 1)
        + turns(c[0] - 1, c[1] + 1, c[2], c[3])
        + turns(e[0] - 1, e[1], e[2], e[3] + 1)
    )
    return kind1 - before, kind2 - before


def _lower_turns(
    edges: list[tuple[int, int]], reach: np.ndarray, width: int, s: int, d: int
) -> list[tuple[int, int]]:
    """Swap the parallel sides of unit squares where that lowers turns and keeps one component.

    A swap (drop two opposite sides of a square, add the other two) keeps every degree and the
    number of moves. The turns of the final trail are measured to equal the sum over cells of
    their cheapest pass pairing (the transition-system trail reaches it), so a swap is scored
    on its four corners. A swap that saves nothing alone is tried with one more swap of a
    neighbouring square (this escapes most of the local optima of single swaps); a change is
    kept only if the walk stays one component.
    """
    n = reach.size
    w = width
    e_arr = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    lo = e_arr.min(axis=1)
    is_h = np.abs(e_arr[:, 0] - e_arr[:, 1]) == 1
    right_np = np.bincount(lo[is_h], minlength=n)
    down_np = np.bincount(lo[~is_h], minlength=n)
    d1_np, d2_np = _swap_deltas(right_np, down_np, w)
    m = n - w - 1
    has1 = (right_np[:m] > 0) & (right_np[w : m + w] > 0)
    has2 = (down_np[:m] > 0) & (down_np[1 : m + 1] > 0)
    promising = (has1 & (d1_np <= _TURN_SLACK)) | (has2 & (d2_np <= _TURN_SLACK))
    # Squares at the trail's ends are scored differently (a free end there): always try them.
    for v in {s, d} if s != d else ():
        for i in (v, v - 1, v - w, v - w - 1):
            if 0 <= i < m:
                promising[i] = has1[i] or has2[i]
    todo = np.flatnonzero(promising).tolist()
    if not todo:
        return edges
    right = right_np.tolist()
    down = down_np.tolist()
    ends = {s, d} if s != d else set()

    def cost(v: int) -> int:
        up, r, dn, lf = down[v - w], right[v], down[v], right[v - 1]
        if v in ends:  # the trail starts or ends here: one edge end pairs with nothing
            return min(
                _cell_turns(up - 1, r, dn, lf) if up else 99,
                _cell_turns(up, r - 1, dn, lf) if r else 99,
                _cell_turns(up, r, dn - 1, lf) if dn else 99,
                _cell_turns(up, r, dn, lf - 1) if lf else 99,
            )
        return _cell_turns(up, r, dn, lf)

    def delta(i: int, kind: int) -> int:
        b, c, e = i + 1, i + w, i + w + 1
        if ends and not ends.isdisjoint((i, b, c, e)):
            before = cost(i) + cost(b) + cost(c) + cost(e)
            _swap_counts(right, down, i, w, kind, +1)
            after = cost(i) + cost(b) + cost(c) + cost(e)
            _swap_counts(right, down, i, w, kind, -1)
            return after - before
        # Inlined `_cell_turns` of the four corners before and after (hot loop): per corner
        # the vertical imbalance (up - down) and horizontal one (left - right).
        va, ha = down[i - w] - down[i], right[i - 1] - right[i]
        vb, hb = down[b - w] - down[b], right[i] - right[b]
        vc, hc = down[i] - down[c], right[c - 1] - right[c]
        ve, he = down[b] - down[e], right[c] - right[e]
        before = (
            max(abs(va), abs(ha))
            + max(abs(vb), abs(hb))
            + max(abs(vc), abs(hc))
            + max(abs(ve), abs(he))
        )
        s_ = 1 if kind == 1 else -1  # kind 1: -a-b, -c-e, +a-c, +b-e
        after = (
            max(abs(va - s_), abs(ha + s_))
            + max(abs(vb - s_), abs(hb - s_))
            + max(abs(vc + s_), abs(hc + s_))
            + max(abs(ve + s_), abs(he - s_))
        )
        return after - before

    def kind_of(i: int) -> int:
        if not 0 <= i < m:
            return 0
        if right[i] and right[i + w]:
            return 1
        if down[i] and down[i + 1]:
            return 2
        return 0

    def connected(cells: set[int]) -> bool:
        """Whether the cells are in one component of the current edges.

        Breadth-first searches grow from every cell at once, each labelled by its source and
        merged when they meet: the answer is yes once all have met, no as soon as one merged
        search runs out of cells (a piece cut off), which is usually quick. A search longer
        than `_TURN_SEARCH` cells answers no: such a swap is rarely worth the time.
        """
        label = {c: c for c in cells}
        groups = UnionFind(cells)
        frontier = list(cells)
        while len(label) < _TURN_SEARCH:
            nxt = []
            for v in frontier:
                lv = label[v]
                for u, ok in (
                    (v + 1, right[v]),
                    (v - 1, right[v - 1]),
                    (v + w, down[v]),
                    (v - w, down[v - w]),
                ):
                    if not ok:
                        continue
                    lu = label.get(u)
                    if lu is None:
                        label[u] = lv
                        nxt.append(u)
                        continue
                    if groups.union(lu, lv) and groups.count == 1:
                        return True
            live = {groups.find(label[v]) for v in nxt}
            if len(live) < groups.count:
                return False  # a group has no cell left to grow from
            frontier = nxt
        return False

    around = (-w - 1, -w, -w + 1, -1, 1, w - 1, w, w + 1)
    changed = False
    for _ in range(_TURN_ROUNDS):
        swapped: list[int] = []
        for i in todo:
            kind = kind_of(i)
            if not kind:
                continue
            d1 = delta(i, kind)
            if d1 > _TURN_SLACK:
                continue
            _swap_counts(right, down, i, w, kind, +1)
            if d1 < 0 and connected({i, i + 1, i + w, i + w + 1}):
                swapped.append(i)
                continue
            # Not better alone: try it with one more swap of a neighbouring square.
            for off in around:
                j = i + off
                kj = kind_of(j)
                if not kj or d1 + delta(j, kj) >= 0:
                    continue
                _swap_counts(right, down, j, w, kj, +1)
                if connected({i, i + 1, i + w, i + w + 1, j, j + 1, j + w, j + w + 1}):
                    swapped.extend((i, j))
                    break
                _swap_counts(right, down, j, w, kj, -1)
            else:
                _swap_counts(right, down, i, w, kind, -1)
        if not swapped:
            break
        changed = True
        todo = sorted({i + a + b for i in swapped for a in (0, *around) for b in (0, *around)})
    if not changed:
        return edges
    return _count_edges(right, down, w)


def _pass_cost(off_in: int, off_out: int) -> int:
    """Turns of a pass through a cell between the edge ends at neighbour offsets `off_in` and
    `off_out` (seen from the cell; 0 stands for the virtual edge of an open trail)."""
    if off_in == 0 or off_out == 0 or off_in == -off_out:
        return 0
    return 2 if off_in == off_out else 1


def _euler_trail(edges: list[tuple[int, int]], s: int, d: int) -> list[int]:
    """Euler trail from s to d over the multigraph `edges`, with few turns.

    A trail is fixed by its transition system: at every cell, which edge end pairs with which
    (a pass: in on one edge, out on the other). Any pairing makes a set of closed walks. Each
    cell takes its cheapest pairing in turns, then the closed walks are joined into one,
    cheapest extra turns first (union-find): re-pairing two passes of different walks at a cell
    they share always makes one walk of the two. A virtual edge d-s closes an open trail; it
    costs no turn at either end. End x is end x % 2 of edge x // 2, so x ^ 1 is its far end.
    """
    if not edges:
        return [s]
    ends = [c for e in edges for c in e]
    closed = s == d
    if not closed:
        ends.extend((d, s))
    n_ends = len(ends)
    off = [ends[x ^ 1] - ends[x] for x in range(n_ends)]
    if not closed:
        off[n_ends - 2] = off[n_ends - 1] = 0
    at: dict[int, list[int]] = {}
    for x, v in enumerate(ends):
        at.setdefault(v, []).append(x)
    mate = [0] * n_ends
    for group in at.values():
        if len(group) == 2:
            a, b = group
            mate[a], mate[b] = b, a
        else:
            _pair_ends(group, off, mate)
    # Label the closed walks of this pairing: follow an edge, then the pass at its far cell.
    walk_of = [-1] * n_ends
    n_walks = 0
    for x0 in range(n_ends):
        if walk_of[x0] >= 0:
            continue
        x = x0
        while walk_of[x] < 0:
            walk_of[x] = walk_of[x ^ 1] = n_walks
            x = mate[x ^ 1]
        n_walks += 1
    if n_walks > 1:
        _join_walks([g for g in at.values() if len(g) > 2], off, mate, walk_of, n_walks)
    # Leave s after the virtual edge of an open trail and stop before taking it again; cut a
    # closed walk at the pass of s that turns most (a walk's first and last moves turn nowhere).
    if closed:
        first = max(at[s], key=lambda x: _pass_cost(off[x], off[mate[x]]))
        stop = first
    else:
        first, stop = mate[n_ends - 1], n_ends - 2
    walk = [s]
    x = first
    while True:
        y = x ^ 1
        walk.append(ends[y])
        x = mate[y]
        if x == stop:
            return walk


def _pair_ends(group: list[int], off: list[int], mate: list[int]) -> None:
    """Pair the edge ends at one cell into passes with the fewest turns (exact for four ends,
    cheapest pair first beyond)."""
    if len(group) == 4:
        a, b, c, e = group
        options = ((a, b, c, e), (a, c, b, e), (a, e, b, c))
        p, q, r, t = min(
            options,
            key=lambda o: _pass_cost(off[o[0]], off[o[1]]) + _pass_cost(off[o[2]], off[o[3]]),
        )
        mate[p], mate[q], mate[r], mate[t] = q, p, t, r
        return
    pairs = sorted(
        (_pass_cost(off[x], off[y]), i, j)
        for i, x in enumerate(group)
        for j, y in enumerate(group)
        if i < j
    )
    taken = set()
    for _, i, j in pairs:
        if i not in taken and j not in taken:
            taken.update((i, j))
            mate[group[i]], mate[group[j]] = group[j], group[i]


def _join_walks(
    groups: list[list[int]], off: list[int], mate: list[int], walk_of: list[int], n_walks: int
) -> None:
    """Re-pair passes at shared cells until the closed walks are one, fewest added turns first.

    Passes (a, b) and (c, e) of two different walks at one cell become (a, c) + (b, e) or
    (a, e) + (b, c); either joins the walks. `walk_of` keeps the original walk labels, merged
    in a union-find.
    """
    walks = UnionFind(n_walks)
    heap: list[tuple[int, int, int, int, int, int]] = []

    def push(passes: list[tuple[int, int]]) -> None:
        for i, (a, b) in enumerate(passes):
            for c, e in passes[i + 1 :]:
                if walks.same(walk_of[a], walk_of[c]):
                    continue
                old = _pass_cost(off[a], off[b]) + _pass_cost(off[c], off[e])
                cross = _pass_cost(off[a], off[c]) + _pass_cost(off[b], off[e])
                twist = _pass_cost(off[a], off[e]) + _pass_cost(off[b], off[c])
                if twist < cross:
                    c, e = e, c
                heapq.heappush(heap, (min(cross, twist) - old, a, b, c, e, len(heap)))

    def passes_at(group: list[int]) -> list[tuple[int, int]]:
        return [(x, mate[x]) for x in group if x < mate[x]]

    where: dict[int, list[int]] = {}
    for group in groups:
        for x in group:
            where[x] = group
        push(passes_at(group))
    joins = n_walks - 1
    while heap and joins:
        _, a, b, c, e, _ = heapq.heappop(heap)
        if mate[a] != b or mate[c] != e:
            continue  # a pass changed since this was pushed
        if not walks.union(walk_of[a], walk_of[c]):
            continue
        mate[a], mate[c], mate[b], mate[e] = c, a, e, b
        joins -= 1
        if len(where[a]) > 4:
            push(passes_at(where[a]))


def _drop_redundant_loops(walk: list[int], required: np.ndarray) -> list[int]:
    """Remove short closed sub-walks whose cells are all visited elsewhere (or not required)."""
    count: dict[int, int] = {}
    for c in walk:
        count[c] = count.get(c, 0) + 1
    out: list[int] = []
    for c in walk:
        out.append(c)
        # Look back for a closed sub-walk ending here: out[j] == c for some recent j.
        top = len(out) - 1
        for j in range(top - 2, max(-1, top - _LOOP_WINDOW - 1), -2):
            if out[j] != c:
                continue
            inner = out[j + 1 : top + 1]
            local: dict[int, int] = {}
            for x in inner:
                local[x] = local.get(x, 0) + 1
            if all(count[x] > k or not required[x] for x, k in local.items()):
                for x, k in local.items():
                    count[x] -= k
                del out[j + 1 :]
                break
    return out
