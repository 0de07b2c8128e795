"""Union-find (disjoint sets) for the matching planner's stages.

Several stages merge pieces cheapest first and need to know, at each candidate, whether two
pieces are already one: matching components, components of the even multigraph, Voronoi groups
of the connecting tree, searches meeting in the turn pass's connectivity check, closed walks of
the Euler trail. The elements are ints: 0..size-1 (list storage), or a given few of them (dict
storage, for a handful of cells out of a large grid).
"""

from __future__ import annotations

from collections.abc import Iterable


class UnionFind:
    """Disjoint sets over ints with path compression.

    `union(a, b)` always hangs a's root under b's root (no union by rank), so the root of a
    merged set is predictable: callers keep per-set data at `find(b)` after a union.
    """

    def __init__(self, elements: int | Iterable[int]) -> None:
        """Singleton sets of 0..elements-1 for an int, else of each given element."""
        self._parent: list[int] | dict[int, int]
        if isinstance(elements, int):
            self._parent = list(range(elements))
        else:
            self._parent = {x: x for x in elements}
        self.count = len(self._parent)
        """Number of disjoint sets."""

    def find(self, x: int) -> int:
        """The root of x's set; every element on the way is re-hung directly under it."""
        parent = self._parent
        root = x
        while parent[root] != root:
            root = parent[root]
        while parent[x] != root:
            parent[x], x = root, parent[x]
        return root

    def union(self, a: int, b: int) -> bool:
        """Merge the sets of a and b under b's root; False if they were one set already."""
        ra, rb = self.find(a), self.find(b)
        if ra == rb:
            return False
        self._parent[ra] = rb
        self.count -= 1
        return True

    def same(self, a: int, b: int) -> bool:
        """Whether a and b are in one set."""
        return self.find(a) == self.find(b)
