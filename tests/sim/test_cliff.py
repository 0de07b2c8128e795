"""Cliff anomaly: a real hole in the MuJoCo floor; the robot that drives over its edge falls in,
and the cliff sensors at its front read no floor over it first."""

from __future__ import annotations

import pytest

from app.anomalies.cliff import Cliff
from app.maps import GridMap
from app.pipeline.robot_io import CLIFF_SENSOR_RANGE_M
from app.sim import constants as names
from app.sim.simulator import Simulator

ROOM = "\n".join(["############"] + ["#..........#"] * 3 + ["#D.........#"] + ["#..........#"] * 3)
ROOM += "\n############"


@pytest.fixture
def room() -> GridMap:
    return GridMap.from_text(ROOM, name="room")


def floor_geoms(sim: Simulator) -> list[str]:
    model = sim.model
    names_ = [model.geom(i).name for i in range(model.ngeom)]
    return [n for n in names_ if n == names.FLOOR_GEOM or n.startswith(names.FLOOR_TILE_PREFIX)]


def test_the_robot_driven_over_the_edge_falls_in_after_the_sensors_read_it(room: GridMap):
    sim = Simulator(room)
    hole = (room.dock[0], room.dock[1] + 3)
    sim.add_anomaly(Cliff(hole))
    edge_x = room.cell_to_world(hole)[0] - room.cell_size / 2
    sim.set_body_velocity(0.3, 0.0)
    first_read_x = fell_at = None
    for _ in range(round(8.0 / 0.05)):
        sim.step(25)
        ranges = sim.cliff_sensors().ranges
        if first_read_x is None and max(ranges) >= CLIFF_SENSOR_RANGE_M:
            first_read_x = sim.true_pose().x
        if fell_at is None and sim.tilt() > 1.0:
            fell_at = sim.true_pose().x
    assert first_read_x is not None and fell_at is not None
    # The front sensors are over the edge while the caster (0.13 m ahead) is still on the floor.
    assert edge_x - 0.17 < first_read_x < edge_x - 0.13
    assert fell_at > first_read_x + 0.03
    # Nose down in the hole, both wheels off the floor.
    assert sim.position()[2] < -0.05
    assert sim.wheel_contacts() == (False, False)


def test_flat_floor_reads_the_sensor_height_and_tiles_carry_the_robot_as_the_plane(room: GridMap):
    plain, holed = Simulator(room), Simulator(room)
    holed.add_anomaly(Cliff((1, 10)))  # far from the lane driven
    assert floor_geoms(plain) == [names.FLOOR_GEOM]
    assert names.FLOOR_GEOM not in floor_geoms(holed) and len(floor_geoms(holed)) >= 4
    for sim in (plain, holed):
        sim.set_body_velocity(0.3, 0.0)
        sim.step(1500)
    for sim in (plain, holed):
        assert max(sim.cliff_sensors().ranges) < 0.035
        assert sim.tilt() < 0.03
    # The same drive on boxes as on the plane, within a millimetre.
    assert abs(plain.true_pose().x - holed.true_pose().x) < 1e-3
    assert abs(plain.true_pose().y - holed.true_pose().y) < 1e-3


def test_removing_the_cliff_lays_the_plane_again_and_refusals_leave_the_floor(room: GridMap):
    sim = Simulator(room)
    with pytest.raises(ValueError, match="the dock"):
        sim.add_anomaly(Cliff(room.dock))
    sim.set_body_velocity(0.3, 0.0)
    sim.step(500)  # a second east, into the next cell
    sim.stop()
    with pytest.raises(ValueError, match="the robot stands on that cell"):
        sim.add_anomaly(Cliff((room.dock[0], room.dock[1] + 1)))
    with pytest.raises(ValueError, match="the robot stands on it"):
        sim.add_anomaly(Cliff((room.dock[0] - 1, room.dock[1] + 1)))
    with pytest.raises(ValueError, match="depth_m"):
        sim.add_anomaly(Cliff((2, 5), depth_m=0.01))
    assert floor_geoms(sim) == [names.FLOOR_GEOM]
    first = sim.add_anomaly(Cliff((2, 5)))
    second = sim.add_anomaly(Cliff((2, 7)))
    with pytest.raises(ValueError, match="already has a hole"):
        sim.add_anomaly(Cliff((2, 7)))
    (rim,) = [a.vertices for a in sim.anomalies() if a.id == first]
    assert rim.shape == (4, 3)
    sim.remove_anomaly(first)
    assert names.FLOOR_GEOM not in floor_geoms(sim)
    sim.remove_anomaly(second)
    assert floor_geoms(sim) == [names.FLOOR_GEOM]
    assert sim.anomalies() == []


def test_a_person_sets_a_fallen_robot_down_beside_the_hole(room: GridMap):
    sim = Simulator(room)
    hole = (room.dock[0], room.dock[1] + 3)
    sim.add_anomaly(Cliff(hole))
    sim.set_body_velocity(0.3, 0.0)
    sim.step(2000)  # 4 s: over the edge and in
    assert sim.tilt() > 1.0
    sim.stop()
    sim.right_robot()
    sim.step(250)
    pose = sim.true_pose()
    assert room.world_to_cell(pose.x, pose.y) != hole
    assert sim.tilt() < 0.05 and sim.wheel_contacts() == (True, True)
    assert abs(sim.position()[2]) < 0.01
