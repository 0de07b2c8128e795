"""Door-threshold calibration: driving straight at cruise speed with heading hold, the robot
crosses the default threshold at 90, 75 and 60 degrees and strands on it at 45 and 30 degrees.

The rig is a wall with a 1.4 m opening (two 0.7 m cells) so the jambs stay clear of the robot
even at 30 degrees (a 0.8 m door's jambs interfere below ~30 degrees, DESIGN.md section 4);
the threshold itself is the default `DoorThreshold` spanning the opening jamb to jamb.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.anomalies.doorway import DoorThreshold
from app.maps import GridMap, find_doorways, tile_free
from app.pipeline.robot_io import Pose2D
from app.sim.simulator import Simulator

CRUISE = 0.3
TICK_STEPS = 25  # 50 ms control tick
# Crossing points along the strip relative to the opening centre: spread over 0.35 m, shifted
# towards the far jamb because the robot arrives diagonally from the near side.
OFFSETS = np.linspace(-0.1, 0.25, 8)


def door_rig() -> GridMap:
    """5.6 x 5.6 m at 5 cm pixels, 0.7 m cells; a 10 cm wall across row 4 with a 1.4 m door."""
    res, tile = 0.05, 14
    size = 8 * tile
    pixel_free = np.ones((size, size), dtype=bool)
    pixel_free[:2, :] = pixel_free[-2:, :] = pixel_free[:, :2] = pixel_free[:, -2:] = False
    wall_row = 4 * tile + 6
    pixel_free[wall_row : wall_row + 2, :] = False
    pixel_free[wall_row : wall_row + 2, 3 * tile : 5 * tile] = True
    free = tile_free(pixel_free, tile)
    return GridMap(
        name="door_rig",
        free=free,
        dock=(6, 1),
        cell_size=tile * res,
        resolution=res,
        tile_px=tile,
        pixel_free=pixel_free,
    )


RIG = door_rig()


def drive_at_threshold(angle_deg: float, offset: float, seconds: float) -> dict[str, object]:
    """Approach the strip from above (travelling -y) at `angle_deg` to it, heading held."""
    door = find_doorways(RIG)[0]
    probe = Simulator(RIG)
    probe.add_anomaly(DoorThreshold(door.cells[0]))
    strip = probe.anomalies()[0].strip
    assert strip is not None

    heading = -math.radians(angle_deg)
    direction = np.array([math.cos(heading), math.sin(heading)])
    crossing = np.array([strip.x + offset, strip.y])
    start = crossing - 0.5 * direction
    sim = Simulator(RIG, start=Pose2D(float(start[0]), float(start[1]), heading))
    threshold = sim.add_anomaly(DoorThreshold(door.cells[0]))
    progress = []
    ticks = round(seconds / (TICK_STEPS * 0.002))
    crossed = False
    for _ in range(ticks):
        pose = sim.true_pose()
        error = math.remainder(heading - pose.yaw, 2 * math.pi)
        sim.set_body_velocity(CRUISE, float(np.clip(3.0 * error, -1.5, 1.5)))
        sim.step(TICK_STEPS)
        pose = sim.true_pose()
        progress.append(float(np.dot([pose.x, pose.y], direction)))
        # Crossed: the whole footprint is beyond the strip.
        if strip.y - pose.y > sim.params.radius + 0.05:
            crossed = True
            break
    five_s = round(5.0 / (TICK_STEPS * 0.002))
    return {
        "crossed": crossed,
        "progress_5s": progress[-1] - progress[-five_s] if len(progress) > five_s else math.inf,
        "belly_on_strip": "chassis" in sim.robot_contacts_with(threshold),
        "wheels_on_floor": sim.wheel_contacts(),
        "tilt": sim.tilt(),
        "warnings": sim.warnings(),
    }


@pytest.mark.parametrize("angle", [90, 75, 60])
def test_robot_crosses_the_default_threshold_at_steep_angles(angle: int) -> None:
    results = [drive_at_threshold(angle, offset, seconds=6.0) for offset in OFFSETS]
    assert sum(bool(r["crossed"]) for r in results) == 8, results
    assert all(r["warnings"] == {} for r in results)


@pytest.mark.parametrize("angle", [45, 30])
def test_robot_strands_on_the_default_threshold_at_shallow_angles(angle: int) -> None:
    results = [drive_at_threshold(angle, offset, seconds=7.5) for offset in OFFSETS]
    stranded = [
        not r["crossed"]
        and abs(float(r["progress_5s"])) < 0.02  # type: ignore[arg-type]
        and r["belly_on_strip"]
        and not all(r["wheels_on_floor"])  # type: ignore[call-overload]
        for r in results
    ]
    assert sum(stranded) == 8, results
    # The tilt rule (0.4 rad) does not see it: the robot sits nearly level on the ridge.
    assert all(float(r["tilt"]) < 0.4 for r in results)  # type: ignore[arg-type]
