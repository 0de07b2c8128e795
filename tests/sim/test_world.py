"""World building: merged wall boxes and every bundled map compiling and stepping cleanly."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from app.maps import GridMap, bundled_map_names, load_map
from app.sim.simulator import Simulator
from app.sim.world import greedy_rectangles, near, wall_boxes


@settings(max_examples=60, deadline=None)
@given(arrays(bool, st.tuples(st.integers(1, 12), st.integers(1, 12))))
def test_greedy_rectangles_cover_the_mask_exactly_once(mask: np.ndarray) -> None:
    cover = np.zeros(mask.shape, dtype=int)
    for r0, c0, r1, c1 in greedy_rectangles(mask):
        assert r0 < r1 and c0 < c1
        cover[r0:r1, c0:c1] += 1
    assert np.array_equal(cover, mask.astype(int))


@settings(max_examples=40, deadline=None)
@given(arrays(bool, st.tuples(st.integers(1, 9), st.integers(1, 9))), st.integers(0, 3))
def test_near_is_a_square_dilation(mask: np.ndarray, reach: int) -> None:
    expected = np.zeros_like(mask)
    for r, c in np.argwhere(mask):
        expected[max(0, r - reach) : r + reach + 1, max(0, c - reach) : c + reach + 1] = True
    assert np.array_equal(near(mask, reach), expected)


def test_wall_boxes_merge_and_sit_on_the_obstacle_pixels() -> None:
    grid = GridMap.from_text("#######\n#.....#\n#..D..#\n#.....#\n#######")
    boxes = wall_boxes(grid)
    # A closed ring of 20 obstacle cells (plus the outer padding ring) in a handful of boxes.
    assert len(boxes) <= 8
    area = sum(4 * b.half_x * b.half_y for b in boxes)
    cell_area = grid.cell_size**2
    # The obstacle ring plus the one-pixel frame around the image (all within reach).
    assert area == pytest.approx((20 + 2 * (7 + 5) + 4) * cell_area)
    for box in boxes:
        cell = grid.world_to_cell(box.x, box.y)
        assert not grid.in_bounds(cell) or not grid.free[cell]


def test_far_wall_pixels_are_dropped() -> None:
    free = np.zeros((40, 40), dtype=bool)
    free[18:22, 18:22] = True
    grid = GridMap.from_array(free, dock=(19, 19), cell_size=0.1)
    boxes = wall_boxes(grid, keep_within=0.5)
    for box in boxes:
        # Every kept box lies within ~0.6 m of the free square's edge.
        assert abs(box.x - 2.0) - box.half_x < 0.2 + 0.6
        assert abs(box.y - 2.0) - box.half_y < 0.2 + 0.6


@pytest.mark.parametrize("name", bundled_map_names())
def test_bundled_map_compiles_and_steps_without_warnings(name: str) -> None:
    grid = load_map(name)
    sim = Simulator(grid, seed=0)
    sim.set_body_velocity(0.3, 0.4)
    sim.step(1000)  # 2 s
    assert sim.warnings() == {}
    assert sim.tilt() < 0.1
    assert len(sim.walls) < 200
