"""Where the evaluation puts its anomalies on a map, as the dissertation's Figure 5.1 does.

Three rules, all pure (a map and the path the robot drove in, placements out):

- a **threshold** in a real doorway the route crosses: the one it crosses at the shallowest
  angle (a shallow crossing is what strands the robot), and the placement says when every door
  is met square on, since then a threshold cannot strand the robot;
- a **6-cell cable** laid from a cell of the route into open floor the route has not cleaned
  yet, perpendicular to the route's direction there, so the robot meets it head on;
- a **flip** shortly after the start;
- an **extra case** (a box, a cliff: `--extra-cases`) where its kind would put it ahead on the
  route, 8 or more cells from the dock.

The path comes from the no-anomaly run with the pipeline off (the first row of each map's
matrix): it is what the follower really drives, corner cutting included, so the approach angles
are measured rather than guessed. A seeded `random.Random` picks among the candidates that fit
a rule (the jitter of `--repeat`); with `rng=None` the first candidate is taken.
"""

from __future__ import annotations

import itertools
import math
import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from app.anomalies.doorway import threshold_strip
from app.maps import Cell, Doorway, GridMap, find_doorways

CABLE_CELLS = 6
"""The dissertation's cable spans 6 cells."""
FLIP_AT_S = 30.0
"""'Shortly after the start': sim seconds."""
FLIP_JITTER_S = 15.0
"""A jittered flip falls up to this much later."""
STRANDS_BELOW_DEG = 56.0
"""The calibrated threshold strands the robot below about 56-60 degrees (docs/simulation.md)."""
CABLE_DOCK_CLEARANCE = 4
"""Cable cells stay this many cells (Manhattan) from the dock."""
CABLE_SKIP_FRACTION = 0.1
"""The cable is laid after this fraction of the route, away from the start and the flip."""

Point = tuple[float, float]


@dataclass(frozen=True)
class Crossing:
    """The robot's centre crossing a doorway's threshold line."""

    door: Doorway
    angle_deg: float
    """Between the track and the strip: 90 is perpendicular."""
    index: int
    """Index into the path where it crossed."""


@dataclass(frozen=True)
class AnomalyPlacement:
    """One anomaly as a scenario object, and why it is there."""

    anomaly: dict
    reason: str


@dataclass(frozen=True)
class MapPlacements:
    """The three placements of one map (any may be None with a reason it could not be made)."""

    doorway: AnomalyPlacement | None
    cable: AnomalyPlacement | None
    flip: AnomalyPlacement
    doorway_note: str = ""
    """Set when the route meets every doorway square on (no shallow crossing to place on)."""
    missing: tuple[str, ...] = ()
    """Why a placement could not be made, one sentence each."""
    extras: Mapping[str, AnomalyPlacement | None] = field(default_factory=dict)
    """The extra cases' placements, by anomaly kind (None: could not be placed)."""

    def _parts(self, anomaly: str) -> list[AnomalyPlacement | None]:
        table = {
            "none": [],
            "flip": [self.flip],
            "doorway": [self.doorway],
            "cable": [self.cable],
            "mixture": [self.flip, self.doorway, self.cable],
        }
        return table[anomaly] if anomaly in table else [self.extras.get(anomaly)]

    def for_anomaly(self, anomaly: str) -> list[dict] | None:
        """The scenario anomalies of a matrix column, or None when one is missing."""
        parts = self._parts(anomaly)
        if any(p is None for p in parts):
            return None
        return [p.anomaly for p in parts if p is not None]

    def reasons(self, anomaly: str) -> str:
        return "; ".join(p.reason for p in self._parts(anomaly) if p is not None)


def strip_crossings(grid: GridMap, path: Sequence[Point]) -> list[Crossing]:
    """Each time the path crossed a doorway's threshold line, in path order."""
    out = []
    for door in find_doorways(grid):
        strip = threshold_strip(grid, door)
        ux, uy = math.cos(strip.yaw), math.sin(strip.yaw)
        nx, ny = -uy, ux
        for i, ((x0, y0), (x1, y1)) in enumerate(zip(path, path[1:], strict=False)):
            s0 = (x0 - strip.x) * nx + (y0 - strip.y) * ny
            s1 = (x1 - strip.x) * nx + (y1 - strip.y) * ny
            if s0 == s1 or (s0 > 0) == (s1 > 0):
                continue
            t = s0 / (s0 - s1)
            px, py = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
            if abs((px - strip.x) * ux + (py - strip.y) * uy) > strip.length / 2:
                continue
            dx, dy = x1 - x0, y1 - y0
            off_normal = math.degrees(
                math.acos(min(1.0, abs(dx * nx + dy * ny) / math.hypot(dx, dy)))
            )
            out.append(Crossing(door, round(90 - off_normal, 1), i))
    return sorted(out, key=lambda c: c.index)


