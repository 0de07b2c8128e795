"""The cliff detector: a downward cliff sensor at the front finds no floor (a stair edge).

Real vacuums stop on their cliff sensors (infrared range finders under the front rim) before a
wheel goes over a drop. Here a sensor reading more than `drop_m` to the surface below it means
the floor is missing there. The detection names the cells under the sensors that read it, from
the robot's own pose estimate, never the robot's own cell. A robot tipped over (tilt above
`max_tilt_rad`) points its sensors anywhere: that is the flip detector's, not a cliff.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from app.geometry import tilt_from_quat
from app.maps import Cell, GridMap
from app.pipeline.detection.base import Cause, Detection, Observation

DROP_M = 0.085
"""A sensor reads about 0.028 m over flat floor and up to ~0.063 m while the front rides up a
2.2 cm threshold (pitched nose up); over a hole it finds nothing within its 0.10 m reach. More
than this is no floor."""
MAX_TILT_RAD = 0.25
CLEAR_TICKS = 10
"""Ticks (0.5 s) with every sensor over floor before the detector re-arms."""


@dataclass
class CliffDetector:
    """Fires SHEAR_CLIFF when a cliff sensor finds no floor within `drop_m` (upright)."""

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
        dropped = [i for i, r in enumerate(scan.ranges) if r > self.drop_m]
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
