"""Ridge sensing: raised lines on the floor ahead, tracked over sweeps and judged once.

A door threshold and a cable both read, to the forward floor array, as a thin ridge between
about 1 and 3 cm high. `RidgeSensor` finds them: in each sweep the trusted points (see
`FloorProfile`) raised into the ridge band on at least two neighbouring rays; a ridge counts once
such points are seen on consecutive sweeps at the same place in the world (noise does not stay
put, a ridge does). The sweeps of one ridge form a `RidgeTrack`. When a track first has enough
consecutive sweeps it is judged, once: a straight line lying across a doorway of the robot's own
map is a threshold, anything else (kinked, off the door's line, away from doors) a cable. The
threshold and cable detectors share one sensor, so one ridge is never both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from app.geometry import ROBOT_RADIUS_M
from app.maps import Cell, Doorway, GridMap, cells_within, find_doorways
from app.pipeline.detection.base import Observation
from app.pipeline.detection.floor import (
    LIDAR_WALL_CLEARANCE_M,
    FloorProfile,
    WallProximity,
    unmapped_returns,
)
from app.pipeline.detection.ridge_geometry import (
    LINE_MIN_POINTS,
    DoorOpening,
    RidgeLine,
    line_angle,
)
from app.pipeline.robot_io import BODY_ORIGIN_HEIGHT_M, Pose2D

RAISED_MIN_M = 0.008
"""A point counts as raised above this height. The landed sim's floor reads 0 and its dock
decal 1 mm (DESIGN.md section 4); 8 mm leaves room for range noise on the steepest rays."""

RAISED_MAX_M = 0.030
"""...and at or below this one: the sim's threshold reads 20 mm and its cable 19.5 mm at the
peak (DESIGN.md section 4); taller hits are furniture or walls, not something to drive over."""

MIN_NEIGHBOUR_RAYS = 2
"""Raised points must lie on at least this many neighbouring rays of one sweep (the rule that
gave no false alarm on the landed sim)."""

MIN_SWEEPS = 2
"""...on at least this many consecutive sweeps, at the same place, before a ridge is confirmed
(the same rule)."""

JUDGE_LENGTH_M = 0.15
"""A confirmed ridge is judged once its points span this far along their line: met head on,
the array sees a ridge across its whole width in one sweep; met at 45 degrees, only a couple of
rays per row see it at a time, and the line's direction needs a longer baseline than that..."""

JUDGE_BY_M = 0.12
"""...or once the ridge's nearest point is this close ahead of the bumper, whatever has been
seen: a threshold's recovery and a cable's must start before the robot is on it."""

TRACK_MATCH_M = 0.05
"""A sweep's raised points continue a track when one lies this close to the track's points: at
cruise (0.3 m/s, 20 Hz) a ray's hit on a ridge moves 1.5 cm per sweep."""

TRACK_FORGET_S = 3.0
"""A track not seen for this long is over: the ridge has left the array's view. Longer than a
ridge takes to pass from the far row of rays to the near one at caution speed, so one approach
is one track."""

DOOR_POINT_SHARE = 0.6
"""A line lies in a doorway when at least this share of its points lie in the doorway's
opening (between the jambs, within `DOOR_BAND_MARGIN_M` of the wall's thickness)..."""

DOOR_ANGLE_TOL_RAD = math.radians(25.0)
"""...and it runs along the doorway's wall within this angle (a threshold lies jamb to jamb)."""

FACE_MIN_M = 0.025
"""Off a doorway, a trusted point above this is not a ridge's: a cable reads 19.5 mm at most
(DESIGN.md section 4). In a doorway a cable may lie on the threshold, the two up to ~4 cm."""

FACE_HOLD_M = 0.21
"""Off a doorway, a ridge is not judged before its nearest point is this close ahead of the
bumper (or `JUDGE_BY_M`). Farther away the far row's rays hit the face of an object too low for
the lidar exactly as they hit a ridge's near flank, at the ray's own height there; from about
0.22 m the row is above any cable (it dips 0.07 m over 0.35 m: 0.07 - 0.2 * 0.21 = 28 mm), so a
face then reads taller than `FACE_MIN_M` and a cable no longer reads at all."""

OBJECT_WIDTH_MAX_M = 0.28
"""...unless one of its sweeps saw it raised along a run wider than this: wider than any object
(a box is at most 0.75 of a 0.35 m cell, the object kind 0.22 m), so not a face. A cable met
square on spans the whole array (0.38 m): it is judged as soon as before, and reported farther
out (holding those cost a person's help in the custom_house cable run)."""

