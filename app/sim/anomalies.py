"""Anomaly specs, their validation against the map, and the MuJoCo objects that realise them.

Three anomalies from the dissertation, each a small frozen spec the caller hands to
`Simulator.add_anomaly`:

- `DoorThreshold`: a raised ridge lying across a doorway opening, jamb to jamb. The default
  profile (triangular ridge, 2.2 cm high, 6 cm base) is the calibration of DESIGN.md section 4:
  the robot crosses it at 60-90 degrees and strands on it at 45 degrees and below.
- `Cable`: a flexible cable (`flexcomp dim="1"`) lying along a path of contiguous free cells.
- `Flip`: a roll torque (through `xfrc_applied`) that tips the robot upside down.

Validation raises `ValueError` naming the problem before anything is built, so a rejected spec
leaves the simulation unchanged. The geometry helpers are pure functions of the `GridMap`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from app.maps import Cell, Doorway, GridMap, find_doorways

ThresholdProfile = Literal["ridge", "box"]


@dataclass(frozen=True)
class DoorThreshold:
    """A raised strip across the doorway that holds `cell`.

    `profile` "ridge" is a triangular prism (flanks of atan(2 h / base), 36 degrees by default),
    which the bevelled chassis rides over at a steep approach; "box" is a sharp-edged bar, which
    blocks the wheels even head-on.
    """

    cell: Cell
    height_m: float = 0.022
    base_m: float = 0.06
    profile: ThresholdProfile = "ridge"


@dataclass(frozen=True)
class Cable:
    """A loose cable lying through the centres of `cells` (contiguous 4-neighbours, 2-10 cells).

    20 mm thick by default like the dissertation's Gazebo cable: thinner cables slide under the
    1 cm belly clearance, so the robot's bevel cannot push them (DESIGN.md section 4).
    """

    cells: tuple[Cell, ...]
    diameter_m: float = 0.02
    mass_kg: float = 0.1
    friction: float = 0.6

    def __post_init__(self) -> None:
        object.__setattr__(self, "cells", tuple((int(r), int(c)) for r, c in self.cells))


@dataclass(frozen=True)
class Flip:
    """A roll torque about the robot's heading, applied for `duration_s` from the moment it is
    added; `direction` +1 rolls to the right (clockwise seen from behind), -1 to the left.

    12 N m for 0.1 s lands the calibrated robot on its back (tilt pi) from rest; 0.25 s (the
    figure in DESIGN.md) spins it a full turn and back onto its wheels.
    """

    torque_nm: float = 12.0
    duration_s: float = 0.1
    direction: int = 1


AnomalySpec = DoorThreshold | Cable | Flip


@dataclass(frozen=True)
class StripPlacement:
    """Where a threshold lies: centre (x, y), yaw of its long axis, length (metres)."""

    x: float
    y: float
    yaw: float
    length: float

    def endpoints(self) -> tuple[tuple[float, float], tuple[float, float]]:
        dx, dy = math.cos(self.yaw) * self.length / 2, math.sin(self.yaw) * self.length / 2
        return (self.x - dx, self.y - dy), (self.x + dx, self.y + dy)


@dataclass(frozen=True)
class ActiveAnomaly:
    """An anomaly present in the simulation, as listed by `Simulator.anomalies()`.

    `vertices` is the cable's current vertex positions (N, 3) so a viewer can draw its live
    shape; `strip` is a threshold's placement; both are None for the other kinds.
    """

    id: int
    spec: AnomalySpec
    added_at: float
    strip: StripPlacement | None = None
    vertices: np.ndarray | None = field(default=None, compare=False)

    @property
    def kind(self) -> str:
        return {DoorThreshold: "threshold", Cable: "cable", Flip: "flip"}[type(self.spec)]


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------


def check_floor_cell(grid: GridMap, cell: Cell, what: str) -> None:
    """Raise ValueError unless `cell` is a free, non-dock cell of the map."""
    if not grid.in_bounds(cell):
        raise ValueError(f"{what}: cell {cell} is outside the map ({grid.rows}x{grid.cols} cells)")
    if not grid.free[cell]:
        raise ValueError(f"{what}: cell {cell} is inside a wall")
    if tuple(cell) == tuple(grid.dock):
        raise ValueError(f"{what}: cell {cell} is the dock")


def validate_threshold(grid: GridMap, spec: DoorThreshold) -> Doorway:
    """Check a threshold spec; returns the doorway it lies in."""
    what = "door threshold"
    if not (0.0 < spec.height_m <= 0.1):
        raise ValueError(f"{what}: height_m must be in (0, 0.1] m, got {spec.height_m}")
    if not (0.0 < spec.base_m <= 0.3):
        raise ValueError(f"{what}: base_m must be in (0, 0.3] m, got {spec.base_m}")
    if spec.profile not in ("ridge", "box"):
        raise ValueError(f"{what}: profile must be 'ridge' or 'box', got {spec.profile!r}")
    cell = (int(spec.cell[0]), int(spec.cell[1]))
    check_floor_cell(grid, cell, what)
    for door in find_doorways(grid):
        if cell in door.cells:
            if grid.dock in door.cells:
                raise ValueError(f"{what}: the doorway of cell {cell} holds the dock")
            return door
    raise ValueError(f"{what}: cell {cell} is not in a doorway")


def validate_cable(grid: GridMap, spec: Cable) -> None:
    what = "cable"
    cells = spec.cells
    if not 2 <= len(cells) <= 10:
        raise ValueError(f"{what}: needs 2-10 cells, got {len(cells)}")
    if len(set(cells)) != len(cells):
        raise ValueError(f"{what}: cells repeat: {list(cells)}")
    for cell in cells:
        check_floor_cell(grid, cell, what)
    for a, b in zip(cells, cells[1:], strict=False):
        if abs(a[0] - b[0]) + abs(a[1] - b[1]) != 1:
            raise ValueError(f"{what}: cells {a} and {b} are not 4-neighbours (not contiguous)")
    if not (0.004 <= spec.diameter_m <= 0.05):
        raise ValueError(f"{what}: diameter_m must be in [0.004, 0.05] m, got {spec.diameter_m}")
    if not spec.mass_kg > 0:
        raise ValueError(f"{what}: mass_kg must be > 0, got {spec.mass_kg}")
    if not spec.friction > 0:
        raise ValueError(f"{what}: friction must be > 0, got {spec.friction}")


def validate_flip(spec: Flip) -> None:
    if not spec.torque_nm > 0:
        raise ValueError(f"flip: torque_nm must be > 0, got {spec.torque_nm}")
    if not spec.duration_s > 0:
        raise ValueError(f"flip: duration_s must be > 0, got {spec.duration_s}")
    if spec.direction not in (1, -1):
        raise ValueError(f"flip: direction must be +1 or -1, got {spec.direction}")


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------


def _opening_line(
    pixel_free: np.ndarray, rows: range, centre_col: int
) -> tuple[int, int, int, int] | None:
    """Find the wall line through an opening in a (rows, cols) pixel array.

    For each pixel row in `rows`, the free run through `centre_col` is bounded by the jambs;
    the wall is where that run is narrowest. Returns (row_lo, row_hi, col_lo, col_hi): the
    narrowest rows (ends exclusive) and the free columns between the jambs (ends exclusive).
    """
    best: list[tuple[int, int, int]] = []
    best_width = None
    for r in rows:
        line = pixel_free[r]
        if not line[centre_col]:
            continue
        left = np.flatnonzero(~line[:centre_col])
        right = np.flatnonzero(~line[centre_col:])
        if left.size == 0 or right.size == 0:
            continue
        c_lo, c_hi = int(left[-1]) + 1, centre_col + int(right[0])
        width = c_hi - c_lo
        if best_width is None or width < best_width:
            best_width, best = width, [(r, c_lo, c_hi)]
        elif width == best_width:
            best.append((r, c_lo, c_hi))
    if not best:
        return None
    # The narrowest rows of the middle block; a wall is one contiguous band of them.
    mid = best[len(best) // 2]
    block = [b for b in best if b[1:] == mid[1:]]
    return block[0][0], block[-1][0] + 1, mid[1], mid[2]


def threshold_strip(grid: GridMap, door: Doorway, *, into_jamb: float = 0.01) -> StripPlacement:
    """The strip of a threshold: across the doorway's passage axis, jamb to jamb, in the middle
    of the wall's thickness (found in the pixel layer), reaching `into_jamb` into each jamb."""
    n, res = grid.tile_px, grid.resolution
    height_px = grid.pixel_free.shape[0]
    rows = [r for r, _ in door.cells]
    cols = [c for _, c in door.cells]
    if door.passage == "vertical":
        # Travel up/down: the wall runs left-right, the strip lies along x.
        pixel = np.asarray(grid.pixel_free, dtype=bool)
        scan = range(min(rows) * n, (max(rows) + 1) * n)
        centre = (min(cols) * n + (max(cols) + 1) * n) // 2
    else:
        pixel = np.asarray(grid.pixel_free, dtype=bool).T
        scan = range(min(cols) * n, (max(cols) + 1) * n)
        centre = (min(rows) * n + (max(rows) + 1) * n) // 2
    line = _opening_line(pixel, scan, centre)
    if line is None:
        raise ValueError(f"door threshold: no jambs found around doorway {door.cells}")
    band_lo, band_hi, c_lo, c_hi = line
    length = (c_hi - c_lo) * res + 2 * into_jamb
    along_mid = (c_lo + c_hi) / 2 * res
    across_mid = (band_lo + band_hi) / 2 * res
    ox, oy = grid.origin
    if door.passage == "vertical":
        # Pixel (row, col) -> x = ox + col * res, y = oy + (H - row) * res.
        return StripPlacement(
            x=ox + along_mid, y=oy + height_px * res - across_mid, yaw=0.0, length=length
        )
    # Transposed: the "rows" are image columns and the "cols" image rows.
    return StripPlacement(
        x=ox + across_mid, y=oy + height_px * res - along_mid, yaw=math.pi / 2, length=length
    )