def route_cells(grid: GridMap, path: Sequence[Point]) -> list[Cell]:
    """The cells the path passed through, in order, consecutive repeats dropped."""
    cells: list[Cell] = []
    for x, y in path:
        cell = grid.world_to_cell(x, y)
        if not cells or cells[-1] != cell:
            cells.append(cell)
    return cells


def place_threshold(
    grid: GridMap, path: Sequence[Point], rng: random.Random | None = None
) -> tuple[AnomalyPlacement | None, str]:
    """A threshold in the doorway the path crosses at the shallowest angle (with `rng`: any
    doorway it crosses below `STRANDS_BELOW_DEG`), and a note when none is crossed shallowly."""
    first: dict[tuple[Cell, ...], Crossing] = {}
    shallowest: dict[tuple[Cell, ...], Crossing] = {}
    for crossing in strip_crossings(grid, path):
        if grid.dock in crossing.door.cells:
            continue
        key = crossing.door.cells
        first.setdefault(key, crossing)
        if key not in shallowest or crossing.angle_deg < shallowest[key].angle_deg:
            shallowest[key] = crossing
    if not shallowest:
        return None, "the route crosses no doorway"
    ranked = sorted(shallowest.values(), key=lambda c: c.angle_deg)
    shallow = [c for c in ranked if c.angle_deg < STRANDS_BELOW_DEG]
    note = ""
    if shallow:
        chosen = rng.choice(shallow) if rng is not None else shallow[0]
    else:
        chosen = rng.choice(ranked) if rng is not None else ranked[0]
        note = (
            f"the route meets every door near square on (shallowest {ranked[0].angle_deg:.0f} "
            f"deg, strands below {STRANDS_BELOW_DEG:.0f})"
        )
    cell = chosen.door.cells[0]
    reason = (
        f"threshold in the doorway at {list(cell)}, crossed at {chosen.angle_deg:.0f} deg "
        f"({'shallow' if chosen.angle_deg < STRANDS_BELOW_DEG else 'square on'})"
    )
    return AnomalyPlacement({"type": "doorway", "cell": list(cell)}, reason), note


def place_cable(
    grid: GridMap, path: Sequence[Point], rng: random.Random | None = None
) -> AnomalyPlacement | None:
    """A 6-cell cable from a route cell into open floor not yet cleaned, across the route."""
    candidates = cable_candidates(grid, route_cells(grid, path))
    if not candidates:
        return None
    cells, index = rng.choice(candidates[:20]) if rng is not None else candidates[0]
    reason = (
        f"{len(cells)}-cell cable from {list(cells[0])} to {list(cells[-1])} into open floor, "
        f"across the route at its cell {index}"
    )
    return AnomalyPlacement({"type": "cable", "cells": [list(c) for c in cells]}, reason)


def cable_candidates(grid: GridMap, route: Sequence[Cell]) -> list[tuple[list[Cell], int]]:
    """Every cable `place_cable` may lay, in route order: (cells, route index)."""
    doors = {c for d in find_doorways(grid) for c in d.cells}
    seen: set[Cell] = set(route[: max(1, int(len(route) * CABLE_SKIP_FRACTION))])
    out = []
    for i in range(len(seen), len(route) - 1):
        prev, cell, nxt = route[i - 1], route[i], route[i + 1]
        along = (cell[0] - prev[0], cell[1] - prev[1])
        seen.add(prev)
        if along != (nxt[0] - cell[0], nxt[1] - cell[1]) or abs(along[0]) + abs(along[1]) != 1:
            continue  # a corner: the cable would be met at an angle
        for sign in (1, -1):
            across = (sign * along[1], sign * along[0])
            cells = [(cell[0] + k * across[0], cell[1] + k * across[1]) for k in range(CABLE_CELLS)]

            fresh = not any(x in seen for x in cells[1:])
            if fresh and all(_open_floor(grid, x, along, doors) for x in cells):
                out.append((cells, i))
    return out


def _open_floor(grid: GridMap, cell: Cell, along: Cell, doors: set[Cell]) -> bool:
    """Free floor with free cells before and after it along the route, not in a doorway and
    clear of the dock."""
    r, c = cell
    dr, dc = grid.dock
    return (
        grid.is_reachable(cell)
        and grid.is_reachable((r + along[0], c + along[1]))
        and grid.is_reachable((r - along[0], c - along[1]))
        and cell not in doors
        and abs(r - dr) + abs(c - dc) >= CABLE_DOCK_CLEARANCE
    )