SURFACE_MAX_M = 0.016
"""Off a doorway, a judged track whose points all stay at or below this (a rug 1 cm thick reads
10-14 mm, pitch and noise included; a cable's flank 19.5 mm at the top, seen at a slant as
little as 15.5 mm)..."""

PLATEAU_RUN_M = 0.08
"""...and that two rows of rays have seen on one sweep, each along a run at least this wide,
at least `PLATEAU_DEPTH_M` apart ahead: a plateau's top under both rows. A thin ridge is under
one row at a time, and a cable met at a slant crosses a row in 3 cm. Such a track is not judged
before that (a rug's edge is under the middle row from ~0.17 m) or `JUDGE_BY_M`. Height alone
took a pushed cable seen at a slant (15.5 mm) for a rug."""

PLATEAU_DEPTH_M = 0.08

SAME_SURFACE_SHARE = 0.6
"""A low track with at least this share of its points within a cell of a surface judged before
is that surface again (met from close by while crossing it, no plateau fits under two rows)."""

FACE_GAP_M = 0.05
"""A track is an object's face when points taller than `FACE_MIN_M`, off every doorway, lie
this close to the points it gained in the same sweep."""

DIRECTION_MIN_M = 0.06
"""A ridge whose points span less than this along their line has no direction of its own (the
ridge's 2 cm flank band and the range noise swamp it): in a doorway's opening it is judged with
the other pieces seen there (`RidgeSensor._doorway_of_pieces`)."""


class RidgeVerdict(StrEnum):
    """What a judged ridge is."""

    THRESHOLD = "threshold"
    """A straight line across a doorway of the robot's map."""
    CABLE = "cable"
    """A thin ridge that is not a straight line across a doorway."""
    SURFACE = "surface"
    """Not a ridge: a step up to a low flat surface off a doorway (a rug's edge)."""
    FACE = "face"
    """Not a ridge: the bottom of something taller (its points rise out of the ridge band where
    they are, out of a doorway), which no ridge detector reports."""


@dataclass
class RidgeTrack:
    """One ridge as seen over consecutive sweeps."""

    track_id: int
    first_seen: float
    last_seen: float
    sweeps: list[np.ndarray] = field(default_factory=list)
    """Per counting sweep, the (k, 3) world points raised on neighbouring rays."""
    plateau: bool = False
    """Two rows have seen it on one sweep along wide runs (`PLATEAU_RUN_M`)."""
    wide: bool = False
    """A sweep saw it along a run wider than any object (`OBJECT_WIDTH_MAX_M`)."""
    run: int = 0
    """Consecutive counting sweeps up to the latest."""
    confirmed: bool = False
    """It has had `MIN_SWEEPS` consecutive counting sweeps."""
    verdict: RidgeVerdict | None = None
    line: RidgeLine | None = None
    doorway: Doorway | None = None

    @property
    def points(self) -> np.ndarray:
        return np.concatenate(self.sweeps) if self.sweeps else np.zeros((0, 3))


