"""Grid maps: ROS map_server maps and text grids, tiled into robot-sized cells.

A `GridMap` keeps two layers: the pixel layer exactly as map_server classifies it (the simulator
builds its walls from it) and the cell layer the planner works on, where a cell of n x n pixels
(n = round(cell_size / resolution)) is free only if every pixel in it is free (the dissertation's
tile rule). Only the 4-connected component of free cells that holds the dock is cleanable; the
other free cells are counted as unreachable, never silently dropped.

Coordinates: cell (row, col) with row 0 at the TOP of the image. World x grows with the column and
world y grows upwards; the ROS `origin` is the world position of the image's lower-left corner.
Tiling starts at pixel (0, 0) (top-left); a partial tile at the bottom or right edge is dropped.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from app.quoting import quote

Cell = tuple[int, int]

MAPS_DIR = Path(__file__).resolve().parent.parent / "maps"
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


# ---------------------------------------------------------------------------------------------
# map_server YAML + image
# ---------------------------------------------------------------------------------------------


def classify_pixels(
    image: np.ndarray,
    *,
    negate: bool,
    occupied_thresh: float,
    free_thresh: float,
    mode: str,
    alpha: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Classify pixels as map_server does; returns (free, occupied) bool arrays.

    p = (255 - v) / 255 (or v / 255 when negated); occupied when p > occupied_thresh, free when
    p < free_thresh, unknown in between. In `scale` mode the in-between values are occupancy
    probabilities rather than unknown, and a transparent pixel is unknown; for cleaning both are
    "not free", so the free layer is the same rule in both modes.
    """
    v = image.astype(np.float64)
    p = v / 255.0 if negate else (255.0 - v) / 255.0
    occupied = p > occupied_thresh
    free = p < free_thresh
    if mode == "scale" and alpha is not None:
        transparent = alpha < 255
        free &= ~transparent
        occupied &= ~transparent
    return free, occupied


def tile_free(pixel_free: np.ndarray, n: int) -> np.ndarray:
    """Cells of n x n pixels, free only if every pixel is free; tiling starts at pixel (0, 0)."""
    rows, cols = pixel_free.shape[0] // n, pixel_free.shape[1] // n
    if rows == 0 or cols == 0:
        return np.zeros((rows, cols), dtype=bool)
    block = pixel_free[: rows * n, : cols * n].reshape(rows, n, cols, n)
    return block.all(axis=(1, 3))


_YAML_REQUIRED = ("image", "resolution", "origin")


def _field(meta: dict[str, Any], key: str, path: Path, kind: type, default: Any = None) -> Any:
    if key not in meta:
        if default is None:
            raise MapError(f"{path}: missing field '{key}'")
        return default
    value = meta[key]
    try:
        if kind is float:
            if isinstance(value, bool):
                raise TypeError
            return float(value)
        if kind is int:
            if isinstance(value, bool) or int(value) != value:
                raise TypeError
            return int(value)
        if kind is str:
            if not isinstance(value, str):
                raise TypeError
            return value
    except (TypeError, ValueError):
        raise MapError(
            f"{path}: field '{key}' must be a {kind.__name__}, got a {type(value).__name__}"
        ) from None
    raise AssertionError(kind)


def _xy(value: Any, path: Path, key: str, length: tuple[int, ...] = (2,)) -> tuple[float, ...]:
    if (
        not isinstance(value, list | tuple)
        or len(value) not in length
        or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        )
    ):
        want = " or ".join(str(n) for n in length)
        raise MapError(f"{path}: field '{key}' must be a list of {want} numbers")
    return tuple(float(v) for v in value)


