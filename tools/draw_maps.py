"""Draw the bundled maps (maps/<name>/map.pgm + map.yaml).

The team authors its own maps rather than copying the reference worlds: each is drawn here on a
0.05 m pixel grid, with walls three pixels thick centred in a 7-pixel (0.35 m) tile so that the
cell grid at the default cell size is clean, and door openings of 0.8 m (two cells plus a pixel
each side). Pixel values follow ROS maps: 254 free, 0 occupied, 205 unknown (outside the house and
furniture interiors, as a real SLAM map shows them).

    python tools/draw_maps.py        # rewrites maps/*/map.pgm and map.yaml
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

RES = 0.05
T = 7  # pixels per tile at 0.35 m
FREE, WALL, UNKNOWN = 254, 0, 205
MAPS = Path(__file__).resolve().parent.parent / "maps"


class Canvas:
    """A map image addressed in tiles (row, col) of the default cell size, row 0 at the top."""

    def __init__(self, tile_rows: int, tile_cols: int) -> None:
        # One tile of unknown margin on every side.
        self.img = np.full(((tile_rows + 2) * T, (tile_cols + 2) * T), UNKNOWN, dtype=np.uint8)

    def _px(self, tr: float) -> int:
        return int(round((tr + 1) * T))

    def floor(self, r0: int, c0: int, r1: int, c1: int) -> None:
        """Free floor over tiles r0..r1, c0..c1 (inclusive), walls included in the rectangle."""
        self.img[self._px(r0) : self._px(r1 + 1), self._px(c0) : self._px(c1 + 1)] = FREE

    def hwall(self, r: int, c0: int, c1: int, doors: tuple[int, ...] = (), width: int = 2) -> None:
        """Wall along tile row r from tile c0 to c1; a door opening `width` tiles from each c."""
        y = self._px(r) + 2
        self.img[y : y + 3, self._px(c0) + 2 : self._px(c1) + 5] = WALL
        for c in doors:
            self.img[y : y + 3, self._px(c) - 1 : self._px(c + width) + 1] = FREE

    def vwall(self, c: int, r0: int, r1: int, doors: tuple[int, ...] = (), width: int = 2) -> None:
        """Wall along tile column c from tile r0 to r1; a door opening `width` tiles from each r."""
        x = self._px(c) + 2
        self.img[self._px(r0) + 2 : self._px(r1) + 5, x : x + 3] = WALL
        for r in doors:
            self.img[self._px(r) - 1 : self._px(r + width) + 1, x : x + 3] = FREE

    def block(self, y0: float, x0: float, y1: float, x1: float) -> None:
        """Furniture in tile units (fractions allowed): black outline, unknown interior."""
        a, b, c, d = self._px(y0), self._px(x0), self._px(y1), self._px(x1)
        self.img[a:c, b:d] = WALL
        if c - a > 4 and d - b > 4:
            self.img[a + 2 : c - 2, b + 2 : d - 2] = UNKNOWN

    def tile_to_world(self, r: int, c: int) -> tuple[float, float]:
        """World (x, y) of a tile's centre with the ROS origin at (0, 0)."""
        h = self.img.shape[0]
        return ((c + 1) * T * RES + T * RES / 2, (h - (r + 1) * T - T / 2) * RES)


def custom_house() -> tuple[Canvas, tuple[int, int]]:
    """About 9 x 7 m, five rooms, few obstacles."""
    cv = Canvas(21, 27)
    cv.floor(0, 0, 20, 26)
    cv.hwall(0, 0, 26)
    cv.hwall(20, 0, 26)
    cv.vwall(0, 0, 20)
    cv.vwall(26, 0, 20)
    cv.hwall(10, 0, 26, doors=(5, 19))
    cv.vwall(13, 0, 10, doors=(4,))
    cv.vwall(10, 10, 20, doors=(14,))
    cv.vwall(18, 10, 20, doors=(16,))
    cv.block(3, 5, 5, 8)  # table, top-left room
    cv.block(1, 22, 3, 25)  # cabinet against the top-right wall
    cv.block(17, 13, 19, 15)  # armchair
    return cv, (17, 3)