def ridge_vertices(length: float, base: float, height: float) -> np.ndarray:
    """Triangular prism along local x: base on the floor (z = 0), apex line at `height`."""
    half_l, half_b = length / 2, base / 2
    verts = []
    for x in (-half_l, half_l):
        verts += [[x, -half_b, 0.0], [x, half_b, 0.0], [x, 0.0, height]]
    return np.asarray(verts)


def cable_polyline(grid: GridMap, cells: tuple[Cell, ...], *, end_reach: float = 0.4) -> np.ndarray:
    """(K, 2) world points through the cell centres, each end pushed `end_reach` cells further
    along its last segment so the cable covers its end cells."""
    points = np.asarray([grid.cell_to_world(cell) for cell in cells], dtype=float)
    reach = end_reach * grid.cell_size
    for end, inner in ((0, 1), (-1, -2)):
        direction = points[end] - points[inner]
        points[end] = points[end] + direction / np.linalg.norm(direction) * reach
    return points


def resample_polyline(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points along a polyline at about `spacing`, keeping every corner."""
    out = [points[0]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        seg = float(np.linalg.norm(b - a))
        count = max(1, math.ceil(seg / spacing - 1e-9))
        for k in range(1, count + 1):
            out.append(a + (b - a) * k / count)
    return np.asarray(out)


def distance_to_polyline(point: tuple[float, float], points: np.ndarray) -> float:
    """Shortest distance from a 2-D point to a polyline."""
    p = np.asarray(point, dtype=float)
    best = math.inf
    for a, b in zip(points[:-1], points[1:], strict=True):
        ab = b - a
        t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(p - (a + t * ab))))
    return best


def cable_xml(vertices: np.ndarray, spec: Cable, *, name: str = "cable") -> str:
    """MJCF of a cable (`flexcomp type="direct" dim="1"`) through world vertices (N, 3).

    young = 0 (no bending stiffness) keeps implicitfast usable; edge equality constraints keep
    the stretch to a few percent. contype 5 = solid bit 1 + the cable bit the brush senses.
    """
    point = " ".join(f"{v:.5f}" for v in vertices.ravel())
    element = " ".join(f"{i} {i + 1}" for i in range(len(vertices) - 1))
    return f"""<mujoco>
  <worldbody>
    <flexcomp name="{name}" type="direct" dim="1" radius="{spec.diameter_m / 2:.5f}"
              mass="{spec.mass_kg}" point="{point}" element="{element}" rgba="0.15 0.2 0.75 1">
      <contact condim="3" friction="{spec.friction} 0.005 0.0001" contype="5" conaffinity="1"
               selfcollide="none"/>
      <edge equality="true" solref="0.004 1"/>
    </flexcomp>
  </worldbody>
</mujoco>"""
