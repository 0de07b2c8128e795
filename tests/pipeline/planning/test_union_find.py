"""UnionFind (app/pipeline/planning/matching/union_find.py): sets, roots, counts, compression."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.pipeline.planning.matching.union_find import UnionFind


def test_starts_as_singletons_over_a_range() -> None:
    sets = UnionFind(5)
    assert sets.count == 5
    assert [sets.find(x) for x in range(5)] == [0, 1, 2, 3, 4]
    assert not sets.same(0, 1)


def test_union_reports_whether_it_merged_and_counts_sets() -> None:
    sets = UnionFind(4)
    assert sets.union(0, 1) is True
    assert sets.count == 3
    assert sets.union(1, 0) is False
    assert sets.count == 3
    assert sets.union(2, 3) is True
    assert sets.union(0, 3) is True
    assert sets.count == 1
    assert sets.same(1, 2)


def test_union_keeps_the_second_sets_root() -> None:
    # Stages store per-set data at find(b) after union(a, b): that must be the old root of b.
    sets = UnionFind(6)
    sets.union(0, 1)  # root 1
    sets.union(2, 3)  # root 3
    sets.union(0, 2)  # 1 hangs under 3
    assert sets.find(0) == sets.find(1) == sets.find(2) == 3
    sets.union(4, 5)
    sets.union(5, 0)  # 5's root (5) hangs under 0's root (3)
    assert sets.find(4) == 3


def test_given_elements_only() -> None:
    sets = UnionFind([1000, 5, 42])
    assert sets.count == 3
    assert sets.find(1000) == 1000
    assert sets.union(5, 1000)
    assert sets.find(5) == 1000
    with pytest.raises(KeyError):
        sets.find(6)


def test_find_hangs_the_path_directly_under_the_root() -> None:
    sets = UnionFind(5)
    for x in range(4):  # a chain 0 -> 1 -> 2 -> 3 -> 4 (each root hangs under the next)
        sets.union(x, x + 1)
    assert sets._parent[0] == 1
    assert sets.find(0) == 4
    assert [sets._parent[x] for x in range(5)] == [4, 4, 4, 4, 4]


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    size=st.integers(1, 12),
    pairs=st.lists(st.tuples(st.integers(0, 11), st.integers(0, 11)), max_size=30),
    sparse=st.booleans(),
)
def test_agrees_with_a_plain_partition(size: int, pairs: list, sparse: bool) -> None:
    elements = [3 * x + 7 for x in range(size)]
    sets = UnionFind(elements) if sparse else UnionFind(size)
    name = elements if sparse else list(range(size))
    blocks = [{x} for x in range(size)]  # the model: a list of disjoint index sets

    def block_of(x: int) -> set[int]:
        return next(b for b in blocks if x in b)

    for a, b in pairs:
        a, b = a % size, b % size
        ba, bb = block_of(a), block_of(b)
        merged = ba is not bb
        if merged:
            blocks.remove(ba)
            bb |= ba
        assert sets.union(name[a], name[b]) is merged
        assert sets.count == len(blocks)
    for x in range(size):
        for y in range(size):
            assert sets.same(name[x], name[y]) == (y in block_of(x))
