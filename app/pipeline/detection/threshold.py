"""The threshold detector: a straight ridge ahead that lies across a doorway of the robot's map.

It reads the forward floor array through the shared `RidgeSensor` and fires when a ridge is
judged a threshold: a straight line across one of the doorways `find_doorways` finds on the
robot's own map. The map, not the simulator's anomaly list, is what says where doors are: a
straight cable and a threshold read alike, and the array (0.35 m wide) never spans a whole
0.7-0.9 m opening to see both jambs. It reports the doorway's cells, before the robot reaches
the ridge, with the line it saw as evidence, once the route is about to go through that
doorway: a threshold seen while the route turns away before it is left alone, as the oracle
leaves it.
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
class ThresholdDetector:
    """Fires once per ridge the shared sensor judges a threshold (Cause.DOORWAY_BOUNDARY), as
    soon as the route is about to cross its doorway (see `on_route`; `route_lookahead` None
    reports every threshold seen).

    `distance_ahead_m` in the evidence is how far the ridge's nearest sensed point lies ahead
    of the bumper when it fired; `line_distance_m` how far the line is from the body centre.
    """

    ridges: RidgeSensor
    route_lookahead: int | None = ROUTE_LOOKAHEAD_CELLS
    cause: Cause = field(default=Cause.DOORWAY_BOUNDARY, init=False)
    _fired: FiredTracks = field(default_factory=FiredTracks, init=False, repr=False)

    def detect(self, obs: Observation) -> Detection | None:
        tracks = self.ridges.update(obs)
        # One detection per doorway while any reported track of it is live: met at an angle, a
        # threshold is often seen in pieces that make separate tracks.
        reported = {t.doorway for t in self._fired.reported(tracks)}
        for track in self._fired.pending(tracks, RidgeVerdict.THRESHOLD, obs.sim_time):
            door = track.doorway
            if door is None or door in reported:
                self._fired.mark(track)
                continue
            if not on_route(obs, frozenset(door.cells), self.route_lookahead):
                continue
            self._fired.mark(track)
            return ridge_detection(self.cause, tuple(sorted(door.cells)), track, obs)
        return None

    def reset(self) -> None:
        self.ridges.reset()
        self._fired = FiredTracks()
