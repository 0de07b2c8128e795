"""What the ridge detectors (threshold, cable, surface) share: when a judged track is reported,
and the detection it becomes.

The `RidgeSensor` judges each ridge once; each detector then reports the tracks of its verdict
that are in view, not reported yet and on the robot's route, each once, with what the array saw.
"""

from __future__ import annotations

import math

import numpy as np

from app.maps import Cell
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.ridges import RidgeTrack, RidgeVerdict, distance_ahead

ROUTE_LOOKAHEAD_CELLS = 3
"""A judged ridge is reported once the robot's route is about to go onto it: its cells hold the
robot's cell or one of the next this many planned cells. The oracle looks two cells ahead (the
cell before the anomaly, then the anomaly); the array sees a ridge up to about 0.5 m ahead of
the body centre, a cell and a half, so one more."""


def on_route(obs: Observation, cells: frozenset[Cell], lookahead: int | None) -> bool:
    """Whether the robot's route is about to go onto `cells`.

    True when `lookahead` is None (report whatever is seen), when there is no plan to go by
    (the executor gives none outside coverage), or when the robot's cell or one of its next
    `lookahead` planned cells is one of `cells`. A ridge seen while the route turns away before
    it is not reported (the robot looked at a door it was not going through).
    """
    if lookahead is None or not obs.planned_cells:
        return True
    return obs.cell in cells or any(c in cells for c in obs.planned_cells[:lookahead])


IN_VIEW_S = 0.5
"""A judged ridge is reported only while the array still sees it, within this long (between two
rows of rays a ridge drops out of view for a few sweeps): a route that turns back towards a
ridge seen a while ago waits until it is in view again."""


class FiredTracks:
    """Which judged tracks a detector has reported: each once, as long as it is live."""

    def __init__(self) -> None:
        self._ids: set[int] = set()

    def pending(
        self, tracks: list[RidgeTrack], verdict: RidgeVerdict, now: float
    ) -> list[RidgeTrack]:
        """Live tracks judged `verdict`, in view at `now` and not reported yet, oldest first."""
        self._ids &= {t.track_id for t in tracks}
        return [
            t
            for t in tracks
            if t.verdict is verdict
            and t.track_id not in self._ids
            and now - t.last_seen <= IN_VIEW_S
        ]

    def reported(self, tracks: list[RidgeTrack]) -> list[RidgeTrack]:
        """The live tracks already reported."""
        return [t for t in tracks if t.track_id in self._ids]

    def mark(self, track: RidgeTrack) -> None:
        self._ids.add(track.track_id)


def ridge_detection(
    cause: Cause, cells: tuple[Cell, ...], track: RidgeTrack, obs: Observation
) -> Detection:
    """The detection a ridge detector reports for `track`: its cells, with what was sensed."""
    return Detection(
        cause=cause,
        cells=cells,
        evidence=ridge_evidence(track, obs),
        sim_time=obs.sim_time,
        tick=obs.tick,
        robot_cell=obs.cell,
    )


def ridge_evidence(track: RidgeTrack, obs: Observation) -> dict[str, object]:
    """What the array saw of a judged ridge: its line, heights, how far ahead, for how long."""
    pts = track.points
    evidence: dict[str, object] = {
        "rule": "floor_ridge",
        "verdict": track.verdict.value if track.verdict is not None else None,
        "height_max_m": round(float(pts[:, 2].max()), 4),
        "height_median_m": round(float(np.median(pts[:, 2])), 4),
        # From what is in view now: a long track's first points may lie behind the robot.
        "distance_ahead_m": round(
            float(distance_ahead(obs.pose, track.sweeps[-1][:, :2]).min()), 3
        ),
        "sweeps": len(track.sweeps),
        "points": len(pts),
        "seen_for_s": round(track.last_seen - track.first_seen, 3),
    }
    line = track.line
    if line is not None:
        evidence["line"] = line.to_dict()
        # Perpendicular distance from the body centre to the line, and the angle the heading
        # makes with it (90 = square on): what decides whether the robot would strand.
        cx, cy = line.centre
        ux, uy = line.direction
        evidence["line_distance_m"] = round(
            abs((obs.pose.x - cx) * -uy + (obs.pose.y - cy) * ux), 3
        )
        angle = abs((obs.pose.yaw - line.yaw) % math.pi)
        evidence["approach_deg"] = round(math.degrees(min(angle, math.pi - angle)), 1)
    return evidence
