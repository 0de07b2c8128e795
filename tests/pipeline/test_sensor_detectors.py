"""Sensor detectors on the kinematic robot: thresholds, cables, the brush, stranding, flips.

Thresholds and cables are laid on the fake's floor and the robot drives at them with the floor
array running; walls come from the bundled small_house map (15 cm walls, 0.8 m doors, 5 cm
pixels), whose doorways the detectors find for themselves. The threshold is placed where the
simulator places one (`threshold_strip`), never told to the detectors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.anomalies.doorway import threshold_strip
from app.geometry import ROBOT_RADIUS_M
from app.maps import Cell, Doorway, cells_along, find_doorways, load_map
from app.pipeline.behaviour.executor import Executor
from app.pipeline.detection.bank import DetectorBank, build_detectors
from app.pipeline.detection.base import Cause, Detection, DetectionSource, Observation
from app.pipeline.detection.cable import BrushLoadDetector, CableDetector
from app.pipeline.detection.cliff import CliffDetector
from app.pipeline.detection.floor import FloorProfile, WallProximity, floor_points
from app.pipeline.detection.oracle import OracleDetector
from app.pipeline.detection.progress import ProgressChecker
from app.pipeline.detection.ridges import (
    RAISED_MAX_M,
    RAISED_MIN_M,
    RidgeSensor,
    RidgeTrack,
    RidgeVerdict,
)
from app.pipeline.detection.slippage import WheelSlippageDetector
from app.pipeline.detection.stranding import UPRIGHT_TILT_RAD, HighCentredDetector
from app.pipeline.detection.surface import SurfaceChangeDetector
from app.pipeline.detection.threshold import ThresholdDetector
from app.pipeline.detection.wheels import WheelsOffGroundDetector
from app.pipeline.kinematic import FloorArrayLayout, KinematicRobot
from app.pipeline.robot_io import Pose2D

GRID = load_map("small_house")
DOOR: Doorway = next(d for d in find_doorways(GRID) if d.cells == ((12, 7), (12, 8)))
"""A doorway in a wall running along x; the robot comes up to it from the room below."""
STRIP = threshold_strip(GRID, DOOR)
RIDGE_HEIGHT_M = 0.022
"""The simulator's default threshold: a 2.2 cm triangular ridge, 6 cm at the base."""
CABLE_HEIGHT_M = 0.02
"""The simulator's cable: 2 cm across."""
CRUISE = 0.3
TICK = 0.05

OPEN_SPOT = GRID.cell_to_world((20, 14))
"""Open floor in the room below the door: free cells two either side and below, three above,
and no doorway near."""
WIDE_LAYOUT = FloorArrayLayout(ahead_m=(0.05, 0.35), rays_per_row=16)
"""Another array: two rows of 16 rays instead of four of 8."""


def robot_facing(
    target: tuple[float, float], yaw: float, back_m: float, **kwargs: object
) -> KinematicRobot:
    """A robot `back_m` short of `target`, heading `yaw` towards it."""
    x = target[0] - back_m * math.cos(yaw)
    y = target[1] - back_m * math.sin(yaw)
    robot = KinematicRobot(GRID, Pose2D(x, y, yaw), **kwargs)  # type: ignore[arg-type]
    assert not robot._overlaps(x, y), "test start inside a wall"
    return robot


def drive(
    robot: KinematicRobot,
    bank: DetectorBank,
    seconds: float,
    speed: float = CRUISE,
    planned: tuple[Cell, ...] = (),
) -> list[tuple[Detection, Pose2D]]:
    """Drive straight for `seconds`, running the bank every tick; detections with the pose.
    `planned` stands for the executor's next cells (none: no plan to go by)."""
    out = []
    robot.set_body_velocity(speed, 0.0)
    start = round(robot.sim_time / TICK)
    for tick in range(start, start + round(seconds / TICK)):
        obs = Observation.read(robot, GRID, tick=tick, planned_cells=planned, sensing=True)
        out += [(d, obs.pose) for d in bank.run(obs)]
        robot.advance(TICK)
    return out


def strip_line() -> tuple[np.ndarray, np.ndarray]:
    (ax, ay), (bx, by) = STRIP.endpoints()
    return np.array([ax, ay]), np.array([bx, by])


