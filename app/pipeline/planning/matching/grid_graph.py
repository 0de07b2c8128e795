"""Grid helpers shared by the matching planner's stages: direction bits, edge lists, graphs.

Every stage works on flat cell indices into a grid padded with a False border one cell wide, so
that a neighbour index never wraps across a row or leaves the array; `width` is the padded row
length. A 2-matching is stored as four direction bits per cell (the sides that carry a matched
edge); a multigraph as edge counts per cell to the right and below, or as a list of edges.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix

UP, RIGHT, DOWN, LEFT = 1, 2, 4, 8
"""Direction bits of a cell's matched edges."""

TURN = [1 if m in (3, 6, 9, 12) else 0 for m in range(16)]
"""1 for a cell whose two matched edges are perpendicular (the walk turns there)."""

POPCOUNT = [bin(m).count("1") for m in range(16)]
"""Number of matched edges of a cell, by its direction bits."""

Edge = tuple[int, int]


def steps(width: int) -> tuple[tuple[int, int, int], ...]:
    """(index offset, bit seen from the cell, bit seen from the neighbour) for the four sides,
    in the order up, right, down, left."""
    return ((-width, UP, DOWN), (1, RIGHT, LEFT), (width, DOWN, UP), (-1, LEFT, RIGHT))


def edge_bits(a: int, b: int, width: int) -> tuple[int, int]:
    """Direction bits (seen from a, seen from b) of the grid edge a-b."""
    step = b - a
    if step == 1:
        return RIGHT, LEFT
    if step == -1:
        return LEFT, RIGHT
    if step == width:
        return DOWN, UP
    return UP, DOWN


def matched_edges(dirs: list[int], width: int) -> list[Edge]:
    """The edges of a 2-matching given as direction bits: horizontal ones, then vertical."""
    arr = np.asarray(dirs)
    hor = np.flatnonzero(arr & RIGHT)
    ver = np.flatnonzero(arr & DOWN)
    tails = np.concatenate([hor, ver]).tolist()
    heads = np.concatenate([hor + 1, ver + width]).tolist()
    return list(zip(tails, heads, strict=True))


def count_edges(right: list[int], down: list[int], width: int) -> list[Edge]:
    """The edge list of a multigraph given as edge counts to the right and below each cell."""
    r_np, d_np = np.asarray(right), np.asarray(down)
    idx = np.arange(r_np.size)
    hor = np.repeat(idx, r_np)
    ver = np.repeat(idx, d_np)
    tails = np.concatenate([hor, ver]).tolist()
    heads = np.concatenate([hor + 1, ver + width]).tolist()
    return list(zip(tails, heads, strict=True))


def swap_counts(
    right: list[int], down: list[int], i: int, width: int, kind: int, sign: int
) -> None:
    """Swap square i's two horizontal sides for its vertical ones (kind 1) or back (kind 2);
    sign -1 undoes the swap."""
    step = sign if kind == 1 else -sign
    right[i] -= step
    right[i + width] -= step
    down[i] += step
    down[i + 1] += step


def grid_edge_arrays(reach: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(tails, heads) of every grid edge between two `reach` cells: horizontal, then vertical."""
    hor = np.flatnonzero(reach[:-1] & reach[1:])
    ver = np.flatnonzero(reach[:-width] & reach[width:])
    return np.concatenate([hor, ver]), np.concatenate([hor + 1, ver + width])


def grid_graph(reach: np.ndarray, width: int) -> csr_matrix:
    """The grid graph of the `reach` cells, unit weights, one arc per edge (search it as
    undirected)."""
    n = reach.size
    u, v = grid_edge_arrays(reach, width)
    return csr_matrix((np.ones(u.size), (u, v)), shape=(n, n))


def edge_graph(edges: list[Edge], n: int) -> csr_matrix:
    """Adjacency of n cells joined by `edges`, for finding the components of a multigraph."""
    if not edges:
        return csr_matrix((n, n), dtype=np.int8)
    a = np.array(edges)
    return csr_matrix((np.ones(len(a), dtype=np.int8), (a[:, 0], a[:, 1])), shape=(n, n))


def path_to_source(pred: np.ndarray, cell: int) -> list[int]:
    """Nodes from `cell` back to its search source, following a predecessor array."""
    out = [cell]
    while pred[out[-1]] >= 0:
        out.append(int(pred[out[-1]]))
    return out
