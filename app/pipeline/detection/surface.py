"""The surface-change detector: the floor ahead steps up to a low plateau (a rug's edge).

It reads the forward floor array through the shared `RidgeSensor`, which judges a track a
`surface` when, off any doorway, none of its points rise above `SURFACE_MAX_M` (a rug 1 cm
thick reads 10-14 mm; a cable's flank climbs to 19.5 mm by the time it is judged). It reports
the cells the raised points fall in, once the route is about to go onto them
(Cause.SMALL_SURFACE_CHANGE), each track once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.ridge_reports import (
    ROUTE_LOOKAHEAD_CELLS,
    FiredTracks,
    on_route,
    ridge_detection,
)
from app.pipeline.detection.ridges import (
    RidgeSensor,
    RidgeVerdict,
)


@dataclass
class SurfaceChangeDetector:
    """Fires once per track the shared sensor judges a surface change, as soon as the route is
    about to go onto its cells (`route_lookahead` None reports every one seen)."""

    ridges: RidgeSensor
    route_lookahead: int | None = ROUTE_LOOKAHEAD_CELLS
    cause: Cause = field(default=Cause.SMALL_SURFACE_CHANGE, init=False)
    _fired: FiredTracks = field(default_factory=FiredTracks, init=False, repr=False)

    def detect(self, obs: Observation) -> Detection | None:
        tracks = self.ridges.update(obs)
        for track in self._fired.pending(tracks, RidgeVerdict.SURFACE, obs.sim_time):
            cells = self.ridges.cells_of(track.points)
            if not cells:
                self._fired.mark(track)
                continue
            if not on_route(obs, frozenset(cells), self.route_lookahead):
                continue
            self._fired.mark(track)
            return ridge_detection(self.cause, cells, track, obs)
        return None

    def reset(self) -> None:
        self.ridges.reset()
        self._fired = FiredTracks()
