"""The vacuum's senses behind RobotIO: the forward floor-ranging array against the world's
geometry (floor, walls, a door threshold, a cable), its seeded noise and sample grid, the motor
loads (free, pushing a cable, jammed on one) and the localisation error of `pose()`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.anomalies.cable import Cable
from app.anomalies.doorway import DoorThreshold
from app.maps import GridMap
from app.pipeline.robot_io import FloorScan, Pose2D
from app.sim.simulator import Simulator
from app.sim.world import WallBox

ROOM = "\n".join(["############"] + ["#..........#"] * 3 + ["#D.........#"] + ["#..........#"] * 3)
ROOM += "\n############"
# A room above a wall with a two-cell (0.7 m) door at cells (5, 4) and (5, 5), a room below.
HOUSE = """
##########
#........#
#........#
#...D....#
#........#
####..####
#........#
#........#
#........#
##########
"""
# North-south across the robot's path east from the dock, as in test_cable.py.
CABLE = Cable(tuple((r, 4) for r in range(2, 8)))
TICK = 25
ROWS = 3
CRUISE = 0.3


@pytest.fixture
def room() -> GridMap:
    return GridMap.from_text(ROOM, name="room")


@pytest.fixture
def house() -> GridMap:
    return GridMap.from_text(HOUSE, name="house")


def world_rays(sim: Simulator, scan: FloorScan) -> tuple[np.ndarray, np.ndarray]:
    """World origins and directions of a sweep's rays, from the kinematics it was cast with
    (the last step's: the sweep was taken at the step boundary the sim now stands on)."""
    body = sim.model.body("vacuum").id
    rot = sim.data.xmat[body].reshape(3, 3)
    return sim.data.xpos[body] + scan.origins @ rot.T, scan.directions @ rot.T


def world_hits(sim: Simulator, scan: FloorScan) -> np.ndarray:
    origins, dirs = world_rays(sim, scan)
    return origins + scan.ranges[:, None] * dirs


def expected_ranges(
    origins: np.ndarray, dirs: np.ndarray, walls: tuple[WallBox, ...]
) -> np.ndarray:
    """Ground truth from the geometry alone: the nearest of the floor plane and the wall boxes."""
    best = np.full(len(dirs), np.inf)
    down = dirs[:, 2] < 0
    best[down] = -origins[down, 2] / dirs[down, 2]
    for box in walls:
        lo = np.array([box.x - box.half_x, box.y - box.half_y, 0.0])
        hi = np.array([box.x + box.half_x, box.y + box.half_y, box.height])
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - origins) / dirs, (hi - origins) / dirs
        near = np.fmax.reduce(np.fmin(t1, t2), axis=1)
        far = np.fmin.reduce(np.fmax(t1, t2), axis=1)
        hit = (near <= far) & (far >= 0)
        best = np.where(hit & (near >= 0), np.minimum(best, near), best)
    return best


def drive(sim: Simulator, speed: float, ticks: int) -> list[FloorScan]:
    sim.set_body_velocity(speed, 0.0)
    scans = []
    for _ in range(ticks):
        sim.step(TICK)
        scans.append(sim.floor_scan())
    return scans


# -- floor ranging: geometry ---------------------------------------------------------------------