class RidgeSensor:
    """Finds, tracks and judges ridges in the floor array's sweeps (shared by two detectors).

    `update(obs)` reads each new sweep once (several detectors call it on the same tick) and
    returns the live tracks, judged or not, oldest first. A sweep's raised groups join the
    live track they lie on, or each start one; a track not seen for `TRACK_FORGET_S` is over,
    so meeting the same ridge again later is a new track.

    Args:
        grid: the robot's own map: its walls are not trusted (`WallProximity`), its doorways
            are where a straight ridge is a threshold.
        body_height_m: the body origin's nominal height above the floor.
    """

    def __init__(self, grid: GridMap, *, body_height_m: float = BODY_ORIGIN_HEIGHT_M) -> None:
        self.grid = grid
        openings = (DoorOpening.of(grid, door) for door in find_doorways(grid))
        self.openings = [o for o in openings if o is not None]
        self.walls = WallProximity(grid)
        self.lidar_walls = WallProximity(grid, LIDAR_WALL_CLEARANCE_M)
        self.body_height_m = body_height_m
        self.tracks: list[RidgeTrack] = []
        self._next_id = 1
        self._last_sweep: float | None = None
        self.surfaces: set[Cell] = set()
        """Cells of every surface judged so far: a low track there later (seen from close by,
        while crossing it, where no plateau fits under two rows) is the same surface."""

    def reset(self) -> None:
        self.tracks = []
        self._last_sweep = None
        self.surfaces = set()

    def update(self, obs: Observation) -> list[RidgeTrack]:
        """Read the observation's sweep (once) and return the live tracks.

        Raises ValueError when the observation has no floor scan (read without `sensing`).
        """
        scan = obs.floor_scan
        if scan is None:
            raise ValueError(
                "the ridge detectors need the floor array: read the observation with "
                "Observation.read(..., sensing=True)"
            )
        if self._last_sweep is not None and scan.sim_time <= self._last_sweep:
            return self.tracks
        previous = self._last_sweep
        now = self._last_sweep = scan.sim_time
        obstacles = (
            unmapped_returns(obs.lidar, obs.pose, self.lidar_walls)
            if obs.lidar is not None
            else None
        )
        profile = FloorProfile.read(
            scan,
            obs.pose,
            obs.imu.quat,
            self.walls,
            body_height_m=self.body_height_m,
            obstacles=obstacles,
        )
        self.tracks = [t for t in self.tracks if now - t.last_seen <= TRACK_FORGET_S]
        tall: np.ndarray | None = None  # made only when an unjudged track needs it
        joined: dict[int, list[np.ndarray]] = {}
        for group in self.raised_groups(profile):
            track = next(
                (
                    t
                    for t in self.tracks
                    if _min_distance(group[:, :2], t.points[:, :2]) <= TRACK_MATCH_M
                ),
                None,
            )
            if track is None:
                track = RidgeTrack(self._next_id, now, now)
                self._next_id += 1
                self.tracks.append(track)
            joined.setdefault(track.track_id, []).append(group)
        for track in self.tracks:
            groups = joined.get(track.track_id)
            if not groups:
                track.run = 0
                continue
            consecutive = track.run > 0 and previous is not None and track.last_seen == previous
            track.run = track.run + 1 if consecutive else 1
            track.last_seen = now
            track.sweeps.append(np.concatenate(groups))
            widths = [_width(g, obs.pose) for g in groups]
            track.plateau = track.plateau or _two_wide_rows(groups, widths, obs.pose)
            track.wide = track.wide or max(widths) > OBJECT_WIDTH_MAX_M
            track.confirmed = track.confirmed or track.run >= MIN_SWEEPS
            if track.verdict is None:
                if tall is None:
                    tall = self.tall_points(profile)
                if _min_distance(track.sweeps[-1][:, :2], tall) <= FACE_GAP_M:
                    track.verdict = RidgeVerdict.FACE
            if track.verdict is None and track.confirmed and self._ready(track, obs):
                self._judge(track)
        return self.tracks

    def tall_points(self, profile: FloorProfile) -> np.ndarray:
        """(M, 2) world xy of the sweep's trusted points taller than any cable
        (`FACE_MIN_M`), outside every doorway's opening."""
        z = profile.points[:, 2]
        with np.errstate(invalid="ignore"):
            xy = profile.points[profile.usable & (z > FACE_MIN_M), :2]
        for opening in self.openings:
            if len(xy):
                xy = xy[~opening.holds(xy)]
        return xy

    def _ready(self, track: RidgeTrack, obs: Observation) -> bool:
        pts = track.points[:, :2]
        nearest = float(distance_ahead(obs.pose, pts).min())
        if nearest <= JUDGE_BY_M:
            return True
        if len(pts) < LINE_MIN_POINTS or RidgeLine.fit(pts).length_m < JUDGE_LENGTH_M:
            return False
        # In a doorway no object is told from a threshold (see `tall_points`): no need to wait.
        if self._in_doorway(pts):
            return True
        low = float(track.points[:, 2].max()) <= SURFACE_MAX_M
        return (nearest <= FACE_HOLD_M or track.wide) and (track.plateau or not low)

    @staticmethod
    def raised_groups(profile: FloorProfile) -> list[np.ndarray]:
        """The sweep's runs of trusted raised points on neighbouring rays, each (k, 3) with
        k >= `MIN_NEIGHBOUR_RAYS`."""
        z = profile.points[:, 2]
        with np.errstate(invalid="ignore"):
            raised = profile.usable & (z > RAISED_MIN_M) & (z <= RAISED_MAX_M)
        groups: list[list[int]] = []
        for i, j in profile.neighbours:
            if not (raised[i] and raised[j]):
                continue
            if groups and groups[-1][-1] == i:
                groups[-1].append(int(j))
            else:
                groups.append([int(i), int(j)])
        return [profile.points[g] for g in groups if len(g) >= MIN_NEIGHBOUR_RAYS]

    def _judge(self, track: RidgeTrack) -> None:
        pts = track.points
        if len(pts) >= LINE_MIN_POINTS:
            track.line = RidgeLine.fit(pts[:, :2])
        low = float(pts[:, 2].max()) <= SURFACE_MAX_M
        if low and not self._in_doorway(pts) and (track.plateau or self._on_known_surface(pts)):
            track.verdict = RidgeVerdict.SURFACE
            self.surfaces |= set(self.cells_of(pts))
            return
        door = self._doorway_of_line(track.line, pts) if track.line is not None else None
        if door is None and (track.line is None or track.line.length_m < DIRECTION_MIN_M):
            door = self._doorway_of_pieces(track)
        if door is not None and track.line is not None and track.line.straight():
            track.verdict = RidgeVerdict.THRESHOLD
            track.doorway = door
        else:
            track.verdict = RidgeVerdict.CABLE

    def _doorway_of_pieces(self, track: RidgeTrack) -> Doorway | None:
        """The doorway of a piece too short to have a direction of its own, judged along with
        the other live, not-cable pieces in the same opening; sets the track's line to theirs.

        Met at a slant, a threshold is seen in pieces a few centimetres long: alone, such a
        piece's fitted direction is noise, it missed the door's line and was called a cable.
        """
        pts = track.points[:, :2]
        for opening in self.openings:
            if opening.holds(pts).mean() < DOOR_POINT_SHARE:
                continue
            pieces = [pts] + [
                t.points[:, :2]
                for t in self.tracks
                if t is not track
                and t.verdict is not RidgeVerdict.CABLE
                and len(t.points)
                and opening.holds(t.points[:, :2]).mean() >= DOOR_POINT_SHARE
            ]
            union = np.concatenate(pieces)
            if len(pieces) < 2 or len(union) < LINE_MIN_POINTS:
                continue
            line = RidgeLine.fit(union)
            if line.length_m < DIRECTION_MIN_M or not line.straight():
                continue
            if line_angle(line.yaw, opening.yaw) <= DOOR_ANGLE_TOL_RAD:
                track.line = line
                return opening.doorway
        return None

    def _doorway_of_line(self, line: RidgeLine, pts: np.ndarray) -> Doorway | None:
        for opening in self.openings:
            inside = opening.holds(pts[:, :2])
            if inside.mean() < DOOR_POINT_SHARE:
                continue
            if line_angle(line.yaw, opening.yaw) <= DOOR_ANGLE_TOL_RAD:
                return opening.doorway
        return None

    def _in_doorway(self, pts: np.ndarray) -> bool:
        """Most of the points (`DOOR_POINT_SHARE`) lie in one doorway's opening."""
        return any(o.holds(pts[:, :2]).mean() >= DOOR_POINT_SHARE for o in self.openings)

    def _on_known_surface(self, pts: np.ndarray) -> bool:
        if not self.surfaces:
            return False
        near = cells_within(self.surfaces, 1)
        cells = [self.grid.world_to_cell(float(x), float(y)) for x, y in pts[:, :2]]
        return sum(c in near for c in cells) >= SAME_SURFACE_SHARE * len(cells)

    def cells_of(self, pts: np.ndarray) -> tuple[Cell, ...]:
        """The in-bounds map cells the points fall in, sorted."""
        cells = {self.grid.world_to_cell(float(x), float(y)) for x, y in pts[:, :2]}
        return tuple(sorted(c for c in cells if self.grid.in_bounds(c)))