def distance_to_line(pose: Pose2D, a: np.ndarray, b: np.ndarray) -> float:
    u = (b - a) / np.linalg.norm(b - a)
    rel = np.array([pose.x, pose.y]) - a
    return float(abs(rel[0] * u[1] - rel[1] * u[0]))


def sensor_bank() -> DetectorBank:
    return build_detectors("detectors", grid=GRID)


def causes(found: list[tuple[Detection, Pose2D]]) -> list[Cause]:
    return [d.cause for d, _ in found]


# -- thresholds ------------------------------------------------------------------------------


def approach_threshold(
    approach_deg: float, offset_m: float = 0.0, **robot_kwargs: object
) -> tuple[list[tuple[Detection, Pose2D]], KinematicRobot]:
    """Drive at the doorway's threshold from the room below, meeting it at `approach_deg`."""
    a, b = strip_line()
    target = (STRIP.x + offset_m, STRIP.y)
    yaw = math.radians(approach_deg)  # the strip runs along +x: heading angle = approach angle
    robot = robot_facing(target, yaw, 0.9, **robot_kwargs)
    robot.add_ridge(a, b, RIDGE_HEIGHT_M)
    return drive(robot, sensor_bank(), 3.0), robot


@pytest.mark.parametrize("layout", [None, WIDE_LAYOUT], ids=["4x8", "2x16"])
@pytest.mark.parametrize("approach_deg", [90, 60, 45])
def test_a_threshold_across_a_doorway_is_its_doorway_before_the_robot_reaches_it(
    approach_deg, layout
):
    found, _ = approach_threshold(approach_deg, floor_layout=layout)
    assert causes(found)[:1] == [Cause.DOORWAY_BOUNDARY]
    hit, pose = found[0]
    assert hit.cells == tuple(sorted(DOOR.cells))
    assert hit.source is DetectionSource.DETECTOR
    a, b = strip_line()
    crest = distance_to_line(pose, a, b)
    # Not there yet: the body's disc is still clear of the ridge's crest...
    assert crest > ROBOT_RADIUS_M + 0.02
    # ...and the evidence says where the line is and how the robot meets it.
    evidence = hit.evidence
    assert evidence["distance_ahead_m"] > 0.0
    assert evidence["line_distance_m"] == pytest.approx(crest, abs=0.04)
    assert evidence["approach_deg"] == pytest.approx(approach_deg, abs=8.0)
    assert RAISED_MIN_M < evidence["height_max_m"] <= RIDGE_HEIGHT_M + 0.001
    if approach_deg == 90:
        # Head on, the nearest sensed point is the near flank, just short of the crest.
        assert evidence["distance_ahead_m"] == pytest.approx(crest - ROBOT_RADIUS_M, abs=0.04)
    assert Cause.CABLE not in causes(found)


def test_a_threshold_is_reported_once_the_route_goes_through_its_doorway():
    a, b = strip_line()
    robot = robot_facing((STRIP.x, STRIP.y), math.pi / 2, 0.9)
    robot.add_ridge(a, b, RIDGE_HEIGHT_M)
    bank = sensor_bank()
    below = GRID.world_to_cell(STRIP.x, STRIP.y - 0.35)
    assert below == (13, 8) and (12, 8) in DOOR.cells
    # The route turns along the wall in the cell before the door: the robot looks at the
    # threshold (well within the array's reach after 1.5 s) but is not going over it.
    along_wall = (below, (13, 9), (13, 10))
    assert drive(robot, bank, 1.5, planned=along_wall) == []
    # The route goes through the door: reported at once, the ridge still ahead.
    through = (below, (12, 8), (11, 8))
    found = drive(robot, bank, 0.1, planned=through)
    assert causes(found) == [Cause.DOORWAY_BOUNDARY]
    assert found[0][0].evidence["distance_ahead_m"] > 0.1


