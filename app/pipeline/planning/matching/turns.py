"""Lowering turns without adding moves: swapping the parallel sides of unit squares.

Swapping a square's two horizontal sides in the multigraph for its two vertical ones (or back)
keeps every degree and the number of moves, and only changes the passes through its four
corners. The pass takes the swaps that lower the corners' cheapest-pairing turns (alone, or
together with one swap of a neighbouring square when one alone saves nothing) as long as the
multigraph stays in one piece.
"""

from __future__ import annotations

import numpy as np

from app.pipeline.planning.matching.grid_graph import Edge, count_edges, swap_counts
from app.pipeline.planning.matching.union_find import UnionFind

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


def lower_turns(edges: list[Edge], reach: np.ndarray, width: int, s: int, d: int) -> list[Edge]:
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
            swap_counts(right, down, i, w, kind, +1)
            after = cost(i) + cost(b) + cost(c) + cost(e)
            swap_counts(right, down, i, w, kind, -1)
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
            swap_counts(right, down, i, w, kind, +1)
            if d1 < 0 and _one_piece({i, i + 1, i + w, i + w + 1}, right, down, w):
                swapped.append(i)
                continue
            # Not better alone: try it with one more swap of a neighbouring square.
            for off in around:
                j = i + off
                kj = kind_of(j)
                if not kj or d1 + delta(j, kj) >= 0:
                    continue
                swap_counts(right, down, j, w, kj, +1)
                cells = {i, i + 1, i + w, i + w + 1, j, j + 1, j + w, j + w + 1}
                if _one_piece(cells, right, down, w):
                    swapped.extend((i, j))
                    break
                swap_counts(right, down, j, w, kj, -1)
            else:
                swap_counts(right, down, i, w, kind, -1)
        if not swapped:
            break
        changed = True
        todo = sorted({i + a + b for i in swapped for a in (0, *around) for b in (0, *around)})
    if not changed:
        return edges
    return count_edges(right, down, w)


def _one_piece(cells: set[int], right: list[int], down: list[int], width: int) -> bool:
    """Whether the cells are in one component of the multigraph of edge counts right, down.

    Breadth-first searches grow from every cell at once, each labelled by its source and
    merged when they meet: the answer is yes once all have met, no as soon as one merged
    search runs out of cells (a piece cut off), which is usually quick. A search longer
    than `_TURN_SEARCH` cells answers no: such a swap is rarely worth the time.
    """
    w = width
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
