"""The cable detectors: a thin ridge ahead that is not a threshold, and a loaded brush roll.

`CableDetector` is the pre-emptive one: it reads the forward floor array through the shared
`RidgeSensor` and fires on a ridge judged a cable (kinked, off a doorway's line, or away from
the map's doorways), once the route is about to go onto the cells its sensed points fall in. A
cable met head on runs out of the array's view, so the cells reported go on along its sensed
line past each end the array could not see beyond, until the map's floor ends (`CABLE_EXTENT_M`
at most): a responder given only the cells in view pushed the cable along its own length and
ran onto the rest of it. `BrushLoadDetector` is the reactive one, what
a vacuum without a floor array has: the brush motor's load jumping over a threshold and staying
there means something is wound into the roll; it reports the cells under the robot's front
half, where the roll is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.geometry import ROBOT_RADIUS_M
from app.maps import Cell, GridMap, cells_along
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.ridge_reports import (
    ROUTE_LOOKAHEAD_CELLS,
    FiredTracks,
    on_route,
    ridge_detection,
)
from app.pipeline.detection.ridges import (
    RidgeLine,
    RidgeSensor,
    RidgeTrack,
    RidgeVerdict,
)
from app.pipeline.robot_io import BODY_ORIGIN_HEIGHT_M, FloorScan

BRUSH_JAM_LOAD = 0.5
"""Brush load (1 = the roll's rated stall) above which it counts as caught. A free roll on
hard floor or carpet runs well under half its stall load; a cable drawn in drives it towards
stall. To be calibrated on the simulator's brush model."""

BRUSH_JAM_HOLD_S = 0.25
"""How long the load must stay above `BRUSH_JAM_LOAD`: a rug edge or a crumb spikes it for a
tick or two, a tangle holds it."""

BRUSH_CENTRE_X_M = 0.065
"""Where the brush roll sits ahead of the body origin (the vacuum model's brush box centre,
app/sim/robot.py): the cells from here to the front edge are where a caught cable lies."""


CABLE_EXTENT_M = 2.0
"""How far a sensed cable is assumed to go on along its line beyond each end the array could
not see beyond (the bundled scenarios' cables run up to 3.8 m). Measured on small_house: 4 m
made a 17-cell sweep for a 6-cell cable that stalled before it ended; 2 m an 11-cell one that
pushed it to the wall. The floor's end (a wall, furniture) stops it sooner."""

VIEW_BEYOND_M = 0.02
"""A sensed end counts as the cable's end only when the floor this far beyond it (more than the
12 mm ray spacing) lies inside the array's view, at least `VIEW_MARGIN_M` inside its edges,
and the array's rows run along the cable (within `VIEW_ACROSS_TOL_RAD`): then a row that saw
the cable also saw bare floor past its end. A cable met at a slant crosses each row in one
spot, so its sensed ends say nothing about where it ends."""

VIEW_MARGIN_M = 0.01

VIEW_ACROSS_TOL_RAD = math.radians(25.0)


def fan_footprint(
    scan: FloorScan, body_height_m: float = BODY_ORIGIN_HEIGHT_M
) -> tuple[float, float, float]:
    """Where the array's rays land on a flat floor, body frame: (nearest x, farthest x, largest
    |y|)."""
    down = -scan.directions[:, 2]
    t = (scan.origins[:, 2] + body_height_m) / np.where(down > 1e-6, down, np.nan)
    x = scan.origins[:, 0] + t * scan.directions[:, 0]
    y = scan.origins[:, 1] + t * scan.directions[:, 1]
    return float(np.nanmin(x)), float(np.nanmax(x)), float(np.nanmax(np.abs(y)))


def extended_cells(grid: GridMap, track: RidgeTrack, obs: Observation) -> tuple[Cell, ...]:
    """The cells a judged cable lies in: the sensed points', plus its line carried on past each
    end the array could not see beyond, over floor cells, up to `CABLE_EXTENT_M`."""
    pts = track.points[:, :2]
    cells = {grid.world_to_cell(float(x), float(y)) for x, y in pts}
    line = track.line
    if line is None and len(pts) >= 2:
        line = RidgeLine.fit(pts)
    # A kinked ridge has no one line to carry on along.
    if line is not None and line.straight() and obs.floor_scan is not None:
        centre = np.array(line.centre)
        u = np.array(line.direction)
        along = (pts - centre) @ u
        near, far, half = fan_footprint(obs.floor_scan)
        c, s = math.cos(obs.pose.yaw), math.sin(obs.pose.yaw)
        step = grid.cell_size / 4
        across = abs(math.sin(line.yaw - obs.pose.yaw)) >= math.cos(VIEW_ACROSS_TOL_RAD)
        for sign, end in ((-1.0, along.min()), (1.0, along.max())):
            tip = centre + end * u
            bx, by = tip + sign * VIEW_BEYOND_M * u - np.array([obs.pose.x, obs.pose.y])
            fx, fy = bx * c + by * s, -bx * s + by * c
            m = VIEW_MARGIN_M
            if across and near + m <= fx <= far - m and abs(fy) <= half - m:
                continue  # the array sees bare floor beyond this end: the cable stops there
            for k in range(1, int(CABLE_EXTENT_M / step) + 1):
                x, y = tip + sign * k * step * u
                cell = grid.world_to_cell(float(x), float(y))
                if not grid.is_reachable(cell):
                    break
                cells.add(cell)
    return tuple(sorted(c for c in cells if grid.in_bounds(c)))


@dataclass
class CableDetector:
    """Fires once per ridge the shared sensor judges a cable (Cause.CABLE), as soon as the
    route is about to go onto the cells it was sensed in (see `on_route`; `route_lookahead`
    None reports every cable seen)."""

    ridges: RidgeSensor
    route_lookahead: int | None = ROUTE_LOOKAHEAD_CELLS
    cause: Cause = field(default=Cause.CABLE, init=False)
    _fired: FiredTracks = field(default_factory=FiredTracks, init=False, repr=False)

    def detect(self, obs: Observation) -> Detection | None:
        tracks = self.ridges.update(obs)
        # One detection per cable while a reported track of it is live: a cable seen in pieces
        # (kinks, the array's rows) makes tracks that share cells.
        reported: set[Cell] = set()
        for track in self._fired.reported(tracks):
            reported |= set(self.ridges.cells_of(track.points))
        for track in self._fired.pending(tracks, RidgeVerdict.CABLE, obs.sim_time):
            cells = self.ridges.cells_of(track.points)
            if reported & set(cells):
                self._fired.mark(track)
                continue
            if not on_route(obs, frozenset(cells), self.route_lookahead):
                continue
            self._fired.mark(track)
            cells = extended_cells(self.ridges.grid, track, obs)
            return ridge_detection(self.cause, cells, track, obs)
        return None

    def reset(self) -> None:
        self.ridges.reset()
        self._fired = FiredTracks()


@dataclass
class BrushLoadDetector:
    """Brush load above `jam_load` for `hold_s` (Cause.CABLE): something is in the roll.

    Fires once per episode; re-arms when the load is back under `jam_load`.

    Args:
        grid: the robot's map, for the cells under the robot's front.
    """

    grid: GridMap
    jam_load: float = BRUSH_JAM_LOAD
    hold_s: float = BRUSH_JAM_HOLD_S
    cause: Cause = field(default=Cause.CABLE, init=False)
    _armed: bool = field(default=True, init=False, repr=False)
    _over_since: float | None = field(default=None, init=False, repr=False)

    def detect(self, obs: Observation) -> Detection | None:
        loads = obs.motor_loads
        if loads is None:
            raise ValueError(
                "the brush-load detector needs the motor loads: read the observation with "
                "Observation.read(..., sensing=True)"
            )
        if loads.brush_load <= self.jam_load:
            self._over_since = None
            self._armed = True
            return None
        if self._over_since is None:
            self._over_since = obs.sim_time
        held = obs.sim_time - self._over_since
        if not self._armed or held < self.hold_s - 1e-9:
            return None
        self._armed = False
        return Detection(
            cause=self.cause,
            cells=self.front_cells(obs),
            evidence={
                "rule": "brush_load",
                "brush_load": round(loads.brush_load, 3),
                "jam_load": self.jam_load,
                "held_s": round(held, 3),
            },
            sim_time=obs.sim_time,
            tick=obs.tick,
            robot_cell=obs.cell,
        )

    def front_cells(self, obs: Observation) -> tuple[Cell, ...]:
        """The cells under the robot's front half, from the brush roll to the front edge."""
        c, s = math.cos(obs.pose.yaw), math.sin(obs.pose.yaw)
        line = np.array(
            [(obs.pose.x + d * c, obs.pose.y + d * s) for d in (BRUSH_CENTRE_X_M, ROBOT_RADIUS_M)]
        )
        return tuple(sorted(cells_along(self.grid, line)))

    def reset(self) -> None:
        self._armed = True
        self._over_since = None