def test_the_same_ridge_away_from_a_door_is_a_cable_not_a_threshold():
    # The threshold's ridge, same length and profile, on open floor in the room below.
    half = STRIP.length / 2
    a = np.array([OPEN_SPOT[0] - half, OPEN_SPOT[1]])
    b = np.array([OPEN_SPOT[0] + half, OPEN_SPOT[1]])
    for approach_deg in (90, 60):
        robot = robot_facing(OPEN_SPOT, math.radians(approach_deg), 0.9)
        robot.add_ridge(a, b, RIDGE_HEIGHT_M)
        found = drive(robot, sensor_bank(), 3.0)
        assert causes(found)[:1] == [Cause.CABLE], approach_deg
        assert Cause.DOORWAY_BOUNDARY not in causes(found)
        hit, pose = found[0]
        assert distance_to_line(pose, a, b) > ROBOT_RADIUS_M + 0.02
        # Longer than the array is wide, it ran out of view at both ends: its cells are the
        # ridge's whole length and go on along its line (the array cannot see where it ends).
        row = {r for r, _ in cells_along(GRID, np.array([a, b]))}
        assert cells_along(GRID, np.array([a, b])) <= set(hit.cells), approach_deg
        assert {r for r, _ in hit.cells} == row


def test_a_cable_met_head_on_is_reported_along_its_line_beyond_the_view():
    # A cable running away to the robot's left, far longer than the array is wide; the robot
    # meets its right end head on. Only cells in view would leave the responder a single cell
    # to push along the cable's own length (the robot then ran onto the rest of it).
    x, y = OPEN_SPOT
    a, b = np.array([x + 0.10, y]), np.array([x - 1.0, y])
    robot = robot_facing(OPEN_SPOT, math.pi / 2, 0.8)
    robot.add_cable([a, b], CABLE_HEIGHT_M)
    found = drive(robot, sensor_bank(), 2.5)
    assert causes(found)[:1] == [Cause.CABLE]
    hit, pose = found[0]
    # It was seen at most 0.19 m to the robot's left, yet the cells reach the cable's far end...
    assert cells_along(GRID, np.array([a, b])) <= set(hit.cells)
    # ...not past its right end, which the array saw inside its view.
    assert max(c for _, c in hit.cells) == GRID.world_to_cell(*a)[1]


def test_a_cable_seen_whole_is_reported_on_its_own_cells():
    x, y = OPEN_SPOT
    cable = [(x - 0.10, y), (x + 0.10, y)]
    robot = robot_facing(OPEN_SPOT, math.pi / 2, 0.8)
    robot.add_cable(cable, CABLE_HEIGHT_M)
    found = drive(robot, sensor_bank(), 2.5)
    assert causes(found)[:1] == [Cause.CABLE]
    assert set(found[0][0].cells) == cells_along(GRID, np.array(cable))


def test_a_kinked_cable_across_a_doorways_far_side_is_a_cable():
    # A cable just beyond the door, bent towards it in the middle: the robot sees it through the
    # opening, across the doorway, but off the wall's line and not straight.
    x, y = STRIP.x, STRIP.y
    cable = [(x - 0.6, y + 0.30), (x - 0.05, y + 0.10), (x + 0.6, y + 0.30)]
    for offset in (-0.1, 0.0, 0.1):
        robot = robot_facing((x + offset, y), math.pi / 2, 0.8)
        robot.add_cable(cable, CABLE_HEIGHT_M)
        found = drive(robot, sensor_bank(), 2.5)
        assert causes(found)[:1] == [Cause.CABLE], offset
        assert Cause.DOORWAY_BOUNDARY not in causes(found)
        hit, _ = found[0]
        # Its cells hold where it was sensed (its ends are out of view, so they go on along
        # the sensed leg's line as well).
        assert len(set(hit.cells) & cells_along(GRID, np.array(cable))) >= 2


