"""The threshold detector: a straight ridge ahead that lies across a doorway of the robot's map.

It reads the forward floor array through the shared `RidgeSensor` and fires when a ridge is
judged a threshold: a straight line across one of the doorways `find_doorways` finds on the
robot's own map. The map, not the simulator's anomaly list, is what says where doors are: a
straight cable and a threshold read alike, and the array (0.35 m wide) never spans a whole
0.7-0.9 m opening to see both jambs. It reports the doorway's cells, before the robot reaches
the ridge, with the line it saw as evidence.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from app.maps import GridMap
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.ridges import FiredTracks, RidgeSensor, RidgeVerdict, ridge_evidence


@dataclass
class ThresholdDetector:
    """Fires once per ridge the shared sensor judges a threshold (Cause.DOORWAY_BOUNDARY).

    `distance_ahead_m` in the evidence is how far the ridge's nearest sensed point lies ahead
    of the bumper when it fired; `line_distance_m` how far the line is from the body centre.
    """

    ridges: RidgeSensor
    cause: Cause = field(default=Cause.DOORWAY_BOUNDARY, init=False)
    _fired: FiredTracks = field(default_factory=lambda: FiredTracks(), init=False, repr=False)

    @classmethod
    def for_grid(cls, grid: GridMap) -> ThresholdDetector:
        return cls(RidgeSensor(grid))

    def detect(self, obs: Observation) -> Detection | None:
        track = self._fired.first_new(self.ridges.update(obs), RidgeVerdict.THRESHOLD)
        if track is None or track.doorway is None:
            return None
        return Detection(
            cause=self.cause,
            cells=tuple(sorted(track.doorway.cells)),
            evidence=ridge_evidence(track, obs),
            sim_time=obs.sim_time,
            tick=obs.tick,
            robot_cell=obs.cell,
        )

    def reset(self) -> None:
        self.ridges.reset()
        self._fired = FiredTracks()
