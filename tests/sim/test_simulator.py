"""The Simulator: RobotIO contract, determinism, sensors against ground truth, flip, anomalies
added and removed mid-run, and bad anomaly input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.anomalies.cable import Cable
from app.anomalies.doorway import DoorThreshold
from app.anomalies.flip import Flip
from app.maps import GridMap
from app.pipeline.robot_io import RobotIO
from app.sim.simulator import Simulator

# A room above a wall with a two-cell door (cells (5, 4) and (5, 5)), a room below it.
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
ROOM = "\n".join(["############"] + ["#..........#"] * 2 + ["#D.........#"] + ["#..........#"] * 2)
ROOM += "\n############"
HALL = "\n".join(["##############"] + ["#............#"] * 5 + ["#.....D......#"])
HALL += "\n" + "\n".join(["#............#"] * 5 + ["##############"])


@pytest.fixture
def house() -> GridMap:
    return GridMap.from_text(HOUSE, name="house")


@pytest.fixture
def room() -> GridMap:
    return GridMap.from_text(ROOM, name="room")


def robot_state(sim: Simulator) -> np.ndarray:
    pose = sim.true_pose()
    return np.concatenate([[pose.x, pose.y, pose.yaw], sim.position(), sim.robot_qvel()])


def test_simulator_is_a_robot_io(room: GridMap) -> None:
    sim = Simulator(room)
    assert isinstance(sim, RobotIO)
    pose = sim.pose()
    assert (pose.x, pose.y) == pytest.approx(room.cell_to_world(room.dock))
    assert pose.yaw == pytest.approx(0.0, abs=1e-9)
    assert sim.sim_time == 0.0
    sim.step(25)
    assert sim.sim_time == pytest.approx(0.05)


def run_commands(grid: GridMap, seed: int) -> tuple[np.ndarray, np.ndarray]:
    sim = Simulator(grid, seed)
    trajectory, scans = [], []
    for tick in range(120):
        sim.set_body_velocity(0.3, 0.8 * math.sin(tick / 15))
        if tick == 40:
            sim.add_anomaly(Cable(((1, 7), (2, 7), (3, 7))))
        sim.step(25)
        trajectory.append(robot_state(sim))
        scans.append(sim.lidar().ranges)
    return np.asarray(trajectory), np.asarray(scans)


def test_same_map_seed_and_commands_give_a_bit_identical_run(room: GridMap) -> None:
    traj_a, scans_a = run_commands(room, seed=3)
    traj_b, scans_b = run_commands(room, seed=3)
    assert np.array_equal(traj_a, traj_b)
    assert np.array_equal(scans_a, scans_b)
    # The seed drives the sensor noise only, never the physics.
    traj_c, scans_c = run_commands(room, seed=4)
    assert np.array_equal(traj_a, traj_c)
    assert not np.array_equal(scans_a, scans_c)


def test_odometry_and_lidar_agree_with_ground_truth_on_a_straight_drive(room: GridMap) -> None:
    sim = Simulator(room, seed=1, lidar_noise_std=0.005)
    start = sim.true_pose()
    sim.set_body_velocity(0.25, 0.0)
    sim.step(3000)  # 6 s, 1.5 m
    end = sim.true_pose()
    travelled = math.hypot(end.x - start.x, end.y - start.y)
    assert travelled > 1.3
    left, right = sim.odometry()
    # Stated tolerance: odometry within 2 % of the true distance (tyre contact compression
    # makes the effective rolling radius ~1.4 % smaller than the nominal one).
    assert (left + right) / 2 == pytest.approx(travelled, rel=0.02)
    assert abs(left - right) < 0.005
    assert abs(end.yaw) < 0.01

    scan = sim.lidar()
    assert scan.sim_time == pytest.approx(sim.sim_time)
    assert len(scan.angles) >= 90
    # Walls: inner faces at x = 0.35 and 3.85, y = 0.35 and 2.45 (row 0 is the top).
    face_east, face_west, face_north, face_south = 11 * 0.35, 0.35, 6 * 0.35, 0.35
    expected = {
        0.0: face_east - end.x,
        math.pi / 2: face_north - end.y,
        -math.pi: end.x - face_west,
        -math.pi / 2: end.y - face_south,
    }
    for angle, distance in expected.items():
        ray = int(np.argmin(np.abs(np.angle(np.exp(1j * (scan.angles - angle))))))
        # Stated tolerance: 3 cm (5 mm range noise, ray direction within half a ray spacing).
        assert scan.ranges[ray] == pytest.approx(distance, abs=0.03)
    # The robot's own geoms are never seen.
    assert scan.ranges.min() > 0.3


def test_lidar_scans_at_most_at_its_rate(room: GridMap) -> None:
    sim = Simulator(room, lidar_hz=10)
    first = sim.lidar()
    sim.step(25)
    assert sim.lidar() is first
    sim.step(25)
    assert sim.lidar().sim_time == pytest.approx(0.1)


def test_flat_floor_stays_stable_through_a_forward_to_reverse_step(room: GridMap) -> None:
    sim = Simulator(room)
    sim.set_body_velocity(0.3, 0.0)
    worst_tilt, worst_z = 0.0, 0.0
    for tick in range(80):
        if tick == 40:
            sim.set_body_velocity(-0.3, 0.0)
        sim.step(25)
        worst_tilt = max(worst_tilt, sim.tilt())
        worst_z = max(worst_z, abs(float(sim.position()[2])))
        assert all(sim.wheel_contacts())
    assert worst_tilt < math.radians(5)
    assert worst_z < 0.01
    assert sim.body_velocity()[0] == pytest.approx(-0.3, abs=0.03)


def test_set_wheel_speeds_turns_in_place(room: GridMap) -> None:
    sim = Simulator(room)
    start = sim.true_pose()
    sim.set_wheel_speeds(-0.1, 0.1)
    sim.step(500)
    end = sim.true_pose()
    assert math.hypot(end.x - start.x, end.y - start.y) < 0.01
    # 0.2 m/s differential over a 0.2 m track: about 1 rad/s, counter-clockwise.
    assert sim.body_velocity()[1] == pytest.approx(1.0, rel=0.1)


@pytest.mark.parametrize("direction", [1, -1])
def test_flip_tips_the_robot_over_and_right_robot_lets_it_drive_again(direction: int) -> None:
    sim = Simulator(GridMap.from_text(HALL))
    sim.step(100)
    sim.add_anomaly(Flip(direction=direction))
    sim.step(100)  # 0.2 s
    assert sim.tilt() > 0.4
    sim.step(900)
    assert sim.tilt() > 2.8  # on its back
    assert sim.contacts().wheels_on_floor == (False, False)
    before = sim.true_pose()
    sim.set_body_velocity(0.3, 0.0)
    sim.step(1500)
    after = sim.true_pose()
    assert math.hypot(after.x - before.x, after.y - before.y) < 0.03

    sim.right_robot()
    assert sim.tilt() < 0.01
    assert sim.anomalies() == []
    assert (sim.true_pose().x, sim.true_pose().y) == pytest.approx((after.x, after.y))
    start = sim.true_pose()
    sim.step(1000)
    end = sim.true_pose()
    assert math.hypot(end.x - start.x, end.y - start.y) > 0.5
    assert sim.tilt() < 0.1
    assert sim.warnings() == {}


@pytest.mark.parametrize(
    "spec",
    [
        DoorThreshold((5, 4)),
        DoorThreshold((5, 5), profile="box"),
        Cable(((7, 2), (7, 3), (7, 4), (8, 4))),
        Flip(),
    ],
    ids=["threshold", "threshold_box", "cable", "flip"],
)
def test_adding_and_removing_an_anomaly_keeps_pose_and_velocities(
    house: GridMap, spec: DoorThreshold | Cable | Flip
) -> None:
    sim = Simulator(house)
    sim.set_body_velocity(0.25, 0.5)
    sim.step(300)
    before = robot_state(sim)
    anomaly_id = sim.add_anomaly(spec)
    assert np.array_equal(robot_state(sim), before)
    assert [a.id for a in sim.anomalies()] == [anomaly_id]
    sim.step(10)
    before = robot_state(sim)
    sim.remove_anomaly(anomaly_id)
    assert np.array_equal(robot_state(sim), before)
    assert sim.anomalies() == []
    sim.step(100)
    assert sim.warnings() == {}


def test_threshold_spans_the_door_opening_jamb_to_jamb(house: GridMap) -> None:
    sim = Simulator(house)
    sim.add_anomaly(DoorThreshold((5, 5)))
    strip = sim.anomalies()[0].strip
    assert strip is not None
    # The opening is columns 4-5 (x 1.40-2.10) in the wall row 5 (y 1.40-1.75).
    assert strip.x == pytest.approx(1.75)
    assert strip.y == pytest.approx(1.575)
    assert strip.yaw == pytest.approx(0.0)
    assert strip.length == pytest.approx(0.70 + 0.02)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (DoorThreshold((20, 3)), "outside the map"),
        (DoorThreshold((0, 3)), "inside a wall"),
        (DoorThreshold((3, 4)), "the dock"),
        (DoorThreshold((2, 2)), "not in a doorway"),
        (DoorThreshold((5, 4), height_m=-0.01), "height_m"),
        (Cable(((7, 2), (7, 4))), "not 4-neighbours"),
        (Cable(((7, 1), (7, 0))), "inside a wall"),
        (Cable(((3, 5), (3, 4))), "the dock"),
        (Cable(((7, 2),)), "2-10 cells"),
        (Cable(((7, 2), (7, 3), (7, 2))), "repeat"),
        (Flip(direction=2), "direction"),
    ],
)
def test_bad_anomaly_input_is_rejected_and_the_sim_is_unchanged(
    house: GridMap, spec: DoorThreshold | Cable | Flip, message: str
) -> None:
    sim = Simulator(house)
    sim.set_body_velocity(0.1, 0.0)
    sim.step(50)
    before = robot_state(sim)
    nbody, ngeom = sim.model.nbody, sim.model.ngeom
    with pytest.raises(ValueError, match=message):
        sim.add_anomaly(spec)
    assert np.array_equal(robot_state(sim), before)
    assert (sim.model.nbody, sim.model.ngeom) == (nbody, ngeom)
    assert sim.anomalies() == []


def test_an_anomaly_under_the_robot_is_rejected(house: GridMap) -> None:
    sim = Simulator(house)
    sim.set_body_velocity(0.3, 0.0)
    sim.step(600)  # 0.36 m east of the dock: into cell (3, 5)
    sim.stop()
    assert house.world_to_cell(sim.true_pose().x, sim.true_pose().y) == (3, 5)
    with pytest.raises(ValueError, match="robot stands on it"):
        sim.add_anomaly(Cable(((2, 5), (3, 5), (4, 5))))
    assert sim.anomalies() == []


def test_removing_an_unknown_anomaly_is_a_key_error(room: GridMap) -> None:
    with pytest.raises(KeyError):
        Simulator(room).remove_anomaly(7)


def test_bumper_presses_against_a_wall_and_snapshot_reports_it(room: GridMap) -> None:
    sim = Simulator(room)
    assert not sim.contacts().bumper
    sim.set_body_velocity(0.3, 0.0)
    sim.step(7000)  # 14 s east: well into the east wall
    contacts = sim.contacts()
    assert contacts.bumper
    assert contacts.wheels_on_floor == (True, True)
    snap = sim.snapshot()
    assert snap.bumper and not snap.jammed
    assert snap.sim_time == pytest.approx(14.0)
    assert snap.pose.x == pytest.approx(11 * 0.35 - sim.params.radius, abs=0.01)
    assert abs(snap.velocity[0]) < 0.01