def open_floor_cable(grid: GridMap) -> list[list[int]]:
    """Six cells in a vertical line of open floor (free on both sides), away from the dock:
    a cable placed from the map alone, for benchmarks that have no driven path."""
    doors = {c for d in find_doorways(grid) for c in d.cells}
    dr, dc = grid.dock
    for r0 in range(grid.rows - CABLE_CELLS):
        for c in range(1, grid.cols - 1):
            cells = [(r0 + k, c) for k in range(CABLE_CELLS)]
            if abs(r0 + CABLE_CELLS // 2 - dr) + abs(c - dc) < CABLE_CELLS:
                continue
            if all(
                grid.is_reachable(x)
                and grid.is_reachable((x[0], x[1] - 1))
                and grid.is_reachable((x[0], x[1] + 1))
                and x not in doors
                for x in cells
            ):
                return [list(x) for x in cells]
    raise ValueError(f"{grid.name}: no open floor for a {CABLE_CELLS}-cell cable")


def place_flip(rng: random.Random | None = None) -> AnomalyPlacement:
    at_s = FLIP_AT_S + (round(rng.uniform(0, FLIP_JITTER_S), 1) if rng is not None else 0.0)
    return AnomalyPlacement({"type": "flip", "at_s": at_s}, f"flip at {at_s:.0f} s")


EXTRA_FIRST_CELL = 8
"""An extra case's anomaly goes on the route at least this many cells from the dock, clear of
the start (as `bench/recovery.py` places its box)."""


def place_extra(
    grid: GridMap, route: Sequence[Cell], kind_name: str, rng: random.Random | None = None
) -> AnomalyPlacement | None:
    """An anomaly of an extra case on the no-anomaly run's route: the kind's own choice of
    place ahead on the route (`route_candidates`), from `EXTRA_FIRST_CELL` cells along; a
    later repeat takes one of the first five at random. None when the kind finds none."""
    from app.anomalies import ANOMALY_KINDS, KindContext, PlacementError

    ctx = KindContext(grid, tuple(find_doorways(grid)))
    kind = ANOMALY_KINDS[kind_name]
    ahead = list(route[EXTRA_FIRST_CELL:])
    dock = grid.dock
    try:
        # Not beside the dock: the robot starts there, and nothing may be built under it.
        candidates = list(
            itertools.islice(
                (
                    c
                    for c in kind.route_candidates(ctx, ahead)
                    if max(abs(r - d) for r, d in zip(c.cells[0], dock, strict=True)) > 1
                ),
                5,
            )
        )
    except PlacementError:
        return None
    if not candidates:
        return None
    chosen = rng.choice(candidates) if rng is not None else candidates[0]
    return AnomalyPlacement(kind.to_dict(chosen.entry), chosen.reason)


def place_all(
    grid: GridMap,
    path: Sequence[Point],
    rng: random.Random | None = None,
    extras: Sequence[str] = (),
) -> MapPlacements:
    """The map's three placements from the path of its no-anomaly run, and those of `extras`."""
    doorway, note = place_threshold(grid, path, rng)
    cable = place_cable(grid, path, rng)
    missing = []
    if doorway is None:
        missing.append(f"doorway: {note}")
        note = ""
    if cable is None:
        missing.append("cable: no 6 cells of open floor across the route")
    placed, gaps = place_extras(grid, path, extras, rng)
    return MapPlacements(doorway, cable, place_flip(rng), note, (*missing, *gaps), placed)


def place_extras(
    grid: GridMap, path: Sequence[Point], extras: Sequence[str], rng: random.Random | None = None
) -> tuple[dict[str, AnomalyPlacement | None], tuple[str, ...]]:
    """Each extra case placed on the path's route, and a sentence for each that found none."""
    route = route_cells(grid, path)
    placed = {name: place_extra(grid, route, name, rng) for name in extras}
    gaps = tuple(f"{name}: no place for it on the route" for name, p in placed.items() if not p)
    return placed, gaps


def placements_from_dict(data: dict) -> MapPlacements:
    """Hand-chosen placements (a `scenarios.json` beside a bundled map): {"doorway": {...},
    "cable": {...}, "flip": {...}}, each an anomaly object with an optional "reason"."""

    def one(key: str) -> AnomalyPlacement | None:
        value = data.get(key)
        if value is None:
            return None
        anomaly = {k: v for k, v in value.items() if k != "reason"}
        return AnomalyPlacement(anomaly, value.get("reason", f"{key} chosen by hand"))

    flip = one("flip") or place_flip()
    return MapPlacements(one("doorway"), one("cable"), flip, data.get("doorway_note", ""))