def small_house() -> tuple[Canvas, tuple[int, int]]:
    """About 12 x 9 m, furnished: bedrooms with beds, living room with sofa and table, kitchen."""
    cv = Canvas(27, 35)
    cv.floor(0, 0, 26, 34)
    cv.hwall(0, 0, 34)
    cv.hwall(26, 0, 34)
    cv.vwall(0, 0, 26)
    cv.vwall(34, 0, 26)
    # Bedrooms along the top, living room and kitchen below.
    cv.hwall(11, 0, 34, doors=(6, 17, 28))
    cv.vwall(12, 0, 11)
    cv.vwall(23, 0, 11, doors=(3,))
    # Kitchen to living room: an open-plan arch of 1.15 m (three cells), wider than the doors.
    cv.vwall(20, 11, 26, doors=(18,), width=3)
    # Bedroom 1: double bed against the top wall, bedside table, wardrobe.
    cv.block(1, 3, 6, 8)
    cv.block(1, 8.2, 2, 9.2)
    cv.block(8, 1, 10, 2)
    # Bedroom 2: single bed and desk.
    cv.block(1, 13, 6, 16)
    cv.block(1, 19, 3, 22)
    # Bathroom-ish room: bath and cabinet.
    cv.block(1, 30, 4, 33)
    cv.block(8, 31, 10, 33)
    # Living room: sofa, coffee table, dining table with space around, shelf.
    cv.block(21, 2, 23, 8)
    cv.block(17.5, 3.5, 19, 6.5)
    cv.block(14, 12, 17, 16)
    cv.block(25, 10, 25.6, 18)
    # Kitchen: counters along the walls and an island.
    cv.block(24.4, 21, 25.6, 33)
    cv.block(13, 32.4, 22, 33.6)
    cv.block(17, 25, 19, 29)
    return cv, (24, 3)


def bookstore() -> tuple[Canvas, tuple[int, int]]:
    """About 14 x 12 m: rows of shelves with narrow aisles, a counter and a back office."""
    cv = Canvas(35, 41)
    cv.floor(0, 0, 34, 40)
    cv.hwall(0, 0, 40)
    cv.hwall(34, 0, 40)
    cv.vwall(0, 0, 34)
    cv.vwall(40, 0, 34)
    # Back office and store room along the top, joined to the shop by doors.
    cv.hwall(8, 0, 40, doors=(5, 33))
    cv.vwall(20, 0, 8, doors=(3,))
    cv.block(1, 2, 3, 8)
    cv.block(1, 24, 2, 38)
    # Shop floor: four blocks of shelf rows, aisles two cells (0.7 m) wide.
    for col0 in (3, 12, 22, 31):
        for k in range(4):
            r = 11 + 3 * k
            cv.block(r, col0, r + 1, col0 + 6)
    # Wall shelves along the left and right walls, leaving the aisle ends open.
    cv.block(11, 1, 22, 1.8)
    cv.block(11, 39.2, 22, 40)
    # Counter and reading table near the entrance.
    cv.block(27, 4, 28, 12)
    cv.block(27, 26, 30, 30)
    return cv, (32, 20)


def write(name: str, cv: Canvas, dock: tuple[int, int]) -> None:
    out = MAPS / name
    out.mkdir(parents=True, exist_ok=True)
    h, w = cv.img.shape
    with open(out / "map.pgm", "wb") as f:
        f.write(f"P5\n# {name}, drawn by tools/draw_maps.py\n{w} {h}\n255\n".encode())
        f.write(cv.img.tobytes())
    x, y = cv.tile_to_world(*dock)
    (out / "map.yaml").write_text(
        f"image: map.pgm\nmode: trinary\nresolution: {RES}\norigin: [0.0, 0.0, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
        f"cell_size: 0.35\ndock: [{x:.3f}, {y:.3f}]\n"
    )


if __name__ == "__main__":
    for fn in (custom_house, small_house, bookstore):
        canvas, dock_tile = fn()
        write(fn.__name__, canvas, dock_tile)
        print(fn.__name__, canvas.img.shape)
