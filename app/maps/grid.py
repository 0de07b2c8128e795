"""The grid map: pixel and cell layers, reachability, coordinates (see the package docstring)."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

Cell = tuple[int, int]

MAPS_DIR = Path(__file__).resolve().parents[2] / "maps"
DEFAULT_MAP = "custom_house"
DEFAULT_CELL_SIZE = 0.35
"""Metres: the robot's diameter, the dissertation's cell."""
MAX_MAP_FILE_BYTES = 16 * 1024 * 1024
"""A map YAML or text grid larger than this is refused before it is read."""
MAX_MAP_NAME_CHARS = 1024
"""Longest map name or path a client may give (the file system's own limit is 4096)."""

_NEIGHBOUR_ORDER: tuple[Cell, ...] = ((-1, 0), (0, 1), (1, 0), (0, -1))
"""up, right, down, left: the dissertation's fixed order."""


class MapError(ValueError):
    """A map file or map argument that cannot be used; the message names the file and field."""


@dataclass(frozen=True, eq=False)
class GridMap:
    """A tiled occupancy map with a dock cell."""

    name: str
    free: np.ndarray
    """bool (rows, cols): the cell is free by the tile rule."""
    dock: Cell
    cell_size: float
    resolution: float
    tile_px: int
    pixel_free: np.ndarray
    """bool (H, W): the pixel is free as map_server classifies it."""
    origin: tuple[float, float] = (0.0, 0.0)
    source: Path | None = None
    reachable: np.ndarray = field(init=False, repr=False)
    """bool (rows, cols): free cells 4-connected to the dock."""

    def __post_init__(self) -> None:
        where = f"{self.source or self.name}"
        if not self.in_bounds(self.dock):
            raise MapError(
                f"{where}: dock cell {self.dock} is outside the {self.rows}x{self.cols} grid"
            )
        if not self.free[self.dock]:
            raise MapError(f"{where}: dock cell {self.dock} is inside an obstacle")
        object.__setattr__(self, "reachable", _component(self.free, self.dock))

    # -- shape -------------------------------------------------------------------------------
    @property
    def rows(self) -> int:
        return int(self.free.shape[0])

    @property
    def cols(self) -> int:
        return int(self.free.shape[1])

    @property
    def reachable_count(self) -> int:
        return int(self.reachable.sum())

    @property
    def unreachable_count(self) -> int:
        """Free cells that are not 4-connected to the dock."""
        return int(self.free.sum()) - self.reachable_count

    def in_bounds(self, cell: Cell) -> bool:
        r, c = cell
        return 0 <= r < self.free.shape[0] and 0 <= c < self.free.shape[1]

    def is_free(self, cell: Cell) -> bool:
        return self.in_bounds(cell) and bool(self.free[cell])

    def is_reachable(self, cell: Cell) -> bool:
        return self.in_bounds(cell) and bool(self.reachable[cell])

    def reachable_cells(self) -> list[Cell]:
        return [(int(r), int(c)) for r, c in np.argwhere(self.reachable)]

    def neighbours(self, cell: Cell) -> list[Cell]:
        """Reachable 4-neighbours in the order up, right, down, left."""
        r, c = cell
        out = []
        for dr, dc in _NEIGHBOUR_ORDER:
            n = (r + dr, c + dc)
            if self.is_reachable(n):
                out.append(n)
        return out

    # -- coordinates -------------------------------------------------------------------------
    @property
    def image_height_px(self) -> int:
        return int(self.pixel_free.shape[0])

    def cell_to_world(self, cell: Cell) -> tuple[float, float]:
        """World (x, y) of the centre of a cell."""
        r, c = cell
        n, res = self.tile_px, self.resolution
        x = self.origin[0] + (c * n + n / 2) * res
        y = self.origin[1] + (self.image_height_px - r * n - n / 2) * res
        return (x, y)

    def world_to_cell(self, x: float, y: float) -> Cell:
        """The cell holding world point (x, y); may be out of bounds (check `in_bounds`)."""
        n, res = self.tile_px, self.resolution
        col = math.floor((x - self.origin[0]) / res / n)
        row = math.floor((self.image_height_px - (y - self.origin[1]) / res) / n)
        return (row, col)

    def with_dock(self, dock: Cell) -> GridMap:
        """The same map with another dock cell (reachability recomputed)."""
        return replace(self, dock=dock)

    def to_text(self) -> list[str]:
        """Rows as strings: '#' obstacle, '.' reachable free, 'x' free but unreachable."""
        out = []
        for r in range(self.rows):
            row = []
            for c in range(self.cols):
                if self.reachable[r, c]:
                    row.append(".")
                elif self.free[r, c]:
                    row.append("x")
                else:
                    row.append("#")
            out.append("".join(row))
        return out

    # -- constructors ------------------------------------------------------------------------
    @classmethod
    def from_array(
        cls,
        free: np.ndarray,
        *,
        dock: Cell,
        name: str = "array",
        cell_size: float = DEFAULT_CELL_SIZE,
        origin: tuple[float, float] = (0.0, 0.0),
    ) -> GridMap:
        """A map whose pixels are its cells (one pixel per cell)."""
        free = np.asarray(free, dtype=bool)
        if free.ndim != 2 or free.size == 0:
            raise MapError(f"{name}: free must be a non-empty 2-D array, got shape {free.shape}")
        return cls(
            name=name,
            free=free.copy(),
            dock=(int(dock[0]), int(dock[1])),
            cell_size=float(cell_size),
            resolution=float(cell_size),
            tile_px=1,
            pixel_free=free.copy(),
            origin=origin,
        )

    @classmethod
    def from_text(
        cls,
        text: str,
        *,
        name: str = "text",
        cell_size: float = DEFAULT_CELL_SIZE,
        source: Path | None = None,
    ) -> GridMap:
        """Parse a text grid: '#' obstacle, '.' free, 'D' the dock (exactly one)."""
        where = str(source or name)
        lines = [ln.rstrip("\r") for ln in text.splitlines()]
        lines = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith(";")]
        if not lines:
            raise MapError(f"{where}: text grid is empty")
        width = max(len(ln) for ln in lines)
        free = np.zeros((len(lines), width), dtype=bool)
        docks: list[Cell] = []
        for r, ln in enumerate(lines):
            for c, ch in enumerate(ln):
                if ch == "#":
                    continue
                if ch in ".D":
                    free[r, c] = True
                    if ch == "D":
                        docks.append((r, c))
                else:
                    # The position, not the character: errors never repeat a file's content.
                    raise MapError(
                        f"{where}: line {r + 1}, column {c + 1}: unknown character "
                        "(use '#' obstacle, '.' free, 'D' dock)"
                    )
        if len(docks) != 1:
            raise MapError(f"{where}: a text grid needs exactly one 'D' dock, found {len(docks)}")
        grid = cls.from_array(free, dock=docks[0], name=name, cell_size=cell_size)
        return replace(grid, source=source)


