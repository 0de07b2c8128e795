"""Rug anomaly: a 1 cm slab with more grip; the robot climbs it at any approach angle."""

from __future__ import annotations

import math

import mujoco
import pytest

from app.anomalies.rug import Rug
from app.maps import GridMap
from app.sim.simulator import Simulator

ROOM = "\n".join(["##############"] + ["#............#"] * 7 + ["#D...........#", "##############"])


def place(sim: Simulator, x: float, y: float, yaw: float) -> None:
    q = sim._ids.root_qpos
    sim.data.qpos[q : q + 3] = [x, y, 0.002]
    sim.data.qpos[q + 3 : q + 7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    mujoco.mj_forward(sim.model, sim.data)


@pytest.mark.parametrize(("approach_deg", "south_m"), [(90, 0.0), (30, 0.1)])
def test_the_robot_climbs_a_rug_met_square_on_or_at_a_slant(approach_deg, south_m):
    room = GridMap.from_text(ROOM, name="room")
    cell = (4, 6)
    sim = Simulator(room)
    z0 = float(sim.position()[2])
    rug_id = sim.add_anomaly(Rug(cell))
    (active,) = sim.anomalies()
    assert active.id == rug_id and float(active.vertices[:, 2].max()) == pytest.approx(0.01)
    cx, cy = room.cell_to_world(cell)
    edge = cx - room.cell_size / 2
    # Heading into the rug's west edge at `approach_deg` to it, from 0.45 m away, to cross it
    # `south_m` south of its middle (met at a slant, it then passes over the cell's middle).
    yaw = math.radians(90 - approach_deg)
    place(sim, edge - 0.45 * math.cos(yaw), cy - south_m - 0.45 * math.sin(yaw), yaw)
    sim.step(100)
    sim.set_body_velocity(0.3, 0.0)
    on_top = False
    for _ in range(round(4.0 / 0.05)):
        sim.step(25)
        pose = sim.true_pose()
        inside = abs(pose.x - cx) < 0.12 and abs(pose.y - cy) < room.cell_size / 2 - 0.05
        if inside and float(sim.position()[2]) - z0 > 0.008:
            on_top = True
    assert on_top  # up on the rug with all its wheels
    assert sim.tilt() < 0.15 and not any(sim.wheel_drop())
    assert abs(math.degrees(sim.true_pose().yaw - yaw)) < 6.0  # barely turned by the edge
    assert sim.warnings() == {}
