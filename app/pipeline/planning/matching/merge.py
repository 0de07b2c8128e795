"""Free merges of the 2-matching's components: unit-square swaps, then path splices.

The components of a 2-matching are paths and even cycles. Where a unit square holds one matched
edge of each of two components on opposite sides, one of them a cycle, dropping both and adding
the other two sides joins them without a move more; where a path's two ends touch two
consecutive cells of a cycle, dropping that cycle edge and adding the two end edges closes the
path into the cycle. Every merge keeps every degree at most two (swaps keep all degrees).
"""

from __future__ import annotations

import heapq

import numpy as np
from scipy.sparse.csgraph import connected_components

from app.pipeline.planning.matching.grid_graph import (
    DOWN,
    LEFT,
    POPCOUNT,
    RIGHT,
    TURN,
    UP,
    edge_graph,
    matched_edges,
    steps,
)
from app.pipeline.planning.matching.union_find import UnionFind


class _Components:
    """The matching's components as they merge, and which of them are cycles."""

    def __init__(self, dirs: list[int], required: np.ndarray, width: int) -> None:
        adj = edge_graph(matched_edges(dirs, width), len(dirs))
        n_comps, labels = connected_components(adj, directed=False)
        deg = np.array([POPCOUNT[m] for m in dirs])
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


def _swapped(dirs: list[int], i: int, width: int, kind: int) -> tuple[int, int, int, int]:
    """Direction bits of square i's corners (top left, top right, bottom left, bottom right)
    after swapping its two horizontal sides for the vertical ones (kind 1) or back (kind 2)."""
    a, b, c, e = i, i + 1, i + width, i + width + 1
    if kind == 1:  # edges a-b, c-e become a-c, b-e
        return (
            (dirs[a] & ~RIGHT) | DOWN,
            (dirs[b] & ~LEFT) | DOWN,
            (dirs[c] & ~RIGHT) | UP,
            (dirs[e] & ~LEFT) | UP,
        )
    # edges a-c, b-e become a-b, c-e
    return (
        (dirs[a] & ~DOWN) | RIGHT,
        (dirs[b] & ~DOWN) | LEFT,
        (dirs[c] & ~UP) | RIGHT,
        (dirs[e] & ~UP) | LEFT,
    )


def _square_delta(dirs: list[int], i: int, width: int, kind: int) -> int:
    """Change in turn count if the two parallel matched edges of square i are swapped."""
    old = TURN[dirs[i]] + TURN[dirs[i + 1]] + TURN[dirs[i + width]] + TURN[dirs[i + width + 1]]
    return sum(TURN[m] for m in _swapped(dirs, i, width, kind)) - old


def _swap_square(dirs: list[int], i: int, width: int, kind: int) -> None:
    dirs[i], dirs[i + 1], dirs[i + width], dirs[i + width + 1] = _swapped(dirs, i, width, kind)


def _square_kind(dirs: list[int], i: int, width: int) -> int:
    """1 if square i holds two matched horizontal sides, 2 for two vertical sides, else 0."""
    if dirs[i] & RIGHT and dirs[i + width] & RIGHT:
        return 1
    if dirs[i] & DOWN and dirs[i + 1] & DOWN:
        return 2
    return 0


def merge_components(dirs: list[int], required: np.ndarray, width: int) -> None:
    """Zero-cost merges in place: square swaps (fewest added turns first), then path splices.

    A swap is only taken between two components of which at least one is a cycle: between two
    paths it would only re-cut them into two other paths.
    """
    comps = _Components(dirs, required, width)
    arr = np.asarray(dirs)
    sq = required[: -width - 1] & required[1:-width] & required[width:-1] & required[width + 1 :]
    hh = sq & ((arr[: -width - 1] & RIGHT) > 0) & ((arr[width:-1] & RIGHT) > 0)
    vv = sq & ((arr[: -width - 1] & DOWN) > 0) & ((arr[1:-width] & DOWN) > 0)
    heap: list[tuple[int, int, int]] = []
    for kind, mask in ((1, hh), (2, vv)):
        for i in np.flatnonzero(mask).tolist():
            a, b = comps.of_cell(i), comps.of_cell(i + width if kind == 1 else i + 1)
            if a != b and (comps.cycle[a] or comps.cycle[b]):
                heapq.heappush(heap, (_square_delta(dirs, i, width, kind), i, kind))
    while heap:
        delta, i, kind = heapq.heappop(heap)
        if _square_kind(dirs, i, width) != kind:
            continue
        other = i + width if kind == 1 else i + 1
        a, b = comps.of_cell(i), comps.of_cell(other)
        if a == b or not (comps.cycle[a] or comps.cycle[b]):
            continue
        now = _square_delta(dirs, i, width, kind)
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
                heapq.heappush(heap, (_square_delta(dirs, j, width, k), j, k))
    _splice_paths(dirs, required, width, comps)


def _splice_paths(dirs: list[int], required: np.ndarray, width: int, comps: _Components) -> None:
    """Close a path into a cycle where its ends p, q touch consecutive cycle cells x, y."""
    ends: dict[int, list[int]] = {}
    for i in np.flatnonzero(required).tolist():
        if POPCOUNT[dirs[i]] == 1:
            ends.setdefault(comps.of_cell(i), []).append(i)
    for root, pair in ends.items():
        if len(pair) != 2 or comps.find(root) != root or comps.cycle[root]:
            continue
        _splice_path(dirs, required, width, comps, root, *pair)


def _splice_path(
    dirs: list[int], required: np.ndarray, width: int, comps: _Components, root: int, p: int, q: int
) -> None:
    """Splice the path `root` with ends p, q into the first cycle that fits, if any."""
    sides = steps(width)
    for dp, bit_p, bit_px in sides:
        x = p + dp
        if not required[x] or POPCOUNT[dirs[x]] != 2:
            continue
        cx = comps.of_cell(x)
        if cx == root or not comps.cycle[cx]:
            continue
        for dx, bit_x, bit_xy in sides:
            if not dirs[x] & bit_x:
                continue
            y = x + dx
            dq = y - q
            match = next((st for st in sides if st[0] == dq), None)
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
            return