def _track(track_id: int, xy: list[tuple[float, float]], verdict: RidgeVerdict | None = None):
    pts = np.array([(x, y, 0.012) for x, y in xy])
    track = RidgeTrack(track_id, 0.0, 0.1, sweeps=[pts[: len(pts) // 2], pts[len(pts) // 2 :]])
    track.run, track.confirmed, track.verdict = 2, True, verdict
    return track


def _fragment(x0: float) -> list[tuple[float, float]]:
    """A 2 cm piece of the threshold's near flank whose few points happen to run at -39
    degrees (measured in MuJoCo: a 1.8 cm threshold met at 69 degrees)."""
    u = (math.cos(math.radians(-39)), math.sin(math.radians(-39)))
    return [(x0 + k * 0.004 * u[0], STRIP.y - 0.01 + k * 0.004 * u[1]) for k in range(6)]


def test_a_short_piece_of_a_threshold_is_judged_with_the_rest_of_it():
    # Met at a slant, the array saw the threshold as a long piece and, 11 cm on along it, a
    # 2 cm one; the short one's own direction is noise, it missed the door's line and was
    # called a cable, whose line was carried on 2 m diagonally across the room.
    sensor = RidgeSensor(GRID)
    long_piece = _track(1, [(STRIP.x - 0.20 + 0.01 * k, STRIP.y - 0.012) for k in range(15)])
    piece = _track(2, _fragment(STRIP.x + 0.05))
    sensor.tracks = [long_piece, piece]
    sensor._judge(piece)
    assert piece.verdict is RidgeVerdict.THRESHOLD
    assert piece.doorway == DOOR
    assert piece.line is not None and abs(piece.line.direction[1]) < math.sin(math.radians(5))
    # Alone, or beside a piece already called a cable, it stays a cable.
    for others in ([], [_track(3, long_piece.points[:, :2].tolist(), RidgeVerdict.CABLE)]):
        sensor.tracks = [*others, piece := _track(2, _fragment(STRIP.x + 0.05))]
        sensor._judge(piece)
        assert piece.verdict is RidgeVerdict.CABLE


# -- walls and noise -------------------------------------------------------------------------


class _TrustEveryWall:
    """A wall rule that trusts every point (to count what the real one keeps out)."""

    def near(self, xy: np.ndarray) -> np.ndarray:
        return np.zeros(len(np.asarray(xy).reshape(-1, 2)), dtype=bool)


def coverage_drive(fakes, seconds: float, noise_m: float) -> tuple[list[Detection], int]:
    """Cover small_house for `seconds` with the bank running: detections, and the sweeps in
    which walls alone read as a ridge (raised on neighbouring rays once walls are trusted)."""
    robot = KinematicRobot(GRID, floor_noise_m=noise_m, seed=7)
    executor = Executor(
        robot,
        GRID,
        lambda start, cleaned: fakes.greedy_plan(GRID, start, cleaned),
        lambda a, b: fakes.bfs_path(GRID, a, b),
    )
    bank = sensor_bank()
    executor.start()
    detections: list[Detection] = []
    wall_ridges = 0
    trusting = _TrustEveryWall()
    for tick in range(round(seconds / TICK)):
        obs = Observation.read(
            robot, GRID, tick=tick, planned_cells=executor.planned_cells(), sensing=True
        )
        detections += bank.run(obs)
        assert obs.floor_scan is not None
        profile = FloorProfile.read(obs.floor_scan, obs.pose, obs.imu.quat, trusting)  # type: ignore[arg-type]
        wall_ridges += bool(RidgeSensor.raised_groups(profile))
        executor.tick()
        robot.advance(TICK)
    return detections, wall_ridges


def test_each_doorway_crossing_of_a_coverage_drive_is_reported_once_beforehand(fakes):
    robot = KinematicRobot(GRID)
    doors = find_doorways(GRID)
    for door in doors:
        (ax, ay), (bx, by) = threshold_strip(GRID, door).endpoints()
        robot.add_ridge((ax, ay), (bx, by), RIDGE_HEIGHT_M)
    executor = Executor(
        robot,
        GRID,
        lambda start, cleaned: fakes.greedy_plan(GRID, start, cleaned),
        lambda a, b: fakes.bfs_path(GRID, a, b),
    )
    bank = sensor_bank()
    executor.start()
    reported: list[tuple[float, tuple[Cell, ...]]] = []
    entered: list[tuple[float, tuple[Cell, ...]]] = []
    inside = None
    for tick in range(round(200.0 / TICK)):
        obs = Observation.read(
            robot, GRID, tick=tick, planned_cells=executor.planned_cells(), sensing=True
        )
        found = bank.run(obs)
        assert all(d.cause is Cause.DOORWAY_BOUNDARY for d in found), found
        reported += [(obs.sim_time, d.cells) for d in found]
        door = next((tuple(sorted(d.cells)) for d in doors if obs.cell in d.cells), None)
        if door is not None and door != inside:
            entered.append((obs.sim_time, door))
        inside = door
        executor.tick()
        robot.advance(TICK)
    assert len(entered) >= 4  # the drive does cross doors
    assert [cells for _, cells in reported] == [cells for _, cells in entered]
    for (seen, _), (crossed, _) in zip(reported, entered, strict=True):
        assert 0.3 < crossed - seen < 2.0  # reported before the robot reached the doorway


def test_walls_alone_give_no_detection_over_a_coverage_drive(fakes):
    detections, wall_ridges = coverage_drive(fakes, 300.0, noise_m=0.0)
    assert [d.to_dict() for d in detections] == []  # 0 false alarms in 300 s
    # The drive does meet walls that look like ridges: without the wall rule these would count.
    assert wall_ridges > 100


@pytest.mark.parametrize("noise_m", [0.002, 0.005])
def test_range_noise_still_detects_and_gives_no_false_alarms(fakes, noise_m):
    for seed in range(3):
        for approach_deg in (90, 60, 45):
            found, _ = approach_threshold(approach_deg, floor_noise_m=noise_m, seed=seed)
            assert causes(found)[:1] == [Cause.DOORWAY_BOUNDARY], (seed, approach_deg)
        robot = robot_facing(OPEN_SPOT, math.radians(70), 0.9, floor_noise_m=noise_m, seed=seed)
        x, y = OPEN_SPOT
        robot.add_cable([(x - 0.7, y), (x + 0.7, y)], CABLE_HEIGHT_M)
        assert causes(drive(robot, sensor_bank(), 3.0))[:1] == [Cause.CABLE], seed
    detections, _ = coverage_drive(fakes, 120.0, noise_m=noise_m)
    assert [d.to_dict() for d in detections] == []


def test_a_pitched_robot_reads_the_flat_floor_flat():
    # Nose down, as when braking or as the caster comes down off a ridge: in the robot's own
    # frame the floor ahead reads as a ridge; in the world (with the IMU's attitude) it is flat.
    robot = robot_facing(OPEN_SPOT, 0.0, 0.5)
    robot.pitch = 0.05
    scan = robot.floor_scan()
    body_z = (scan.origins + scan.ranges[:, None] * scan.directions)[:, 2]
    assert ((body_z > RAISED_MIN_M) & (body_z <= RAISED_MAX_M)).sum() >= 8
    world = floor_points(scan, robot.pose(), robot.imu().quat)
    assert np.abs(world[:, 2]).max() < 1e-9
    assert drive(robot, sensor_bank(), 2.0) == []


def test_floor_points_take_the_heading_from_the_pose_not_the_imu():
    robot = robot_facing(OPEN_SPOT, 0.4, 0.5)
    robot.tilt = 0.03
    scan = robot.floor_scan()
    w, x, y, z = robot.imu().quat
    # The same attitude with a yaw of 1 rad folded in (what a real IMU reports).
    cy, sy = math.cos(0.5), math.sin(0.5)
    yawed = (cy * w - sy * z, cy * x - sy * y, cy * y + sy * x, cy * z + sy * w)
    plain = floor_points(scan, robot.pose(), robot.imu().quat)
    assert np.allclose(floor_points(scan, robot.pose(), yawed), plain)


def test_wall_proximity_keeps_points_5_cm_off_map_walls():
    walls = WallProximity(GRID)
    # The door's jamb: the wall pixel left of the opening.
    jamb_x = STRIP.x - 0.4
    near = walls.near(np.array([[jamb_x + 0.04, STRIP.y], [jamb_x + 0.06, STRIP.y]]))
    assert near.tolist() == [True, False]
    assert walls.near(np.array([[-5.0, -5.0]])).tolist() == [True]  # off the map


# -- brush, stranding, flips -----------------------------------------------------------------


def test_brush_load_over_the_threshold_fires_a_cable_detection():
    robot = robot_facing(OPEN_SPOT, 0.0, 0.0)
    robot.held = True  # a cable wound into the roll stops it
    detector = BrushLoadDetector(GRID)

    def feed(loads: list[float]) -> list[Detection]:
        out = []
        for load in loads:
            robot.brush_load = load
            obs = Observation.read(robot, GRID, tick=0, sensing=True)
            hit = detector.detect(obs)
            out += [hit] if hit else []
            robot.advance(TICK)
        return out

    assert feed([0.3] * 20) == []  # running free
    assert feed([0.9, 0.3] * 5) == []  # spikes, not a tangle
    hits = feed([0.9] * 20)
    assert len(hits) == 1  # once per tangle
    hit = hits[0]
    assert hit.cause is Cause.CABLE and hit.evidence["rule"] == "brush_load"
    assert hit.evidence["held_s"] >= 0.25
    x, y = OPEN_SPOT
    front = cells_along(GRID, np.array([(x, y), (x + ROBOT_RADIUS_M, y)]))
    assert hit.cells and set(hit.cells) <= front
    assert feed([0.3, 0.9] + [0.9] * 10) != []  # cleared, then a new tangle
    # And through the bank, in detectors mode.
    bank = sensor_bank()
    robot.brush_load = 0.9
    fired = []
    for tick in range(10):
        fired += bank.run(Observation.read(robot, GRID, tick=tick, sensing=True))
        robot.advance(TICK)
    assert [d.cause for d in fired] == [Cause.CABLE]


STRANDED_TILT_RAD = 0.04
"""How far a robot stranded on a threshold tilts on the landed model (DESIGN.md section 4)."""


def held_robot(tilt: float, *, dropped: bool = True) -> KinematicRobot:
    robot = robot_facing(OPEN_SPOT, 0.0, 0.0)
    robot.held = True
    robot.tilt = tilt
    robot.wheels_on_floor = (not dropped, not dropped)
    robot.wheels_dropped = (dropped, dropped)
    return robot


def test_a_high_centred_robot_fires_high_centred_and_not_wheels_off_ground():
    robot = held_robot(STRANDED_TILT_RAD)
    found = drive(robot, sensor_bank(), 3.0)
    assert causes(found) == [Cause.HIGH_CENTRED]
    hit, _ = found[0]
    assert 1.0 <= hit.sim_time <= 1.1  # after the 1 s no-progress window
    assert hit.evidence["wheel_travel_m"] >= 0.25 and hit.evidence["progress_m"] == 0.0
    assert hit.cells == (GRID.world_to_cell(*OPEN_SPOT),)
    # Wheels hanging but not driven (waiting, turning in place) is not judged.
    assert drive(held_robot(STRANDED_TILT_RAD), sensor_bank(), 3.0, speed=0.0) == []
    # Held with its wheels on the floor (a jammed brush, a wall) is not high-centred either.
    assert drive(held_robot(STRANDED_TILT_RAD, dropped=False), sensor_bank(), 3.0) == []


@pytest.mark.parametrize("tilt", [math.pi, 0.3], ids=["on_its_back", "tipped"])
def test_a_flipped_robot_fires_wheels_off_ground_and_not_high_centred(tilt):
    found = drive(held_robot(tilt), sensor_bank(), 3.0)
    assert causes(found) == [Cause.WHEELS_OFF_GROUND]
    assert found[0][0].evidence["rule"] == ("tilt" if tilt > 0.4 else "wheel_contact")


def test_sensor_detectors_refuse_observations_read_without_sensing():
    robot = robot_facing(OPEN_SPOT, 0.0, 0.0)
    obs = Observation.read(robot, GRID, tick=0)
    for detector in sensor_bank().detectors.values():
        if isinstance(detector, WheelsOffGroundDetector | HighCentredDetector | ProgressChecker):
            # The IMU and contacts, and the wheel drop and odometry every observation reads.
            assert detector.detect(obs) is None
            continue
        with pytest.raises(ValueError, match="sensing=True"):
            detector.detect(obs)


# -- low objects -----------------------------------------------------------------------------

OBJECT_HEIGHT_M = 0.06
"""The sim's object: too tall to climb, under the lidar."""


def object_across(
    spot: tuple[float, float], depth_m: float = 0.2, width_m: float = 0.22
) -> tuple[np.ndarray, ...]:
    """Ends of the centre line of a block `width_m` wide across the robot's path (the fake's
    block is rounded: it reaches `depth_m / 2` past the line's ends), its near face at `spot`."""
    x, y = spot
    half = max(width_m / 2 - depth_m / 2, 0.005)
    return np.array([x - half, y + depth_m / 2]), np.array([x + half, y + depth_m / 2])


@pytest.mark.parametrize("approach_deg", [90, 60])
def test_a_low_object_s_face_is_not_taken_for_a_ridge(approach_deg):
    # Far off, the far row's rays hit the face at a ridge's heights; it is not judged until
    # the face reads taller than any cable, and then it is a face, not a cable.
    robot = robot_facing(OPEN_SPOT, math.radians(approach_deg), 0.9)
    robot.add_block(*object_across(OPEN_SPOT), OBJECT_HEIGHT_M, 0.2)
    bank = sensor_bank()
    found = drive(robot, bank, 3.0, planned=((19, 14), (20, 14), (21, 14)))
    assert Cause.CABLE not in causes(found) and Cause.DOORWAY_BOUNDARY not in causes(found)
    ridges = bank.detectors["cable"].ridges  # type: ignore[attr-defined]
    assert ridges.tracks and all(t.verdict is RidgeVerdict.FACE for t in ridges.tracks)
    assert robot.contacts().bumper  # it drove into it


def test_a_cable_off_a_doorway_is_judged_only_once_a_face_would_read_tall():
    x, y = OPEN_SPOT
    robot = robot_facing(OPEN_SPOT, math.pi / 2, 0.8)
    robot.add_cable([(x - 0.10, y), (x + 0.10, y)], CABLE_HEIGHT_M)
    bank = sensor_bank()
    found = drive(robot, bank, 2.5)
    assert causes(found)[:1] == [Cause.CABLE]
    hit, pose = found[0]
    # Reported with the bumper about 0.2 m short of the cable's near side (the far row saw it
    # from 0.35 m): where an object's face would already read taller than a cable.
    gap = (y - CABLE_HEIGHT_M / 2) - pose.y - ROBOT_RADIUS_M
    assert 0.12 < gap <= 0.23, gap


@pytest.mark.parametrize("approach_deg", [90, 45])
def test_a_rug_s_edge_is_a_surface_change_not_a_cable(approach_deg):
    # A mat 1 cm thick, one cell deep, across the robot's path: the array sees a step up to a
    # plateau that never reads as high as a cable.
    robot = robot_facing(OPEN_SPOT, math.radians(approach_deg), 0.9)
    a, b = object_across(OPEN_SPOT, depth_m=GRID.cell_size, width_m=0.55)
    robot.add_block(a, b, 0.010, GRID.cell_size)
    found = drive(robot, sensor_bank(), 2.0, planned=((19, 14), (20, 14), (21, 14)))
    assert causes(found)[:1] == [Cause.SMALL_SURFACE_CHANGE], causes(found)
    assert Cause.CABLE not in causes(found) and Cause.DOORWAY_BOUNDARY not in causes(found)
    hit, pose = found[0]
    assert hit.evidence["verdict"] == "surface"
    assert hit.evidence["height_max_m"] <= 0.016
    assert distance_to_line(pose, a, b) - GRID.cell_size / 2 > ROBOT_RADIUS_M  # still short


def test_a_cable_as_low_as_a_rug_is_still_a_cable():
    # A 14 mm cable reads no higher than a rug's top; what tells them apart is that no two
    # rows of rays ever see a thin line along wide runs on one sweep. (Met at 45 or 30 degrees
    # the fake's eight rays a row do not report so low a cable at all, with or without this
    # rule: a limit of the ridge band's 8 mm floor.)
    x, y = OPEN_SPOT
    approach_deg = 90
    robot = robot_facing(OPEN_SPOT, math.radians(approach_deg), 0.8)
    robot.add_cable([(x - 0.3, y), (x + 0.3, y)], 0.014)
    found = drive(robot, sensor_bank(), 2.5)
    assert causes(found)[:1] == [Cause.CABLE], approach_deg
    assert found[0][0].evidence["height_max_m"] <= 0.016
    hit, pose = found[0]
    assert distance_to_line(pose, np.array([x - 0.3, y]), np.array([x + 0.3, y])) > ROBOT_RADIUS_M


def test_stalled_against_a_low_object_the_progress_checker_names_it_and_its_cell():
    # Its near face on the boundary of the next cell up, so that it stands in that cell.
    face = (OPEN_SPOT[0], OPEN_SPOT[1] + GRID.cell_size / 2 + 0.01)
    robot = robot_facing(face, math.pi / 2, 0.5)
    robot.add_block(*object_across(face), OBJECT_HEIGHT_M, 0.2)
    checker = ProgressChecker(GRID)
    found = []
    robot.set_body_velocity(CRUISE, 0.0)
    for tick in range(round(12.0 / TICK)):
        obs = Observation.read(robot, GRID, tick=tick, sensing=True, goal_active=True)
        if (d := checker.detect(obs)) is not None:
            found.append(d)
        robot.advance(TICK)
    (hit,) = found
    assert hit.cause is Cause.SEMI_STATIC_OBJECT
    assert hit.evidence["rule"] == "low_object" and hit.evidence["bumper"] is True
    assert hit.evidence["floor_height_max_m"] > 0.04
    # The object's cell, where its face stands, not the robot's.
    assert hit.cells == (GRID.world_to_cell(face[0], face[1] + 0.1),)
    assert hit.cells != (hit.robot_cell,)


def test_stalled_against_a_wall_of_the_map_it_names_no_low_object():
    # The room's wall above OPEN_SPOT's column: the array's tall points there are the map's.
    x, _ = OPEN_SPOT
    robot = KinematicRobot(GRID, Pose2D(x, OPEN_SPOT[1], -math.pi / 2))
    checker = ProgressChecker(GRID)
    robot.set_body_velocity(CRUISE, 0.0)
    found = []
    for tick in range(round(30.0 / TICK)):
        obs = Observation.read(robot, GRID, tick=tick, sensing=True, goal_active=True)
        if (d := checker.detect(obs)) is not None:
            found.append(d)
        robot.advance(TICK)
    assert found and robot.contacts().bumper
    assert {d.cause for d in found} == {Cause.NO_PROGRESS}


# -- the registry ----------------------------------------------------------------------------


def test_the_registry_in_each_mode_has_exactly_the_detectors_named():
    oracle = build_detectors("oracle")
    assert {name: type(d) for name, d in oracle.detectors.items()} == {
        Cause.WHEELS_OFF_GROUND: WheelsOffGroundDetector,
        Cause.HIGH_CENTRED: HighCentredDetector,
        Cause.DOORWAY_BOUNDARY: OracleDetector,
        Cause.CABLE: OracleDetector,
        Cause.SHEAR_CLIFF: OracleDetector,
        Cause.WHEEL_SLIPPAGE: OracleDetector,
        Cause.SEMI_STATIC_OBJECT: OracleDetector,
        Cause.SMALL_SURFACE_CHANGE: OracleDetector,
        Cause.NO_PROGRESS: ProgressChecker,
    }
    # No argument is oracle mode. A lift counts only while tilted there too: an upright robot
    # with its wheels hanging is the high-centred detector's, never a flip.
    default = build_detectors()
    assert {n: type(d) for n, d in default.detectors.items()} == {
        n: type(d) for n, d in oracle.detectors.items()
    }
    wheels = default.detectors[Cause.WHEELS_OFF_GROUND]
    assert isinstance(wheels, WheelsOffGroundDetector)
    assert wheels.lifted_min_tilt == UPRIGHT_TILT_RAD

    sensors = build_detectors("detectors", grid=GRID)
    assert {name: type(d) for name, d in sensors.detectors.items()} == {
        "wheels_off_ground": WheelsOffGroundDetector,
        "threshold": ThresholdDetector,
        "cable": CableDetector,
        "brush_load": BrushLoadDetector,
        "high_centred": HighCentredDetector,
        "cliff": CliffDetector,
        "progress": ProgressChecker,
        "wheel_slippage": WheelSlippageDetector,
        "surface_change": SurfaceChangeDetector,
    }
    assert all(sensors.oracle(cause) is None for cause in Cause)
    threshold, cable = sensors.detectors["threshold"], sensors.detectors["cable"]
    assert isinstance(threshold, ThresholdDetector) and isinstance(cable, CableDetector)
    assert threshold.ridges is cable.ridges  # one ridge is judged once, for both

    with pytest.raises(ValueError, match="unknown detection mode 'lava'"):
        build_detectors("lava")
    with pytest.raises(ValueError, match="robot's map"):
        build_detectors("detectors")
