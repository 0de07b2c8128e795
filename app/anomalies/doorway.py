"""Door threshold: a raised ridge lying across a doorway opening, jamb to jamb.

The default profile (triangular ridge, 2.2 cm high, 6 cm base) is the calibration of the
simulation docs: the robot crosses it at 60-90 degrees and strands on it at 45 degrees and
below. The strip's geometry is found in the map's pixel layer, so it is pure and testable
without MuJoCo; app/sim builds the ridge from it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from app.anomalies.base import (
    AnomalyEntry,
    AnomalyKind,
    Drawing,
    KindContext,
    Placement,
    PlacementError,
    PlacementRequest,
    check_floor_cell,
    check_request_cell,
    optional_number,
)
from app.maps import Cell, Doorway, GridMap, doorway_of, find_doorways

ThresholdProfile = Literal["ridge", "box"]


@dataclass(frozen=True)
class DoorThreshold:
    """A raised strip across the doorway that holds `cell`.

    `profile` "ridge" is a triangular prism (flanks of atan(2 h / base), 36 degrees by default),
    which the bevelled chassis rides over at a steep approach; "box" is a sharp-edged bar, which
    blocks the wheels even head-on.
    """

    kind: ClassVar[str] = "doorway"

    cell: Cell
    height_m: float = 0.022
    base_m: float = 0.06
    profile: ThresholdProfile = "ridge"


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


class DoorwayKind(AnomalyKind):
    """A threshold across the doorway that holds the given cell."""

    name: ClassVar[str] = "doorway"
    label: ClassVar[str] = "Threshold"
    description: ClassVar[str] = "A raised door threshold across a doorway"
    placement: ClassVar = "cell"
    cells_from: ClassVar = "doorway_cells"
    max_cells: ClassVar[int] = 1
    auto_place: ClassVar[bool] = True
    cause: ClassVar[str] = "doorway_boundary"
    failure_label: ClassVar[str] = "stuck_on_doorway"
    colour: ClassVar[str] = "#ea580c"
    params: ClassVar[Mapping[str, str]] = {"height_m": "ridge height, metres (default 0.022)"}
    cells_key: ClassVar[str | None] = "cell"

    def parse_params(self, value: Mapping[str, Any], where: str) -> dict[str, Any]:
        return {
            "height_m": optional_number(value.get("height_m"), f"{where}.height_m", positive=True)
        }

    def sim_spec(self, entry: AnomalyEntry, *, validate_on: GridMap | None = None) -> DoorThreshold:
        height = entry.param("height_m")
        spec = DoorThreshold(
            cell=entry.cells[0], **({} if height is None else {"height_m": height})
        )
        if validate_on is not None:
            validate_threshold(validate_on, spec)
        return spec

    def covered_cells(self, ctx: KindContext, entry: AnomalyEntry) -> tuple[Cell, ...]:
        door = doorway_of(ctx.grid, entry.cells[0], list(ctx.doorways))
        return door.cells if door is not None else entry.cells

    def oracle_cells(
        self, ctx: KindContext, entry: AnomalyEntry, vertices: Any | None
    ) -> tuple[Cell, ...]:
        return self.covered_cells(ctx, entry)

    def place(self, ctx: KindContext, request: PlacementRequest) -> Placement:
        assert request.cell is not None
        target = check_request_cell(ctx.grid, request.cell, "cell")
        for door in ctx.doorways:
            if target in door.cells:
                if ctx.grid.dock in door.cells:
                    raise PlacementError(
                        f"cell: the doorway of {list(target)} holds the dock", field="cell"
                    )
                entry = AnomalyEntry.make(self.name, (target,))
                return Placement(entry, door.cells, f"doorway at {list(target)}")
        raise PlacementError(f"cell: cell {list(target)} is not a doorway cell", field="cell")

    def place_on_route(
        self, ctx: KindContext, route: Sequence[Cell], *, at_s: float | None = None
    ) -> Placement:
        door, index = next_doorway(ctx.grid, ctx.doorways, route)
        return self._on_route(door, route, index, at_s)

    def route_candidates(
        self, ctx: KindContext, route: Sequence[Cell], *, at_s: float | None = None
    ) -> Iterator[Placement]:
        found = False
        for door, index in doorways_ahead(ctx.grid, ctx.doorways, route):
            found = True
            yield self._on_route(door, route, index, at_s)
        if not found:
            raise _no_doorway_ahead()

    def _on_route(
        self, door: Doorway, route: Sequence[Cell], index: int, at_s: float | None
    ) -> Placement:
        cell = route[index]
        return Placement(
            AnomalyEntry.make(self.name, (cell,), at_s=at_s),
            door.cells,
            f"doorway on the route, {index} cells ahead at {list(cell)}",
        )

    def drawing(self, active: Any) -> Drawing:
        strip = getattr(active, "strip", None)
        return Drawing(segments=(strip.endpoints(),)) if strip is not None else Drawing()


def next_doorway(
    grid: GridMap, doorways: Sequence[Doorway], route: Sequence[Cell], *, min_ahead: int = 2
) -> tuple[Doorway, int]:
    """The first doorway the remaining `route` (robot's cell first) enters `min_ahead` or more
    cells ahead, and the index of the route cell where it does; raises PlacementError (field
    "type") when the route crosses none.

    A doorway next to one of the route's first `min_ahead` cells is skipped even when the route
    comes back to it later (a coverage route sweeps a two-cell door lane by lane): its threshold
    would lie under the robot.
    """
    for door, index in doorways_ahead(grid, doorways, route, min_ahead=min_ahead):
        return door, index
    raise _no_doorway_ahead()


def doorways_ahead(
    grid: GridMap, doorways: Sequence[Doorway], route: Sequence[Cell], *, min_ahead: int = 2
) -> Iterator[tuple[Doorway, int]]:
    """Every doorway the remaining `route` enters `min_ahead` or more cells ahead, once each, in
    the order the route enters them, with the index of the route cell where it does (the
    skipping rule is `next_doorway`'s)."""
    near = route[:min_ahead]

    def touches_robot(door: Doorway) -> bool:
        return any(
            abs(a[0] - b[0]) <= 1 and abs(a[1] - b[1]) <= 1 for a in door.cells for b in near
        )

    usable = [d for d in doorways if grid.dock not in d.cells and not touches_robot(d)]
    for i, cell in enumerate(route):
        if i < min_ahead:
            continue
        for door in usable:
            if cell in door.cells:
                usable.remove(door)
                yield door, i
                break


def _no_doorway_ahead() -> PlacementError:
    return PlacementError(
        "type: the robot's remaining route crosses no doorway; give a doorway cell in 'cell'",
        field="type",
    )


DOORWAY = DoorwayKind()
