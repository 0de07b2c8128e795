"""The robot as the pipeline sees it.

`RobotIO` is the one seam between the robot brain (`app.pipeline`) and a body: the MuJoCo
`Simulator` implements it, and the pipeline's unit tests use small fakes. Nothing in the
pipeline may reach past it into the simulator's ground truth, except where a scenario says a
detection is injected (the oracle detector is given the anomaly list explicitly, not the sim).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Pose2D:
    """Planar pose in world metres and radians (x east, y north, yaw counter-clockwise from +x)."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class ImuReading:
    """Orientation quaternion (w, x, y, z), gyro (rad/s, body frame), accelerometer (m/s^2)."""

    quat: tuple[float, float, float, float]
    gyro: tuple[float, float, float]
    accel: tuple[float, float, float]


@dataclass(frozen=True)
class LidarScan:
    """One planar scan: ray angles in the body frame, ranges in metres (max_range = no hit)."""

    angles: np.ndarray
    ranges: np.ndarray
    max_range: float
    sim_time: float


@dataclass(frozen=True)
class Contacts:
    """Contact sensors: bumper pressed, and per-wheel floor contact (left, right)."""

    bumper: bool
    wheels_on_floor: tuple[bool, bool]


BODY_ORIGIN_HEIGHT_M = 0.0
"""Height of the body frame's origin above the floor when the robot stands on flat floor.

The vacuum model puts the origin on the floor under the wheel axle's midpoint (app/sim/robot.py)
and the kinematic robot does the same, so a `FloorScan`'s body-frame rays turn into floor
heights without knowing the suspension's state; a body with another origin says so here.
"""


@dataclass(frozen=True)
class FloorScan:
    """One sweep of the forward, downward-looking ranging array (a line-laser obstacle sensor).

    Each ray starts at `origins[i]` and runs along `directions[i]`, both in the body frame
    (x forward, y left, z up, metres, unit directions), and measured `ranges[i]` metres to the
    first surface (`max_range` when nothing was hit). Noise is in the ranges, as a real sensor's.
    Turning a ray into a floor height needs the robot's attitude: the reader takes it from the
    IMU, never from the simulator.
    """

    origins: np.ndarray
    """(N, 3) body-frame ray origins."""
    directions: np.ndarray
    """(N, 3) body-frame unit ray directions."""
    ranges: np.ndarray
    """(N,) measured ranges, metres."""
    max_range: float
    sim_time: float
    """When the sweep was taken (the array samples at 20 Hz)."""


def _cliff_sensor_positions(
    radius: float = 0.165, angles_deg: tuple[float, ...] = (50.0, 15.0, -15.0, -50.0)
) -> tuple[tuple[float, float, float], ...]:
    # On the bevel just inside the rim, ahead of the caster (x 0.13 m) and of the wheel tracks
    # (y +-0.10 m), so whatever the robot drives onto passes under a sensor first.
    out = []
    for a in angles_deg:
        x, y = radius * math.cos(math.radians(a)), radius * math.sin(math.radians(a))
        out.append((round(x, 4), round(y, 4), 0.028))
    return tuple(out)


CLIFF_SENSOR_POSITIONS = _cliff_sensor_positions()
"""Where the vacuum carries its four cliff sensors, body frame (left to right): the sim and the
kinematic robot both mount them here; the pipeline reads the positions from each `CliffScan`."""
CLIFF_SENSOR_RANGE_M = 0.10


@dataclass(frozen=True)
class CliffScan:
    """The downward cliff sensors at the front of the robot (real vacuums carry four).

    Sensor i sits at `positions[i]` in the body frame (x forward, y left, z up, metres) and
    looks straight down the body's -z; `ranges[i]` is the distance to the surface below it,
    `max_range` when there is none within reach (a drop-off, or the robot lifted).
    """

    positions: tuple[tuple[float, float, float], ...]
    ranges: tuple[float, ...]
    max_range: float


@dataclass(frozen=True)
class MotorLoads:
    """What the motor controllers report: drive-wheel torque and the brush roll's load."""

    wheel_torque_nm: tuple[float, float]
    """Torque each drive-wheel motor applies (left, right), N m; saturates at the limit."""
    wheel_torque_limit_nm: float
    brush_load: float
    """The brush roll's load, 0 when free running, 1 at the stall it is rated for; a cable
    drawn into the brush raises it (how real vacuums notice a tangle)."""


@runtime_checkable
class RobotIO(Protocol):
    """What the pipeline may read from and command to a robot body."""

    @property
    def sim_time(self) -> float:
        """Seconds of simulated time since the run started (the pipeline's only clock)."""
        ...

    def pose(self) -> Pose2D:
        """Current planar pose (from the localisation source: the sim pose, optionally noisy)."""
        ...

    def set_body_velocity(self, v: float, w: float) -> None:
        """Command forward speed v (m/s) and yaw rate w (rad/s); held until changed."""
        ...

    def stop(self) -> None:
        """Command zero velocity."""
        ...

    def imu(self) -> ImuReading: ...

    def lidar(self) -> LidarScan: ...

    def contacts(self) -> Contacts: ...

    def odometry(self) -> tuple[float, float]:
        """Accumulated wheel travel (left, right) in metres, from the wheel encoders."""
        ...

    def floor_scan(self) -> FloorScan:
        """The latest sweep of the forward floor-ranging array."""
        ...

    def wheel_drop(self) -> tuple[bool, bool]:
        """Wheel-drop switches (left, right): the wheel's suspension at full extension."""
        ...

    def motor_loads(self) -> MotorLoads:
        """Drive-wheel torques and the brush roll's load."""
        ...

    def cliff_sensors(self) -> CliffScan:
        """The downward cliff sensors' ranges now."""
        ...
