"""The cable detectors: a thin ridge ahead that is not a threshold, and a loaded brush roll.

`CableDetector` is the pre-emptive one: it reads the forward floor array through the shared
`RidgeSensor` and fires on a ridge judged a cable (kinked, off a doorway's line, or away from
the map's doorways), reporting the cells its sensed points fall in, once the route is about to
go onto them. `BrushLoadDetector` is the reactive one, what a vacuum without a floor array has:
the brush motor's load jumping over a threshold and staying there means something is wound into
the roll; it reports the cells under the robot's front half, where the roll is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.geometry import ROBOT_RADIUS_M
from app.maps import Cell, GridMap, cells_along
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.ridges import (
    ROUTE_LOOKAHEAD_CELLS,
    FiredTracks,
    RidgeSensor,
    RidgeVerdict,
    on_route,
    ridge_evidence,
)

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
            return Detection(
                cause=self.cause,
                cells=cells,
                evidence=ridge_evidence(track, obs),
                sim_time=obs.sim_time,
                tick=obs.tick,
                robot_cell=obs.cell,
            )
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
