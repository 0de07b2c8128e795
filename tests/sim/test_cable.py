"""Cable anomaly: the robot gets entangled running over it at cruise speed, pushes it with its
front at push speed, and is freed by `release_entanglement()`."""

from __future__ import annotations

import numpy as np
import pytest

from app.anomalies.cable import Cable
from app.maps import GridMap
from app.sim.simulator import Simulator

ROOM = "\n".join(["############"] + ["#..........#"] * 3 + ["#D.........#"] + ["#..........#"] * 3)
ROOM += "\n############"
# A cable lying north-south through column 4, across the robot's path east from the dock.
CABLE = Cable(tuple((r, 4) for r in range(2, 8)))


@pytest.fixture
def room() -> GridMap:
    return GridMap.from_text(ROOM, name="room")


def x_progress(sim: Simulator, speed: float, seconds: float) -> list[float]:
    sim.set_body_velocity(speed, 0.0)
    xs = []
    for _ in range(round(seconds / 0.05)):
        sim.step(25)
        xs.append(sim.true_pose().x)
    return xs


def test_cable_lies_through_its_cells(room: GridMap) -> None:
    sim = Simulator(room)
    cable_id = sim.add_anomaly(CABLE)
    (active,) = sim.anomalies()
    assert active.id == cable_id and active.kind == "cable"
    vertices = active.vertices
    assert vertices is not None and vertices.shape[1] == 3
    x, _ = room.cell_to_world((2, 4))
    assert np.allclose(vertices[:, 0], x)
    # Through the six cell centres, each end reaching 0.4 cell further.
    assert np.ptp(vertices[:, 1]) == pytest.approx(5 * 0.35 + 2 * 0.4 * 0.35)
    assert np.allclose(vertices[:, 2], 0.0105)


def test_running_over_a_cable_at_cruise_ends_entangled(room: GridMap) -> None:
    sim = Simulator(room)
    sim.add_anomaly(CABLE)
    xs = x_progress(sim, 0.3, 14.0)
    assert sim.jammed
    # No progress for the last 10 s, short of the cable line (the robot ran onto it).
    assert abs(xs[-1] - xs[-200]) < 0.01
    cable_x, _ = room.cell_to_world((2, 4))
    assert cable_x - sim.params.radius < xs[-1] < cable_x
    assert sim.warnings() == {}


def test_pushing_a_cable_slowly_moves_it_without_entanglement(room: GridMap) -> None:
    sim = Simulator(room)
    sim.add_anomaly(CABLE)
    start = sim.anomalies()[0].vertices
    assert start is not None
    xs = x_progress(sim, 0.1, 20.0)
    assert not sim.jammed
    end = sim.anomalies()[0].vertices
    assert end is not None
    # The robot reached the cable line and kept going, pushing the middle of the cable ahead.
    assert xs[-1] > start[0, 0] + 0.5
    assert float(np.max(end[:, 0] - start[:, 0])) > 0.5
    assert sim.warnings() == {}


def test_release_frees_the_robot_and_the_brush_rearms(room: GridMap) -> None:
    sim = Simulator(room)
    sim.add_anomaly(CABLE)
    x_progress(sim, 0.3, 6.0)
    assert sim.jammed
    assert sim.release_entanglement()
    assert not sim.release_entanglement()
    xs = x_progress(sim, -0.2, 2.0)
    assert xs[0] - xs[-1] > 0.3
    # Back clear of the cable, then over it again at cruise: jammed again.
    x_progress(sim, 0.3, 4.0)
    assert sim.jammed
    sim.right_robot()
    assert not sim.jammed


def test_removing_the_jamming_cable_frees_the_robot(room: GridMap) -> None:
    sim = Simulator(room)
    cable_id = sim.add_anomaly(CABLE)
    x_progress(sim, 0.3, 6.0)
    assert sim.jammed
    sim.remove_anomaly(cable_id)
    assert not sim.jammed
    xs = x_progress(sim, 0.3, 2.0)
    assert xs[-1] - xs[0] > 0.5
    assert sim.warnings() == {}