def read_image(
    path: Path, yaml_path: Path, *, root: Path | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Grey values (H, W) uint8 and an optional alpha channel from a PGM (P2/P5) or PNG.

    With `root`, the image must lie inside that folder (a YAML under the maps folder cannot
    name /etc/... or ../..). Messages name the field, not the path the YAML gives.
    """
    if root is not None and not _inside(path, root):
        raise MapError(f"{yaml_path}: field 'image': file is outside the maps folder")
    if _kind_of(path, yaml_path) != "file":
        raise MapError(f"{yaml_path}: field 'image': file it names does not exist")
    suffix = path.suffix.lower()
    if suffix not in (".pgm", ".png"):
        raise MapError(
            f"{yaml_path}: field 'image': unsupported image type {suffix!r} (use .pgm or .png)"
        )
    try:
        with Image.open(path) as img:
            img.load()
            alpha = None
            if img.mode in ("RGBA", "LA"):
                alpha = np.asarray(img.getchannel("A"), dtype=np.uint8)
            if img.mode == "I;16" or img.mode == "I":
                raise MapError(f"{yaml_path}: field 'image': 16-bit images are not supported")
            grey = np.asarray(img.convert("L"), dtype=np.uint8)
    except (UnidentifiedImageError, ValueError, Image.DecompressionBombError):
        raise MapError(f"{yaml_path}: field 'image': not a readable PGM/PNG") from None
    except OSError as exc:
        raise MapError(
            f"{yaml_path}: field 'image': cannot read it ({exc.strerror or 'unreadable'})"
        ) from None
    return grey, alpha


def load_yaml_map(
    path: Path,
    *,
    cell_size: float | None = None,
    dock_xy: tuple[float, float] | None = None,
    name: str | None = None,
    root: Path | None = None,
) -> GridMap:
    """Load a ROS map_server YAML (+ PGM/PNG) and tile it.

    Our own optional keys: `cell_size` (metres, default 0.35) and `dock` ([x, y] world metres).
    The dock is, in order: `dock_xy`, the YAML's `dock`, the world origin when that cell is free,
    else the free cell whose centre is nearest to the world origin. With `root`, the image must
    lie inside that folder.
    """
    path = Path(path)
    try:
        meta = yaml.safe_load(read_map_text(path))
    except RecursionError:
        raise MapError(f"{path}: not valid YAML (nested too deeply)") from None
    except yaml.YAMLError as exc:
        # Where, not what: PyYAML's message quotes the offending line of the file.
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise MapError(f"{path}: not valid YAML{at}") from None
    if not isinstance(meta, dict):
        raise MapError(f"{path}: a map YAML must be a mapping of fields")
    for key in _YAML_REQUIRED:
        if key not in meta:
            raise MapError(f"{path}: missing field '{key}'")
    image_name = _field(meta, "image", path, str)
    resolution = _field(meta, "resolution", path, float)
    if not resolution > 0:
        raise MapError(f"{path}: field 'resolution' must be > 0, got {resolution}")
    origin = _xy(meta["origin"], path, "origin", (2, 3))
    negate = _field(meta, "negate", path, int, 0)
    if negate not in (0, 1):
        raise MapError(f"{path}: field 'negate' must be 0 or 1, got {negate}")
    occupied_thresh = _field(meta, "occupied_thresh", path, float, 0.65)
    free_thresh = _field(meta, "free_thresh", path, float, 0.196)
    if not 0.0 <= free_thresh <= occupied_thresh <= 1.0:
        raise MapError(
            f"{path}: fields 'free_thresh' ({free_thresh}) and 'occupied_thresh' "
            f"({occupied_thresh}) must satisfy 0 <= free_thresh <= occupied_thresh <= 1"
        )
    mode = _field(meta, "mode", path, str, "trinary")
    if mode not in ("trinary", "scale"):
        raise MapError(f"{path}: field 'mode' must be 'trinary' or 'scale'")
    if cell_size is None:
        cell_size = _field(meta, "cell_size", path, float, DEFAULT_CELL_SIZE)
        field_name = "cell_size"
    else:
        field_name = "--cell-size"
    if not cell_size > 0:
        raise MapError(f"{path}: {field_name} must be > 0, got {cell_size}")
    tile_px = round(cell_size / resolution)
    if tile_px < 1:
        raise MapError(
            f"{path}: {field_name} {cell_size} is smaller than one pixel ({resolution} m)"
        )

    grey, alpha = read_image(path.parent / image_name, path, root=root)
    pixel_free, _ = classify_pixels(
        grey,
        negate=bool(negate),
        occupied_thresh=occupied_thresh,
        free_thresh=free_thresh,
        mode=mode,
        alpha=alpha,
    )
    free = tile_free(pixel_free, tile_px)
    if not free.any():
        raise MapError(f"{path}: no free cell at {cell_size} m cells")

    grid_name = name or (path.parent.name if path.name == "map.yaml" else path.stem)
    probe = GridMap(
        name=grid_name,
        free=free,
        dock=_first_free(free),
        cell_size=tile_px * resolution,
        resolution=resolution,
        tile_px=tile_px,
        pixel_free=pixel_free,
        origin=(origin[0], origin[1]),
        source=path,
    )
    if dock_xy is not None:
        dock = _dock_from_xy(probe, dock_xy, path, "--dock")
    elif "dock" in meta:
        dock = _dock_from_xy(probe, _xy(meta["dock"], path, "dock"), path, "dock")
    else:
        dock = nearest_free_cell(probe, (0.0, 0.0))
    return probe.with_dock(dock)


def _first_free(free: np.ndarray) -> Cell:
    r, c = np.argwhere(free)[0]
    return (int(r), int(c))


def _dock_from_xy(grid: GridMap, xy: tuple[float, ...], path: Path, field_name: str) -> Cell:
    cell = grid.world_to_cell(xy[0], xy[1])
    if not grid.in_bounds(cell):
        raise MapError(
            f"{path}: {field_name} ({xy[0]}, {xy[1]}) is outside the map "
            f"(cell {cell}, grid {grid.rows}x{grid.cols})"
        )
    if not grid.free[cell]:
        raise MapError(
            f"{path}: {field_name} ({xy[0]}, {xy[1]}) is inside an obstacle (cell {cell})"
        )
    return cell


def nearest_free_cell(grid: GridMap, xy: tuple[float, float]) -> Cell:
    """The free cell holding world point xy, else the free cell whose centre is nearest to it."""
    cell = grid.world_to_cell(*xy)
    if grid.in_bounds(cell) and grid.free[cell]:
        return cell
    free = np.argwhere(grid.free)
    n, res = grid.tile_px, grid.resolution
    xs = grid.origin[0] + (free[:, 1] * n + n / 2) * res
    ys = grid.origin[1] + (grid.image_height_px - free[:, 0] * n - n / 2) * res
    d2 = (xs - xy[0]) ** 2 + (ys - xy[1]) ** 2
    r, c = free[int(np.argmin(d2))]  # argmin takes the first of ties: row-major order
    return (int(r), int(c))


def load_text_map(
    path: Path, *, cell_size: float | None = None, dock_xy: tuple[float, float] | None = None
) -> GridMap:
    """Load a text grid file ('#', '.', 'D'); `dock_xy` moves the dock (world metres)."""
    path = Path(path)
    grid = GridMap.from_text(
        read_map_text(path),
        name=path.stem,
        cell_size=DEFAULT_CELL_SIZE if cell_size is None else cell_size,
        source=path,
    )
    if dock_xy is not None:
        grid = grid.with_dock(_dock_from_xy(grid, dock_xy, path, "--dock"))
    return grid


def bundled_map_names() -> list[str]:
    """Names of the maps shipped in maps/ (each a folder with map.yaml)."""
    return sorted(p.parent.name for p in MAPS_DIR.glob("*/map.yaml"))


def load_map(
    name_or_path: str | Path,
    *,
    cell_size: float | None = None,
    dock_xy: tuple[float, float] | None = None,
    root: Path | None = None,
) -> GridMap:
    """Load a bundled map by name, or a YAML / text grid file by path (a YAML's image must
    then lie inside `root`, when given)."""
    text = str(name_or_path)
    if text in bundled_map_names():
        return load_yaml_map(MAPS_DIR / text / "map.yaml", cell_size=cell_size, dock_xy=dock_xy)
    path = Path(text)
    if path.suffix.lower() in (".yaml", ".yml"):
        return load_yaml_map(path, cell_size=cell_size, dock_xy=dock_xy, root=root)
    if path.suffix.lower() == ".txt":
        return load_text_map(path, cell_size=cell_size, dock_xy=dock_xy)
    if _kind_of(path, text) == "dir" and _kind_of(path / "map.yaml", text) == "file":
        return load_yaml_map(path / "map.yaml", cell_size=cell_size, dock_xy=dock_xy, root=root)
    raise MapError(
        f"{quote(text)}: unknown map (bundled maps: {', '.join(bundled_map_names())}; "
        "or give a path to a .yaml or .txt file)"
    )


def map_under(name: str, maps_dir: Path) -> Path:
    """The map file or folder `name` names inside `maps_dir`, for names that come from
    outside (API requests): a relative path without '..' that stays inside the folder once
    symbolic links are followed. Raises MapError quoting at most a prefix of `name`."""
    if not name or len(name) > MAX_MAP_NAME_CHARS or "\x00" in name:
        raise MapError(f"{quote(name)}: not a usable map name")
    relative = PurePosixPath(name)
    if relative.is_absolute() or ".." in relative.parts:
        raise MapError(
            f"{quote(name)}: a map path must be relative to the maps folder, without '..'"
        )
    root = maps_dir.resolve()
    try:
        target = (root / relative).resolve()
    except (OSError, RuntimeError):  # a name too long, a loop of symbolic links
        raise MapError(f"{quote(name)}: not a usable map name") from None
    if not _inside(target, root):
        raise MapError(f"{quote(name)}: leads outside the maps folder")
    if _kind_of(target, name) == "missing":
        raise MapError(f"{quote(name)}: no such map in the maps folder")
    return target


def read_map_text(path: Path) -> str:
    """The text of a map file (a YAML or a text grid); MapError unless it is a readable UTF-8
    file of at most `MAX_MAP_FILE_BYTES`."""
    kind = _kind_of(path, path)
    if kind == "missing":
        raise MapError(f"{path}: map file does not exist")
    if kind == "dir":
        raise MapError(f"{path}: is a folder, not a map file")
    try:
        if path.stat().st_size > MAX_MAP_FILE_BYTES:
            raise MapError(f"{path}: larger than {MAX_MAP_FILE_BYTES // 2**20} MiB")
        data = path.read_bytes()
    except OSError as exc:
        raise MapError(f"{path}: cannot read it ({exc.strerror or 'unreadable'})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapError(f"{path}: not UTF-8 text (byte {exc.start})") from None


def _kind_of(path: Path, shown: object) -> str:
    """ "file", "dir" or "missing"; MapError, quoting `shown`, for a path the system cannot
    even look up (a name too long, a NUL byte)."""
    try:
        if path.is_file():
            return "file"
        return "dir" if path.is_dir() else "missing"
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or "not a usable path"
        raise MapError(f"{quote(str(shown))}: {reason}") from None


def _inside(path: Path, root: Path) -> bool:
    """Whether `path` lies inside `root` once both are resolved."""
    try:
        return path.resolve().is_relative_to(root.resolve())
    except (OSError, RuntimeError, ValueError):
        return False


# ---------------------------------------------------------------------------------------------
# Doorways
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Doorway:
    """A door opening: a gap of 1-3 free cells between two wall runs, 1-2 cells deep."""

    cells: tuple[Cell, ...]
    passage: str
    """'vertical': travel up/down through a wall running left-right; 'horizontal': the other."""

    @property
    def width_cells(self) -> int:
        axis = 1 if self.passage == "vertical" else 0
        return len({cell[axis] for cell in self.cells})

    @property
    def depth_cells(self) -> int:
        axis = 0 if self.passage == "vertical" else 1
        return len({cell[axis] for cell in self.cells})


MAX_DOOR_WIDTH_CELLS = 3
MAX_DOOR_DEPTH_CELLS = 2
MIN_WALL_RUN_CELLS = 2


def _gap_runs(free: np.ndarray) -> list[tuple[int, int, int]]:
    """(row, c0, c1) runs of 1-3 free cells bounded by wall runs of >= 2 cells along the row."""
    rows, cols = free.shape
    runs = []
    w = MIN_WALL_RUN_CELLS
    for r in range(rows):
        c = 0
        while c < cols:
            if not free[r, c]:
                c += 1
                continue
            c0 = c
            while c < cols and free[r, c]:
                c += 1
            c1 = c - 1
            if (
                c1 - c0 + 1 <= MAX_DOOR_WIDTH_CELLS
                and c0 - w >= 0
                and c1 + w < cols
                and not free[r, c0 - w : c0].any()
                and not free[r, c1 + 1 : c1 + 1 + w].any()
            ):
                runs.append((r, c0, c1))
    return runs


def _find_vertical_passages(free: np.ndarray) -> list[tuple[Cell, ...]]:
    """Openings crossed by travelling up/down: row gaps with open floor above and below."""
    rows, _ = free.shape
    gaps = {(r, c0, c1) for r, c0, c1 in _gap_runs(free)}
    doors = []
    used: set[tuple[int, int, int]] = set()
    for r, c0, c1 in sorted(gaps):
        if (r, c0, c1) in used:
            continue
        depth_rows = [r]
        if (r + 1, c0, c1) in gaps and MAX_DOOR_DEPTH_CELLS >= 2:
            depth_rows.append(r + 1)
        top, bottom = depth_rows[0] - 1, depth_rows[-1] + 1
        if top < 0 or bottom >= rows:
            continue
        if not (free[top, c0 : c1 + 1].all() and free[bottom, c0 : c1 + 1].all()):
            continue
        # Open floor on each side means the cells beyond the gap are not themselves a gap.
        if (top, c0, c1) in gaps or (bottom, c0, c1) in gaps:
            continue
        for rr in depth_rows:
            used.add((rr, c0, c1))
        doors.append(tuple((rr, cc) for rr in depth_rows for cc in range(c0, c1 + 1)))
    return doors


def find_doorways(grid: GridMap) -> list[Doorway]:
    """Door openings of the reachable floor, sorted by their first cell.

    The dissertation marks 1-cell gaps between obstacles at 0.45 m cells; real doors of 0.7-0.9 m
    are two cells wide at 0.35 m, so this finds gaps of 1-3 cells between wall runs (>= 2 cells
    of wall on each side along the wall's line), 1-2 cells deep (a wall that straddles two cell
    rows), with open floor on both sides. A door joins two rooms: with the gap blocked, the way
    round from one side to the other is long or gone. A gap with a short way round (at most
    `MIN_DOOR_DETOUR_CELLS`) is a gap between furniture, shelves or a wall and a table, not a
    door (measured on the bundled maps: such gaps have ways round of 9-24 cells, doors 46 or
    more).
    """
    free = grid.reachable
    doors = [Doorway(cells, "vertical") for cells in _find_vertical_passages(free)]
    for cells in _find_vertical_passages(free.T):
        doors.append(Doorway(tuple((c, r) for r, c in cells), "horizontal"))
    doors = [d for d in doors if _way_round(free, d, MIN_DOOR_DETOUR_CELLS) is None]
    return sorted(doors, key=lambda d: min(d.cells))


MIN_DOOR_DETOUR_CELLS = 30
"""With a door blocked, the way round between its two sides is longer than this (10.5 m of
0.35 m cells) or there is none."""


def _way_round(free: np.ndarray, door: Doorway, limit: int) -> int | None:
    """Cells of the shortest way between the door's two sides with the door blocked, if <= limit."""
    rows = sorted({r for r, _ in door.cells})
    cols = sorted({c for _, c in door.cells})
    if door.passage == "vertical":
        start, goal = (rows[0] - 1, cols[0]), (rows[-1] + 1, cols[0])
    else:
        start, goal = (rows[0], cols[0] - 1), (rows[0], cols[-1] + 1)
    blocked = set(door.cells)
    n_rows, n_cols = free.shape
    dist = {start: 0}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        d = dist[cell]
        if cell == goal:
            return d
        if d >= limit:
            continue
        r, c = cell
        for dr, dc in _NEIGHBOUR_ORDER:
            n = (r + dr, c + dc)
            if (
                0 <= n[0] < n_rows
                and 0 <= n[1] < n_cols
                and free[n]
                and n not in blocked
                and n not in dist
            ):
                dist[n] = d + 1
                queue.append(n)
    return None


def doorway_of(grid: GridMap, cell: Cell, doorways: list[Doorway] | None = None) -> Doorway | None:
    """The doorway that contains `cell`, or None."""
    for door in doorways if doorways is not None else find_doorways(grid):
        if cell in door.cells:
            return door
    return None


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
