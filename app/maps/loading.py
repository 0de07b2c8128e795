"""Loading maps: ROS map_server YAML + image, text grids, bundled names, and the guards on
untrusted map names and files."""

from __future__ import annotations

import math
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from app.maps.grid import (
    DEFAULT_CELL_SIZE,
    MAPS_DIR,
    MAX_MAP_FILE_BYTES,
    MAX_MAP_NAME_CHARS,
    Cell,
    GridMap,
    MapError,
)
from app.quoting import quote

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
