"""Bridges of the grid graph: the edges the 2-matching must leave out.

A bridge is an edge whose removal disconnects the cells to clean. Any closed walk crosses it an
even number of times, so a matched path must not run through it (its two odd ends would lie in
different rooms); the connecting tree walks bridges there and back instead.
"""

from __future__ import annotations

import numpy as np

from app.pipeline.planning.matching.grid_graph import edge_bits


def bridge_bits(required: np.ndarray, width: int) -> np.ndarray:
    """Direction bits of the bridges of the required cells' grid graph (Tarjan, iterative).

    A depth-first search with an explicit stack (the grid can be far deeper than Python's
    recursion limit); edge v-w below parent p is a bridge when nothing under w reaches back
    above w's discovery time.
    """
    n = required.size
    req = required.tolist()
    disc = [0] * n
    low = [0] * n
    bits = [0] * n
    offsets = (-width, 1, width, -1)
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
                w = v + offsets[k]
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
                    bit_p, bit_v = edge_bits(parent, v, width)
                    bits[parent] |= bit_p
                    bits[v] |= bit_v
    return np.asarray(bits, dtype=np.int64)