def test_flat_floor_rays_land_on_the_floor_at_their_rows(room: GridMap) -> None:
    # Off the dock, whose decal the rays would see (1 mm).
    sim = Simulator(room, floor_noise_std=0.0, start=Pose2D(2.0, 1.4, 0.3))
    sim.step(250)  # settled on its suspension
    scan = sim.floor_scan()
    n = len(scan.ranges)
    assert scan.origins.shape == scan.directions.shape == (n, 3) and n == ROWS * 32
    assert np.allclose(np.linalg.norm(scan.directions, axis=1), 1.0)
    origins, dirs = world_rays(sim, scan)
    assert np.allclose(scan.ranges, expected_ranges(origins, dirs, sim.walls), atol=1e-9)
    hits = world_hits(sim, scan)
    assert np.abs(hits[:, 2]).max() < 1e-9
    # Three straight rows across the robot, 0.05-0.35 m ahead of the bumper, wider than it.
    pose = sim.true_pose()
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    dx, dy = hits[:, 0] - pose.x, hits[:, 1] - pose.y
    ahead = (c * dx + s * dy).reshape(ROWS, 32) - sim.params.radius
    # Nominal rows; the far ones land ~1 cm long because the robot rests pitched 0.3 deg.
    assert ahead.mean(axis=1) == pytest.approx([0.05, 0.20, 0.35], abs=0.012)
    assert np.ptp(ahead, axis=1).max() < 0.002
    lateral = (-s * dx + c * dy).reshape(ROWS, 32)
    assert lateral.min() < -sim.params.radius and lateral.max() > sim.params.radius


def test_walls_are_hit_where_the_map_has_them(room: GridMap) -> None:
    # Facing the east wall at a slant, the far rows' right-hand rays reach it.
    east = max(box.x - box.half_x for box in Simulator(room).walls)
    start = Pose2D(east - 0.5, 1.5, math.radians(20))
    sim = Simulator(room, floor_noise_std=0.0, start=start)
    sim.step(250)
    scan = sim.floor_scan()
    origins, dirs = world_rays(sim, scan)
    assert np.allclose(scan.ranges, expected_ranges(origins, dirs, sim.walls), atol=1e-9)
    hits = world_hits(sim, scan)
    on_wall = hits[:, 2] > 1e-6
    assert 0 < on_wall.sum() < len(hits)
    assert np.allclose(hits[on_wall, 0], east, atol=1e-6)
    assert np.abs(hits[~on_wall, 2]).max() < 1e-9


def test_a_door_threshold_ahead_reads_a_raised_straight_line_across(house: GridMap) -> None:
    probe = Simulator(house)
    probe.add_anomaly(DoorThreshold((5, 4)))
    strip = probe.anomalies()[0].strip
    assert strip is not None and strip.yaw == 0.0
    # Square to the strip, 0.7 m above it, driving south through the middle of the door.
    sim = Simulator(house, floor_noise_std=0.0, start=Pose2D(strip.x, strip.y + 0.7, -math.pi / 2))
    sim.add_anomaly(DoorThreshold((5, 4)))
    peaks = np.zeros(ROWS * 32)
    lines = 0
    sim.set_body_velocity(CRUISE, 0.0)
    # Until the bumper reaches the ridge's foot: every row has passed over its crest by then.
    while sim.true_pose().y - sim.params.radius > strip.y + 0.035:
        sim.step(TICK)
        hits = world_hits(sim, sim.floor_scan())
        peaks = np.maximum(peaks, hits[:, 2])
        for row in hits.reshape(ROWS, 32, 3):
            raised = row[:, 2] > 0.008
            if raised.all():
                # All 32 rays of the row on the ridge, on one line along the strip (the robot
                # drives square to it), within its base.
                lines += 1
                assert np.ptp(row[:, 1]) < 0.002
                assert abs(float(row[:, 1].mean()) - strip.y) < 0.03
    assert lines >= 4
    # Every ray passes over the ridge; sampled every 15 mm of travel, its peak lands within
    # 7.5 mm of the 22 mm crest, 16.5-22 mm up the 36 deg flank.
    assert peaks.min() > 0.016 and peaks.max() > 0.020 and peaks.max() <= 0.0221


