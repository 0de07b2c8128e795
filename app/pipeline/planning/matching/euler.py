"""The walk: an Euler trail of the multigraph with few turns, then redundant loops dropped.

The multigraph is connected and every degree is even except at the start and the dock (when
they differ), so a trail from one to the other uses every edge exactly once. Which trail is
chosen decides the turns: it is built from each cell's cheapest pairing of edge ends, joining
the closed walks that pairing makes. Short closed sub-walks that clean nothing new are then cut.
"""

from __future__ import annotations

import heapq

import numpy as np

from app.pipeline.planning.matching.grid_graph import Edge
from app.pipeline.planning.matching.union_find import UnionFind

_LOOP_WINDOW = 12
"""Longest closed sub-walk (moves) the clean-up step checks for removal."""


def _pass_cost(off_in: int, off_out: int) -> int:
    """Turns of a pass through a cell between the edge ends at neighbour offsets `off_in` and
    `off_out` (seen from the cell; 0 stands for the virtual edge of an open trail)."""
    if off_in == 0 or off_out == 0 or off_in == -off_out:
        return 0
    return 2 if off_in == off_out else 1


def euler_trail(edges: list[Edge], s: int, d: int) -> list[int]:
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
    while heap and walks.count > 1:
        _, a, b, c, e, _ = heapq.heappop(heap)
        if mate[a] != b or mate[c] != e:
            continue  # a pass changed since this was pushed
        if not walks.union(walk_of[a], walk_of[c]):
            continue
        mate[a], mate[c], mate[b], mate[e] = c, a, e, b
        if len(where[a]) > 4:
            push(passes_at(where[a]))


def drop_redundant_loops(walk: list[int], required: np.ndarray) -> list[int]:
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
