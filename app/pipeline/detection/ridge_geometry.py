"""Ridge geometry: the straight line fitted to a ridge's points, and where a doorway's opening
lies in the world. Pure numpy on world points; `RidgeSensor` (ridges.py) judges with them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.maps import Doorway, GridMap

LINE_RMS_MAX_M = 0.012
"""A track is a straight line when its points' RMS distance from the fitted line is at most this
(the rays hit a ridge's near flank, a band about 2 cm wide)..."""

LINE_MAX_DEV_M = 0.040
"""...and no point lies farther than this from it (a kinked cable bends away by more)."""

LINE_MIN_POINTS = 4
"""Fewer points than this do not make a line."""

LINE_MAX_BEND_RAD = math.radians(25.0)
"""...and its two halves bend by at most this (a cable whose legs meet at less than this passes
for straight). Chosen on the kinematic fake, above what range noise bends a threshold's halves
by; to be calibrated on the simulator."""

BEND_MIN_POINTS = 3
"""Each half of a line needs this many points for its bend to be measured..."""

BEND_MIN_HALF_M = 0.07
"""...and to span this far along it: shorter halves' directions are lost in the ridge's own
width and the range noise."""

DOOR_BAND_MARGIN_M = 0.02
"""How far outside the wall's thickness a threshold's sensed points may lie: a threshold sits
under the door leaf, in the wall's line, and the rays hit its near flank up to 3 cm out (the
sim's is 6 cm wide at the base); a cable on a doorway's far side lies beyond."""


@dataclass(frozen=True)
class DoorOpening:
    """Where a doorway's opening lies in the world: between its jambs, across the wall's
    thickness, measured in the map's pixel layer."""

    doorway: Doorway
    centre: tuple[float, float]
    along: tuple[float, float]
    """Unit vector along the wall (jamb to jamb)."""
    half_length_m: float
    half_thickness_m: float

    @property
    def yaw(self) -> float:
        return math.atan2(self.along[1], self.along[0])

    def holds(self, xy: np.ndarray, margin_m: float = DOOR_BAND_MARGIN_M) -> np.ndarray:
        """bool (M,): the world points lie in the opening, grown by `margin_m` across it."""
        rel = np.asarray(xy, dtype=float).reshape(-1, 2) - np.array(self.centre)
        ux, uy = self.along
        along = rel @ np.array([ux, uy])
        across = rel @ np.array([-uy, ux])
        return (np.abs(along) <= self.half_length_m) & (
            np.abs(across) <= self.half_thickness_m + margin_m
        )

    @classmethod
    def of(cls, grid: GridMap, door: Doorway) -> DoorOpening | None:
        """The opening of `door`: where the free run through its middle is narrowest (the
        wall's thickness), from the cell before the door to the cell after it; None if the
        pixel layer shows no opening there."""
        n, res = grid.tile_px, grid.resolution
        rows = [r for r, _ in door.cells]
        cols = [c for _, c in door.cells]
        vertical = door.passage == "vertical"
        # Work in (across, along) pixel indices: rows and columns for a vertical passage (the
        # wall runs left-right), transposed for a horizontal one.
        free = grid.pixel_free if vertical else grid.pixel_free.T
        across_cells, along_cells = (rows, cols) if vertical else (cols, rows)
        lo_a = max((min(across_cells) - 1) * n, 0)
        hi_a = min((max(across_cells) + 2) * n, free.shape[0])
        middle = (min(along_cells) * n + (max(along_cells) + 1) * n) // 2
        runs: list[tuple[int, int, int]] = []
        for a in range(lo_a, hi_a):
            line = free[a]
            if not line[middle]:
                continue
            walls_before = np.flatnonzero(~line[:middle])
            walls_after = np.flatnonzero(~line[middle:])
            start = int(walls_before[-1]) + 1 if walls_before.size else 0
            stop = middle + int(walls_after[0]) if walls_after.size else len(line)
            runs.append((a, start, stop))
        if not runs:
            return None
        narrowest = min(stop - start for _, start, stop in runs)
        band = [(a, start, stop) for a, start, stop in runs if stop - start == narrowest]
        a0, a1 = band[0][0], band[-1][0] + 1
        start, stop = band[len(band) // 2][1:]
        along_mid, across_mid = (start + stop) / 2 * res, (a0 + a1) / 2 * res
        ox, oy = grid.origin
        top = oy + grid.image_height_px * res
        if vertical:
            centre, along = (ox + along_mid, top - across_mid), (1.0, 0.0)
        else:
            centre, along = (ox + across_mid, top - along_mid), (0.0, 1.0)
        return cls(
            doorway=door,
            centre=centre,
            along=along,
            half_length_m=(stop - start) * res / 2,
            half_thickness_m=(a1 - a0) * res / 2,
        )


@dataclass(frozen=True)
class RidgeLine:
    """A straight-line fit to a ridge's points in the world (x, y)."""

    centre: tuple[float, float]
    direction: tuple[float, float]
    """Unit vector along the line."""
    length_m: float
    """Extent of the points along the line."""
    rms_m: float
    max_dev_m: float
    bend_rad: float = 0.0
    """Angle between lines fitted to the points' two halves along the line (0 when either half
    has too few points): a kink shows here long before it shows in the residuals."""

    @property
    def yaw(self) -> float:
        return math.atan2(self.direction[1], self.direction[0])

    def straight(self) -> bool:
        return (
            self.rms_m <= LINE_RMS_MAX_M
            and self.max_dev_m <= LINE_MAX_DEV_M
            and self.bend_rad <= LINE_MAX_BEND_RAD
        )

    @classmethod
    def fit(cls, xy: np.ndarray) -> RidgeLine:
        centre = xy.mean(axis=0)
        rel = xy - centre
        # The principal axis of the points (total least squares, not y on x).
        _, _, vt = np.linalg.svd(rel, full_matrices=False)
        u = vt[0]
        normal = np.array([-u[1], u[0]])
        along = rel @ u
        across = rel @ normal
        middle = float(np.median(along))
        halves = [xy[along < middle], xy[along >= middle]]
        bend = 0.0
        if (
            all(len(h) >= BEND_MIN_POINTS for h in halves)
            and min(middle - along.min(), along.max() - middle) >= BEND_MIN_HALF_M
        ):
            a, b = (_principal_axis(h) for h in halves)
            bend = math.acos(min(1.0, abs(float(a @ b))))
        return cls(
            centre=(float(centre[0]), float(centre[1])),
            direction=(float(u[0]), float(u[1])),
            length_m=float(along.max() - along.min()),
            rms_m=float(np.sqrt(np.mean(across**2))),
            max_dev_m=float(np.abs(across).max()),
            bend_rad=bend,
        )

    def to_dict(self) -> dict[str, float]:
        return {
            "x": round(self.centre[0], 4),
            "y": round(self.centre[1], 4),
            "yaw_deg": round(math.degrees(self.yaw), 1),
            "length_m": round(self.length_m, 3),
            "rms_m": round(self.rms_m, 4),
            "max_dev_m": round(self.max_dev_m, 4),
            "bend_deg": round(math.degrees(self.bend_rad), 1),
        }


def _principal_axis(xy: np.ndarray) -> np.ndarray:
    _, _, vt = np.linalg.svd(xy - xy.mean(axis=0), full_matrices=False)
    return vt[0]


def line_angle(a: float, b: float) -> float:
    """Angle between two undirected lines of yaw a and b, in [0, pi/2]."""
    d = abs((a - b) % math.pi)
    return min(d, math.pi - d)