def _width(group: np.ndarray, pose: Pose2D) -> float:
    """How wide a raised run is across the robot's heading."""
    lateral = (group[:, :2] - np.array([pose.x, pose.y])) @ np.array(
        [-math.sin(pose.yaw), math.cos(pose.yaw)]
    )
    return float(lateral.max() - lateral.min())


def _two_wide_rows(groups: list[np.ndarray], widths: list[float], pose: Pose2D) -> bool:
    """Two of a sweep's raised runs (`widths` their `_width`s) each at least `PLATEAU_RUN_M`
    wide, at least `PLATEAU_DEPTH_M` apart ahead of the robot (two rows over one flat top)."""
    heading = np.array([math.cos(pose.yaw), math.sin(pose.yaw)])
    ahead = [
        float(np.median((g[:, :2] - np.array([pose.x, pose.y])) @ heading))
        for g, width in zip(groups, widths, strict=True)
        if width >= PLATEAU_RUN_M
    ]
    return bool(ahead) and max(ahead) - min(ahead) >= PLATEAU_DEPTH_M


def distance_ahead(pose: Pose2D, xy: np.ndarray) -> np.ndarray:
    """How far ahead of the bumper each world point lies, along the robot's heading."""
    heading = np.array([math.cos(pose.yaw), math.sin(pose.yaw)])
    return (xy - np.array([pose.x, pose.y])) @ heading - ROBOT_RADIUS_M


def _min_distance(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) == 0 or len(b) == 0:
        return math.inf
    return float(np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)).min())
