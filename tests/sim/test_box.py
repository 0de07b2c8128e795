"""Box anomaly: a free body too heavy for the robot, which stalls against it, bumper pressed."""

from __future__ import annotations

import pytest

from app.anomalies.box import Box
from app.maps import GridMap
from app.sim.simulator import Simulator

ROOM = "\n".join(["############"] + ["#..........#"] * 3 + ["#D.........#"] + ["#..........#"] * 3)
ROOM += "\n############"


@pytest.fixture
def room() -> GridMap:
    return GridMap.from_text(ROOM, name="room")


def test_the_robot_cannot_push_the_box(room: GridMap) -> None:
    sim = Simulator(room)
    box_id = sim.add_anomaly(Box((room.dock[0], room.dock[1] + 3)))
    (start,) = [a.vertices.mean(axis=0) for a in sim.anomalies() if a.id == box_id]
    sim.set_body_velocity(0.3, 0.0)
    bumped_at = None
    for _ in range(round(15.0 / 0.05)):
        sim.step(25)
        if bumped_at is None and sim.bumper():
            bumped_at = sim.sim_time
    (active,) = sim.anomalies()
    assert active.kind == "box" and active.vertices.shape == (4, 3)
    moved = float(abs(active.vertices.mean(axis=0)[:2] - start[:2]).max())
    assert bumped_at is not None and bumped_at < 5.0
    assert sim.bumper()
    # ~10 s of full wheel torque against it: MuJoCo's soft friction lets it creep a few mm.
    assert moved < 0.02
    box_face = room.cell_to_world((room.dock[0], room.dock[1] + 3))[0] - 0.11
    assert sim.true_pose().x < box_face - sim.params.radius + 0.02
    assert sim.warnings() == {}


def test_a_box_is_refused_where_it_cannot_stand(room: GridMap) -> None:
    sim = Simulator(room)
    with pytest.raises(ValueError, match="inside a wall"):
        sim.add_anomaly(Box((0, 0)))
    sim.set_body_velocity(0.3, 0.0)
    sim.step(500)  # a second east, into the next cell
    sim.stop()
    with pytest.raises(ValueError, match="the robot stands on it"):
        sim.add_anomaly(Box((room.dock[0], room.dock[1] + 1)))
    with pytest.raises(ValueError, match="size_m"):
        sim.add_anomaly(Box((2, 5), size_m=0.5))
    assert sim.anomalies() == []
    sim.remove_anomaly(sim.add_anomaly(Box((2, 5))))
    assert sim.anomalies() == []