def _component(free: np.ndarray, start: Cell) -> np.ndarray:
    """The 4-connected component of `free` that contains `start`."""
    rows, cols = free.shape
    seen = np.zeros_like(free, dtype=bool)
    seen[start] = True
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        for dr, dc in _NEIGHBOUR_ORDER:
            nr, nc = r + dr, c + dc
            if 0 <= nr < rows and 0 <= nc < cols and free[nr, nc] and not seen[nr, nc]:
                seen[nr, nc] = True
                queue.append((nr, nc))
    return seen


def cells_within(cells: Iterable[Cell], radius: int = 1) -> set[Cell]:
    """`cells` and every cell within `radius` of one of them (Chebyshev: 1 is the 8-neighbourhood
    plus the cells themselves)."""
    return {
        (r + dr, c + dc)
        for r, c in cells
        for dr in range(-radius, radius + 1)
        for dc in range(-radius, radius + 1)
    }


def without_cells(grid: GridMap, cells: Iterable[Cell]) -> GridMap:
    """`grid` with `cells` made obstacles (the dock stays free); reachability is recomputed
    from the dock, so cells cut off by them are unreachable in the result."""
    closed = [c for c in cells if grid.in_bounds(c) and tuple(c) != tuple(grid.dock)]
    if not closed:
        return grid
    free = grid.free.copy()
    for cell in closed:
        free[cell] = False
    return replace(grid, free=free)


def cells_along(grid: GridMap, points: np.ndarray, *, spacing: float = 0.02) -> frozenset[Cell]:
    """In-bounds cells a polyline of world points (N, 2 or 3) passes through, sampled every
    `spacing` metres (for a cable's current cells from its vertices)."""
    pts = np.asarray(points, dtype=float)[:, :2]
    cells: set[Cell] = set()
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        count = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
        for k in range(count + 1):
            x, y = a + (b - a) * (k / count)
            cell = grid.world_to_cell(float(x), float(y))
            if grid.in_bounds(cell):
                cells.add(cell)
    return frozenset(cells)
