"""The cliff detector: a downward cliff sensor at the front finds no floor (a stair edge).

Real vacuums stop on their cliff sensors (infrared range finders under the front rim) before a
wheel goes over a drop. Here a sensor that finds nothing within its reach, or whose ray ends
more than `drop_m` below the floor plane, means the floor is missing there. The reading is
judged at the robot's attitude from the IMU: the ray runs down the body's -z from a sensor
whose height pitch changes, so a range is turned into how far below the floor plane (through
the body origin, under the wheel axle) the ray ended. A nose pitched up while the wheels climb a
threshold lengthens every front reading by centimetres, and judged level that reads as a drop.
The detection names the cells under the sensors that read it, from the robot's own pose
estimate, never the robot's own cell. A robot tipped over (tilt above
`max_tilt_rad`) points its sensors anywhere: that is the flip detector's, not a cliff.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.geometry import tilt_from_quat
from app.maps import Cell, GridMap
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.floor import attitude
from app.pipeline.robot_io import CliffScan

DROP_M = 0.05
"""How far below the floor plane a reading may end before it is no floor. A sensor reads about
0.028 m over flat floor; on a 2.2 cm threshold the wheels lift the body origin with the nose up
to ~0.22 rad, and the front readings (up to 0.088 m) end about 2.3 cm below the plane through
the origin; over a hole a sensor finds nothing within its 0.10 m reach, 7.2 cm below it level."""
MAX_TILT_RAD = 0.25
CLEAR_TICKS = 10
"""Ticks (0.5 s) with every sensor over floor before the detector re-arms."""


@dataclass
class CliffDetector:
    """Fires SHEAR_CLIFF when a cliff sensor finds no floor (upright): nothing within its reach,
    or a reading ending more than `drop_m` below the floor plane at the IMU's attitude."""

    grid: GridMap
    drop_m: float = DROP_M
    max_tilt_rad: float = MAX_TILT_RAD
    clear_ticks: int = CLEAR_TICKS
    cause: Cause = field(default=Cause.SHEAR_CLIFF, init=False)
    _armed: bool = field(default=True, init=False, repr=False)
    _clear: int = field(default=0, init=False, repr=False)

    def detect(self, obs: Observation) -> Detection | None:
        scan = obs.cliff
        if scan is None:
            raise ValueError(
                "the cliff detector needs the cliff sensors: read the observation with "
                "Observation.read(..., sensing=True)"
            )
        depths = depth_below_floor(scan, obs.imu.quat)
        dropped = [
            i
            for i, (r, d) in enumerate(zip(scan.ranges, depths, strict=True))
            if r >= scan.max_range or d > self.drop_m
        ]
        if not dropped:
            self._clear += 1
            if self._clear >= self.clear_ticks:
                self._armed = True
            return None
        self._clear = 0
        tilt = tilt_from_quat(obs.imu.quat)
        if not self._armed or tilt > self.max_tilt_rad:
            return None
        self._armed = False
        return Detection(
            cause=self.cause,
            cells=self.cells_below(obs, dropped),
            evidence={
                "rule": "cliff_sensor",
                "sensors": dropped,
                "ranges_m": [round(r, 3) for r in scan.ranges],
                "depths_m": [round(float(d), 3) for d in depths],
                "tilt_rad": round(tilt, 3),
            },
            sim_time=obs.sim_time,
            tick=obs.tick,
            robot_cell=obs.cell,
        )

    def cells_below(self, obs: Observation, sensors: list[int]) -> tuple[Cell, ...]:
        """The floor cells under `sensors`, from the pose estimate; not the robot's own."""
        assert obs.cliff is not None
        pose, cells = obs.pose, set()
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        for i in sensors:
            x, y, _ = obs.cliff.positions[i]
            cell = self.grid.world_to_cell(pose.x + c * x - s * y, pose.y + s * x + c * y)
            if cell != obs.cell and self.grid.in_bounds(cell):
                cells.add(cell)
        return tuple(sorted(cells))

    def reset(self) -> None:
        self._armed, self._clear = True, 0


def depth_below_floor(scan: CliffScan, quat: tuple[float, float, float, float]) -> np.ndarray:
    """How far below the floor plane each sensor's ray ended, metres (negative above it).

    The sensor's body-frame position and its ray down the body's -z are tipped by the IMU's roll
    and pitch (the heading does not matter for a height), the body origin taken on the floor.
    """
    rot = attitude(quat)
    ends = np.asarray(scan.positions, dtype=float) - np.outer(scan.ranges, (0.0, 0.0, 1.0))
    return -(ends @ rot[2])
