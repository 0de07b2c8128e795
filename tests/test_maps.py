"""GridMap loading, tiling, coordinates, doorways and the bad-input errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from app.maps import (
    GridMap,
    MapError,
    bundled_map_names,
    classify_pixels,
    find_doorways,
    load_map,
    tile_free,
)

SHARED = Path(__file__).resolve().parents[2] / "shared" / "maps-source"

SMALL = """
#######
#..#..#
#D....#
#######
#.#####
"""


def write_pgm(path: Path, img: np.ndarray, ascii_: bool = False) -> None:
    h, w = img.shape
    if ascii_:
        body = "\n".join(" ".join(str(int(v)) for v in row) for row in img)
        path.write_text(f"P2\n# test\n{w} {h}\n255\n{body}\n")
    else:
        path.write_bytes(f"P5\n{w} {h}\n255\n".encode() + img.astype(np.uint8).tobytes())


def write_yaml(path: Path, **fields: object) -> Path:
    base = {
        "image": "map.pgm",
        "resolution": 0.05,
        "origin": [-1.0, -2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    base.update(fields)
    lines = [f"{k}: {json.dumps(v)}" for k, v in base.items() if v is not None]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_text_grid_parses_and_finds_component() -> None:
    g = GridMap.from_text(SMALL)
    assert (g.rows, g.cols) == (5, 7)
    assert g.dock == (2, 1)
    assert g.reachable_count == 9
    assert g.unreachable_count == 1  # the free cell below the wall
    assert g.to_text()[4] == "#x#####"
    assert g.neighbours((2, 2)) == [(1, 2), (2, 3), (2, 1)]  # up, right, (down is wall), left


def test_text_grid_errors() -> None:
    with pytest.raises(MapError, match="exactly one 'D'"):
        GridMap.from_text("...\n...")
    with pytest.raises(MapError, match="unknown character"):
        GridMap.from_text("D.x")
    with pytest.raises(MapError, match="empty"):
        GridMap.from_text("\n\n")


def test_cell_world_round_trip_text_grid() -> None:
    g = GridMap.from_text(SMALL, cell_size=0.5)
    # Row 0 is the top: its centre is half a cell below the top edge (5 rows * 0.5 m).
    assert g.cell_to_world((0, 0)) == pytest.approx((0.25, 2.25))
    assert g.cell_to_world((4, 6)) == pytest.approx((3.25, 0.25))
    for r in range(g.rows):
        for c in range(g.cols):
            assert g.world_to_cell(*g.cell_to_world((r, c))) == (r, c)
    assert not g.in_bounds(g.world_to_cell(-0.1, 1.0))


def test_classify_like_map_server() -> None:
    v = np.array([[254, 205, 0, 100, 210]], dtype=np.uint8)
    free, occ = classify_pixels(
        v, negate=False, occupied_thresh=0.65, free_thresh=0.196, mode="trinary"
    )
    assert free.tolist() == [[True, False, False, False, True]]
    # p = (255 - v) / 255: 0.004 free, 0.196 unknown, 1.0 occupied, 0.61 unknown, 0.18 free.
    assert occ.tolist() == [[False, False, True, False, False]]
    free_n, occ_n = classify_pixels(
        v, negate=True, occupied_thresh=0.65, free_thresh=0.196, mode="trinary"
    )
    assert free_n.tolist() == [[False, False, True, False, False]]
    assert occ_n.tolist() == [[True, True, False, False, True]]


def test_tile_rule_every_pixel_free() -> None:
    px = np.ones((6, 9), dtype=bool)
    px[4, 7] = False
    cells = tile_free(px, 3)
    assert cells.shape == (2, 3)
    assert cells.tolist() == [[True, True, True], [True, True, False]]
    # Partial tiles at the bottom/right edge are dropped.
    assert tile_free(np.ones((7, 8), dtype=bool), 3).shape == (2, 2)


@pytest.mark.parametrize("ascii_", [False, True])
def test_yaml_pgm_loads_and_converts(tmp_path: Path, ascii_: bool) -> None:
    img = np.full((20, 30), 254, dtype=np.uint8)
    img[:, 0:2] = 0  # wall on the left
    img[0:10, 20:30] = 205  # unknown block top-right: not cleanable
    write_pgm(tmp_path / "map.pgm", img, ascii_=ascii_)
    y = write_yaml(tmp_path / "map.yaml", cell_size=0.25)
    g = load_map(y)
    assert g.tile_px == 5 and g.cell_size == pytest.approx(0.25)
    assert (g.rows, g.cols) == (4, 6)
    assert g.free[:, 0].tolist() == [False] * 4
    assert g.free[0:2, 4:6].sum() == 0
    # Origin is the lower-left corner of the image: (-1, -2); the image is 1.5 x 1.0 m.
    assert g.cell_to_world((3, 1)) == pytest.approx((-1.0 + 0.375, -2.0 + 0.125))
    assert g.cell_to_world((0, 0)) == pytest.approx((-1.0 + 0.125, -2.0 + 0.875))
    for r in range(g.rows):
        for c in range(g.cols):
            assert g.world_to_cell(*g.cell_to_world((r, c))) == (r, c)
    # No dock key: world (0, 0) -> cell (1, 4) is unknown, so the nearest free cell is used.
    assert g.free[g.dock]


def test_png_and_negate_and_dock_key(tmp_path: Path) -> None:
    img = np.full((14, 14), 0, dtype=np.uint8)  # negated: 0 is free
    img[0, :] = 255
    Image.fromarray(img).save(tmp_path / "m.png")
    y = write_yaml(tmp_path / "m.yaml", image="m.png", negate=1, origin=[0, 0, 0], dock=[0.5, 0.2])
    g = load_map(y, cell_size=0.35)
    assert g.free[0].tolist() == [False, False]
    assert g.free[1].all()
    assert g.dock == g.world_to_cell(0.5, 0.2) == (1, 1)
    assert load_map(y, cell_size=0.35, dock_xy=(0.1, 0.1)).dock == (1, 0)


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"resolution": "fine"}, "'resolution' must be a float"),
        ({"resolution": None}, "missing field 'resolution'"),
        ({"origin": [1]}, "'origin' must be a list"),
        ({"negate": 2}, "'negate' must be 0 or 1"),
        ({"mode": "raw"}, "'mode' must be 'trinary' or 'scale'"),
        ({"free_thresh": 0.9}, "free_thresh"),
        ({"image": "nope.pgm"}, "field 'image': file .* does not exist"),
        ({"image": "map.bmp"}, "unsupported image type"),
        ({"dock": [0.1, 0.9]}, "dock .* inside an obstacle"),
        ({"dock": [50.0, 0.5]}, "dock .* outside the map"),
        ({"cell_size": -1}, "cell_size must be > 0"),
    ],
)
def test_yaml_errors_name_file_and_field(tmp_path: Path, fields: dict, match: str) -> None:
    img = np.full((20, 20), 254, dtype=np.uint8)
    img[:5, :5] = 0
    write_pgm(tmp_path / "map.pgm", img)
    (tmp_path / "map.bmp").write_bytes(b"BM")
    y = write_yaml(tmp_path / "map.yaml", **({"origin": [0, 0, 0]} | fields))
    with pytest.raises(MapError, match=match) as info:
        load_map(y)
    assert str(y) in str(info.value)


def test_missing_and_unknown_maps(tmp_path: Path) -> None:
    with pytest.raises(MapError, match="does not exist"):
        load_map(tmp_path / "none.yaml")
    with pytest.raises(MapError, match="unknown map .*bundled maps: bookstore, custom_house"):
        load_map("atlantis")
    (tmp_path / "bad.yaml").write_text("image: [unclosed\n")
    with pytest.raises(MapError, match="not valid YAML"):
        load_map(tmp_path / "bad.yaml")
    (tmp_path / "map.pgm").write_bytes(b"P5 garbage")
    write_yaml(tmp_path / "m.yaml")
    with pytest.raises(MapError, match="field 'image'"):
        load_map(tmp_path / "m.yaml")


def test_text_file_and_dock_override(tmp_path: Path) -> None:
    (tmp_path / "g.txt").write_text(SMALL)
    g = load_map(tmp_path / "g.txt")
    assert g.dock == (2, 1) and g.name == "g"
    moved = load_map(tmp_path / "g.txt", dock_xy=g.cell_to_world((1, 5)))
    assert moved.dock == (1, 5)
    with pytest.raises(MapError, match="inside an obstacle"):
        load_map(tmp_path / "g.txt", dock_xy=g.cell_to_world((0, 0)))


@pytest.mark.parametrize("name", ["custom_house", "small_house", "bookstore"])
def test_bundled_maps(name: str) -> None:
    assert name in bundled_map_names()
    g = load_map(name)
    assert g.cell_size == pytest.approx(0.35)
    width_m = g.pixel_free.shape[1] * g.resolution
    height_m = g.pixel_free.shape[0] * g.resolution
    expected = {"custom_house": (9, 7), "small_house": (12, 9), "bookstore": (14, 12)}[name]
    assert abs(width_m - expected[0]) < 1.5 and abs(height_m - expected[1]) < 1.5
    assert g.unreachable_count == 0
    doors = find_doorways(g)
    assert len(doors) >= 3
    # Real door openings: measure the free pixel run across each 2-cell door's centre line.
    real = 0
    for door in doors:
        if door.width_cells != 2 or door.depth_cells != 1:
            continue
        (r0, c0), (r1, c1) = door.cells[0], door.cells[-1]
        n = g.tile_px
        if door.passage == "vertical":
            row_px = r0 * n + n // 2
            line = g.pixel_free[row_px]
            centre = (c0 * n + (c1 + 1) * n) // 2
        else:
            row_px = c0 * n + n // 2
            line = g.pixel_free[:, row_px]
            centre = (r0 * n + (r1 + 1) * n) // 2
        lo = hi = centre
        while line[lo - 1]:
            lo -= 1
        while line[hi + 1]:
            hi += 1
        if 0.7 <= (hi - lo + 1) * g.resolution <= 0.9:
            real += 1
    assert real >= 3


def test_doorway_finding_on_hand_made_grid() -> None:
    g = GridMap.from_text(
        """
        ##########
        #....#...#
        #....#...#
        #D.......#
        #....#...#
        ###..#####
        #........#
        ##########
        """.replace(" ", "")
    )
    doors = {d.cells: d.passage for d in find_doorways(g)}
    assert doors[((3, 5),)] == "horizontal"
    assert doors[((5, 3), (5, 4))] == "vertical"


REFERENCE = [
    ("aws_small_house", "aws-robomaker-small-house-world/map.yaml", (0.0, 0.0)),
    ("aws_bookstore", "aws-robomaker-bookstore-world/map.yaml", (0.0, 0.0)),
    ("tb3_world", "turtlebot3/map.yaml", (-2.0, -0.5)),
    ("tb3_house_gmapping", "turtlebot3_neonavigation/turtlebot3_house.yaml", (0.0, 0.0)),
]


@pytest.mark.parametrize(("ref_name", "rel", "spawn"), REFERENCE)
def test_reference_maps_match_recorded_counts(ref_name: str, rel: str, spawn: tuple) -> None:
    if not SHARED.is_dir():
        pytest.skip("../shared/maps-source is absent")
    figures = json.loads((SHARED / "grids" / "reference_figures.json").read_text())
    entry = next(m for m in figures if m["map"] == ref_name)
    for tile in entry["tiles"]:
        cell = float(tile["cell_m"])
        g = load_map(SHARED / rel, cell_size=cell) if spawn == (0.0, 0.0) else None
        if g is None or g.world_to_cell(*spawn) != g.dock:
            # The spawn is free: it is the dock. Else the loader's nearest-free rule applies.
            try:
                g = load_map(SHARED / rel, cell_size=cell, dock_xy=spawn)
            except MapError:
                g = load_map(SHARED / rel, cell_size=cell)
        assert (g.rows, g.cols) == tuple(tile["grid_rows"] for _ in (0,)) + (tile["grid_cols"],)
        assert list(g.dock) == tile["start"], (ref_name, cell)
        assert g.reachable_count == tile["lcc_cells"], (ref_name, cell)
