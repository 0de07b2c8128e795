"""Grid maps: ROS map_server maps and text grids, tiled into robot-sized cells.

A `GridMap` keeps two layers: the pixel layer exactly as map_server classifies it (the simulator
builds its walls from it) and the cell layer the planner works on, where a cell of n x n pixels
(n = round(cell_size / resolution)) is free only if every pixel in it is free (the dissertation's
tile rule). Only the 4-connected component of free cells that holds the dock is cleanable; the
other free cells are counted as unreachable, never silently dropped.

Coordinates: cell (row, col) with row 0 at the TOP of the image. World x grows with the column and
world y grows upwards; the ROS `origin` is the world position of the image's lower-left corner.
Tiling starts at pixel (0, 0) (top-left); a partial tile at the bottom or right edge is dropped.

The package: `grid` (GridMap, cells, coordinates), `loading` (map_server YAML + image, text
grids, bundled names, untrusted names and files), `doorways` (door openings on the cell layer).
"""

from app.maps.doorways import (
    MAX_DOOR_DEPTH_CELLS,
    MAX_DOOR_WIDTH_CELLS,
    MIN_DOOR_DETOUR_CELLS,
    MIN_WALL_RUN_CELLS,
    Doorway,
    doorway_of,
    find_doorways,
)
from app.maps.grid import (
    DEFAULT_CELL_SIZE,
    DEFAULT_MAP,
    MAPS_DIR,
    MAX_MAP_FILE_BYTES,
    MAX_MAP_NAME_CHARS,
    Cell,
    GridMap,
    MapError,
    cells_along,
    cells_within,
    without_cells,
)
from app.maps.loading import (
    bundled_map_names,
    classify_pixels,
    load_map,
    load_text_map,
    load_yaml_map,
    map_under,
    nearest_free_cell,
    read_image,
    read_map_text,
    tile_free,
)

__all__ = [
    "DEFAULT_CELL_SIZE",
    "DEFAULT_MAP",
    "MAPS_DIR",
    "MAX_DOOR_DEPTH_CELLS",
    "MAX_DOOR_WIDTH_CELLS",
    "MAX_MAP_FILE_BYTES",
    "MAX_MAP_NAME_CHARS",
    "MIN_DOOR_DETOUR_CELLS",
    "MIN_WALL_RUN_CELLS",
    "Cell",
    "Doorway",
    "GridMap",
    "MapError",
    "bundled_map_names",
    "cells_along",
    "cells_within",
    "without_cells",
    "classify_pixels",
    "doorway_of",
    "find_doorways",
    "load_map",
    "load_text_map",
    "load_yaml_map",
    "map_under",
    "nearest_free_cell",
    "read_image",
    "read_map_text",
    "tile_free",
]
