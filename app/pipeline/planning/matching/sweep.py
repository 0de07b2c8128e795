"""Sweep axes: whether each cell is swept along its row or its column.

The 2-matching starts from straight runs along these axes, so that a narrow corridor is swept
along its length and a wide room across its short side, as a boustrophedon would; the choice
is the fewest maximal row and column runs that together hold every cell.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching


def sweep_axes(required: np.ndarray, width: int) -> np.ndarray:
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