def test_a_cable_ahead_reads_raised_hits_only_the_flex_cast_can_see(room: GridMap) -> None:
    sim = Simulator(room, floor_noise_std=0.0)
    sim.add_anomaly(CABLE)
    cable_x = float(sim.anomalies()[0].vertices[:, 0].mean())  # type: ignore[index]
    peaks = np.zeros(ROWS * 32)
    sim.set_body_velocity(CRUISE, 0.0)
    while sim.true_pose().x + sim.params.radius < cable_x - 0.03:
        sim.step(TICK)
        hits = world_hits(sim, sim.floor_scan())
        raised = hits[:, 2] > 0.008
        # A flex is invisible to mj_multiRay: raised hits here come from mj_rayFlex, on the cable.
        assert np.allclose(hits[raised, 0], cable_x, atol=0.015)
        peaks = np.maximum(peaks, hits[:, 2])
    assert peaks.min() > 0.012 and 0.018 < float(np.median(peaks)) < 0.021
    assert not sim.jammed


# -- floor ranging: noise and sampling -----------------------------------------------------------


def sweeps(grid: GridMap, seed: int, **kwargs: float) -> np.ndarray:
    sim = Simulator(grid, seed, **kwargs)  # type: ignore[arg-type]
    return np.asarray([scan.ranges for scan in drive(sim, 0.2, 10)])


def test_floor_noise_is_seeded_and_of_the_given_std(room: GridMap) -> None:
    a, b, other = sweeps(room, 3), sweeps(room, 3), sweeps(room, 4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, other)
    exact = sweeps(room, 3, floor_noise_std=0.0)
    assert np.std(a - exact) == pytest.approx(0.003, rel=0.1)
    assert np.std(sweeps(room, 3, floor_noise_std=0.006) - exact) == pytest.approx(0.006, rel=0.1)


def robot_run(grid: GridMap, read_floor: bool, **kwargs: float) -> tuple[np.ndarray, np.ndarray]:
    """A weaving drive over a cable with a lidar read per tick; poses and scans."""
    sim = Simulator(grid, 5, **kwargs)  # type: ignore[arg-type]
    sim.add_anomaly(CABLE)
    poses, scans = [], []
    for tick in range(100):
        sim.set_body_velocity(0.15, 0.6 * math.sin(tick / 12))
        sim.step(TICK)
        if read_floor:
            for _ in range(3):
                sim.floor_scan()
        pose = sim.true_pose()
        poses.append([pose.x, pose.y, pose.yaw, *sim.robot_qvel()])
        scans.append(sim.lidar().ranges)
    return np.asarray(poses), np.asarray(scans)


def test_reading_or_changing_the_floor_scan_changes_nothing_else(room: GridMap) -> None:
    poses, scans = robot_run(room, read_floor=False)
    # Without floor noise nothing is drawn for it: a shared random stream would show here.
    for other in (
        robot_run(room, read_floor=True),
        robot_run(room, read_floor=True, floor_noise_std=0.0),
    ):
        assert np.array_equal(poses, other[0])
        assert np.array_equal(scans, other[1])


def test_the_floor_scan_is_sampled_on_the_20_hz_grid_in_step(room: GridMap) -> None:
    even = Simulator(room, 2)
    odd = Simulator(room, 2)
    assert even.floor_scan().sim_time == 0.0
    for sim in (even, odd):
        sim.set_body_velocity(0.2, 0.3)
    times, ranges = [], []
    for _ in range(8):
        even.step(TICK)
        times.append(even.floor_scan().sim_time)
        ranges.append(even.floor_scan().ranges)
    assert times == pytest.approx([0.05 * k for k in range(1, 9)])
    odd_ranges = []
    for chunk in (7, 18, 13, 12, 1, 24, 20, 5, 25, 10, 15, 25, 25):  # the same 200 steps
        before = odd.floor_scan()
        odd.step(chunk)
        if odd.floor_scan() is not before:
            odd_ranges.append(odd.floor_scan().ranges)
    assert np.array_equal(np.asarray(ranges), np.asarray(odd_ranges))
    # What a reader gets cannot be changed under another reader's feet.
    scan = odd.floor_scan()
    assert not any(a.flags.writeable for a in (scan.origins, scan.directions, scan.ranges))


