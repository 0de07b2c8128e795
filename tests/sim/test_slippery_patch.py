"""Slippery patch: a frictionless film the wheels cannot grip, really slipping in MuJoCo."""

from __future__ import annotations

import pytest

from app.anomalies.slippery_patch import SlipperyPatch
from app.maps import GridMap
from app.pipeline.detection.slippage import HALF_TRACK_M
from app.pipeline.robot_io import Pose2D
from app.sim.robot import VacuumParams
from app.sim.simulator import Simulator

# A room three cells deep: the dock at the west end, a patch against the east wall.
CORRIDOR = "\n".join(["#######", "#.....#", "#D....#", "#.....#", "#######"])
PATCH_CELL = (2, 5)
TICK = 25  # physics steps of a 50 ms control tick


@pytest.fixture
def corridor() -> GridMap:
    return GridMap.from_text(CORRIDOR, name="corridor")


def drive(sim: Simulator, v: float, w: float, seconds: float) -> None:
    sim.set_body_velocity(v, w)
    sim.step(round(seconds / 0.002))


def on_patch(sim: Simulator, grid: GridMap) -> bool:
    """Both drive wheels (their outer edges) over the patch cell."""
    x0 = grid.cell_to_world(PATCH_CELL)[0] - grid.cell_size / 2
    return sim.true_pose().x - 0.01 > x0


def slide_onto_the_patch(grid: GridMap) -> Simulator:
    """Drive east at cruise until both wheels are on the patch."""
    sim = Simulator(grid)
    sim.add_anomaly(SlipperyPatch(PATCH_CELL))
    sim.set_body_velocity(0.3, 0.0)
    for _ in range(400):
        sim.step(TICK)
        if on_patch(sim, grid):
            break
    assert on_patch(sim, grid)
    return sim


def test_on_the_patch_the_robot_cannot_brake_and_slides_into_the_wall(corridor: GridMap):
    sim = slide_onto_the_patch(corridor)
    v0 = sim.body_velocity()[0]
    assert v0 > 0.2  # it mounted the 1 mm edge on its momentum
    sim.set_body_velocity(0.0, 0.0)  # the wheels stop at once, the body does not
    wall = corridor.cell_to_world(PATCH_CELL)[0] + corridor.cell_size / 2
    reach = 0.0
    for _ in range(40):
        sim.step(TICK)
        reach = max(reach, sim.true_pose().x + sim.params.radius)
        if sim.bumper():
            break
        assert sim.body_velocity()[0] > 0.9 * v0
    # It stopped only where its rim met the east wall, and bounced off it.
    assert sim.bumper() and reach == pytest.approx(wall, abs=0.005)
    drive(sim, 0.0, 0.0, 0.5)
    rebound = sim.body_velocity()[0]
    assert -0.1 < rebound < -0.01
    drive(sim, 0.0, 0.0, 1.0)  # nothing slows the rebound either
    assert sim.body_velocity()[0] == pytest.approx(rebound, abs=0.003)
    assert sim.warnings() == {}


def test_on_the_patch_the_wheels_turn_and_the_robot_does_not_follow(corridor: GridMap):
    sim = slide_onto_the_patch(corridor)
    drive(sim, 0.0, 0.0, 1.0)  # against the wall and back: gliding slowly west
    v, yaw, odo = sim.body_velocity()[0], sim.true_pose().yaw, sim.odometry()
    drive(sim, 0.0, 1.8, 1.0)  # turning in place
    turned = sim.odometry()
    assert turned[0] - odo[0] < -0.15 and turned[1] - odo[1] > 0.15
    assert abs(sim.true_pose().yaw - yaw) < 0.02
    drive(sim, 0.3, 0.0, 1.0)  # driving forward
    ahead = sim.odometry()
    assert ahead[0] - turned[0] > 0.25 and ahead[1] - turned[1] > 0.25
    assert sim.body_velocity()[0] == pytest.approx(v, abs=0.005)
    # Spinning free, the motors need almost no torque (against a box they read 0.6 N m).
    assert max(abs(t) for t in sim.motor_loads().wheel_torque_nm) < 0.1
    assert sim.wheel_contacts() == (True, True) and sim.wheel_drop() == (False, False)


def test_off_the_patch_the_same_commands_move_it(corridor: GridMap):
    sim = Simulator(corridor)
    start = sim.true_pose()
    drive(sim, 0.2, 0.0, 2.0)
    assert sim.true_pose().x - start.x > 0.35


def test_the_patch_is_a_thin_slab_over_its_cell(corridor: GridMap):
    sim = Simulator(corridor)
    patch_id = sim.add_anomaly(SlipperyPatch(PATCH_CELL))
    (active,) = sim.anomalies()
    assert active.id == patch_id and active.kind == "slippery_patch"
    x, y = corridor.cell_to_world(PATCH_CELL)
    half = corridor.cell_size / 2
    assert active.vertices[:, 0].min() == pytest.approx(x - half)
    assert active.vertices[:, 1].max() == pytest.approx(y + half)
    assert active.vertices[:, 2] == pytest.approx([0.001] * 4)
    with pytest.raises(ValueError, match="is the dock"):
        sim.add_anomaly(SlipperyPatch(corridor.dock))
    beside = (corridor.dock[0], corridor.dock[1] + 1)
    start = corridor.cell_to_world(beside)
    on_it = Simulator(corridor, start=Pose2D(start[0], start[1], 0.0))
    with pytest.raises(ValueError, match="the robot stands on it"):
        on_it.add_anomaly(SlipperyPatch(beside))
    sim.remove_anomaly(patch_id)
    assert sim.anomalies() == []


def test_a_person_sets_the_robot_down_off_the_patch(corridor: GridMap):
    sim = slide_onto_the_patch(corridor)
    drive(sim, 0.0, 0.0, 1.0)
    sim.right_robot()
    pose = sim.true_pose()
    assert corridor.world_to_cell(pose.x, pose.y) == (2, 4)
    drive(sim, -0.2, 0.0, 1.0)  # and from there it drives again
    assert sim.true_pose().x < pose.x - 0.15


def test_the_detector_knows_the_robots_half_track():
    assert VacuumParams().half_track == HALF_TRACK_M
