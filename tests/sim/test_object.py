"""Object anomaly: a low heavy body the robot can neither push nor climb, below the lidar."""

from __future__ import annotations

import numpy as np

from app.anomalies import AnomalyEntry
from app.anomalies.object import OBJECT
from app.maps import GridMap
from app.sim.simulator import Simulator

ROOM = "\n".join(["############"] + ["#..........#"] * 3 + ["#D.........#"] + ["#..........#"] * 3)
ROOM += "\n############"


def test_the_robot_neither_pushes_nor_climbs_it_and_the_lidar_does_not_see_it() -> None:
    room = GridMap.from_text(ROOM, name="room")
    cell = (room.dock[0], room.dock[1] + 3)
    sim = Simulator(room)
    z0 = float(sim.position()[2])
    sim.add_anomaly(OBJECT.sim_spec(AnomalyEntry.make("object", [cell]), validate_on=room))
    (active,) = sim.anomalies()
    start = active.vertices.mean(axis=0)
    assert float(active.vertices[:, 2].max()) < 0.08  # its top, under the lidar's 0.10 m
    x_face = room.cell_to_world(cell)[0] - 0.11
    # The lidar looks straight over it: nothing ahead nearer than the east wall.
    sim.step(25)
    scan = sim.lidar()
    ahead = np.abs(scan.angles) < np.radians(5)
    assert float(scan.ranges[ahead].min()) > x_face - sim.true_pose().x + 0.2
    sim.set_body_velocity(0.3, 0.0)
    for _ in range(round(12.0 / 0.05)):
        sim.step(25)
    assert sim.bumper()
    (active,) = sim.anomalies()
    assert float(np.abs(active.vertices.mean(axis=0)[:2] - start[:2]).max()) < 0.02
    assert sim.true_pose().x < x_face - sim.params.radius + 0.02  # still in front of it
    # Not climbing it: the body does not rise (it pitches a few degrees, pressed against it).
    assert float(sim.position()[2]) - z0 < 0.005 and sim.tilt() < 0.15
    assert sim.warnings() == {}