# -- motor loads ---------------------------------------------------------------------------------


def test_motor_loads_free_pushing_and_jammed(room: GridMap) -> None:
    free = Simulator(room)
    drive(free, CRUISE, 40)
    loads = free.motor_loads()
    assert loads.brush_load == 0.0
    assert loads.wheel_torque_limit_nm == pytest.approx(0.6)
    assert max(abs(t) for t in loads.wheel_torque_nm) < 0.1

    pushing = Simulator(room)
    pushing.add_anomaly(CABLE)
    pushing.set_body_velocity(0.1, 0.0)
    brush = []
    for _ in range(280):  # 14 s: reaches the cable at ~9.5 s and pushes it
        pushing.step(TICK)
        brush.append(pushing.motor_loads().brush_load)
    assert not pushing.jammed
    assert 0.0 < max(brush) < 0.5
    assert max(brush[:150]) == 0.0  # nothing before the cable reaches the brush

    jammed = Simulator(room)
    jammed.add_anomaly(CABLE)
    drive(jammed, CRUISE, 100)
    assert jammed.jammed
    loads = jammed.motor_loads()
    assert loads.brush_load > 0.9
    assert min(loads.wheel_torque_nm) > 0.95 * loads.wheel_torque_limit_nm


# -- pose error ----------------------------------------------------------------------------------


def pose_errors(grid: GridMap, seed: int, reads: int = 1, **kwargs: float) -> np.ndarray:
    """(ticks, 3) pose() - true_pose() at rest, 120 s of sim time."""
    sim = Simulator(grid, seed, **kwargs)  # type: ignore[arg-type]
    out = []
    for _ in range(2400):
        sim.step(TICK)
        for _ in range(reads):
            pose = sim.pose()
        true = sim.true_pose()
        out.append(
            [pose.x - true.x, pose.y - true.y, math.remainder(pose.yaw - true.yaw, math.tau)]
        )
    return np.asarray(out)


def test_no_pose_noise_gives_the_true_pose_exactly(room: GridMap) -> None:
    sim = Simulator(room)
    sim.set_body_velocity(CRUISE, 0.5)
    for _ in range(20):
        sim.step(TICK)
        assert sim.pose() == sim.true_pose()


def test_pose_noise_has_its_std_drifts_slowly_and_is_seeded(room: GridMap) -> None:
    errors = pose_errors(room, 1, pose_noise_m=0.05)
    assert np.all(errors[:, 2] == 0.0)
    xy = errors[:, :2]
    assert 0.025 < float(np.std(xy)) < 0.08
    # Slowly varying: 5 mm tick to tick against a 50 mm std, still correlated a second later.
    assert float(np.abs(np.diff(xy, axis=0)).mean()) < 0.01
    lag = 20
    corr = np.corrcoef(xy[:-lag].ravel(), xy[lag:].ravel())[0, 1]
    assert corr > 0.5
    assert np.array_equal(errors, pose_errors(room, 1, reads=4, pose_noise_m=0.05))
    assert not np.array_equal(errors, pose_errors(room, 2, pose_noise_m=0.05))


def test_heading_noise_alone_leaves_the_position_true(room: GridMap) -> None:
    errors = pose_errors(room, 1, heading_noise_rad=0.02)
    assert np.all(errors[:, :2] == 0.0)
    assert 0.01 < float(np.std(errors[:, 2])) < 0.032
    assert np.array_equal(errors, pose_errors(room, 1, heading_noise_rad=0.02))


def test_pose_noise_leaves_the_lidar_and_the_physics_alone(room: GridMap) -> None:
    poses, scans = robot_run(room, read_floor=False)
    noisy = robot_run(room, read_floor=False, pose_noise_m=0.05, heading_noise_rad=0.02)
    assert np.array_equal(poses, noisy[0])
    assert np.array_equal(scans, noisy[1])
