"""Kinematic robot: a unicycle on a grid map that implements `RobotIO` without physics.

The pipeline is developed and unit-tested against this body (no MuJoCo), and `bench/run.py` uses
it to measure the approach angles the follower produces at doorways quickly. It integrates the
commanded body velocity exactly, refuses moves whose disc would overlap an obstacle pixel
(pressing the bumper), casts lidar rays through the map's pixel layer, and lets a test hold the
robot in place (`held`) or tip it (`tilt`) to imitate a stuck or flipped robot.
"""

from __future__ import annotations

import math

import numpy as np

from app.geometry import wrap_angle
from app.maps import GridMap
from app.pipeline.robot_io import Contacts, ImuReading, LidarScan, Pose2D


class KinematicRobot:
    """A differential-drive disc moving exactly as commanded (RobotIO implementation)."""

    def __init__(
        self,
        grid: GridMap,
        pose: Pose2D | None = None,
        *,
        radius: float = 0.15,
        wheel_base: float = 0.25,
        lidar_rays: int = 72,
        lidar_range: float = 4.0,
    ) -> None:
        self.grid = grid
        if pose is None:
            x, y = grid.cell_to_world(grid.dock)
            pose = Pose2D(x, y, 0.0)
        self._x, self._y, self._yaw = pose.x, pose.y, pose.yaw
        self.radius = radius
        """Collision radius (m): a little under the body's `ROBOT_RADIUS_M`, since a cell is
        exactly one body wide and the real robot scrapes past wall corners rather than stopping
        dead."""
        self.wheel_base = wheel_base
        self._v = 0.0
        self._w = 0.0
        self._time = 0.0
        self._odom = [0.0, 0.0]
        self._bumper = False
        self.held = False
        """When True the robot ignores velocity commands (a stranded or entangled robot)."""
        self.tilt = 0.0
        """Roll angle (rad) reported by the IMU; > 0.4 imitates wheels off the ground."""
        self.wheels_on_floor = (True, True)
        self.lidar_angles = np.linspace(-math.pi, math.pi, lidar_rays, endpoint=False)
        self.lidar_range = lidar_range
        self.bumps = 0
        """How many times the bumper was pressed."""
        self.commands = 0
        """How many velocity commands were received (for tests)."""

    # -- RobotIO ---------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        return self._time

    def pose(self) -> Pose2D:
        return Pose2D(self._x, self._y, self._yaw)

    def set_body_velocity(self, v: float, w: float) -> None:
        self._v, self._w = float(v), float(w)
        self.commands += 1

    def stop(self) -> None:
        self._v, self._w = 0.0, 0.0

    def imu(self) -> ImuReading:
        half = self.tilt / 2.0
        return ImuReading(
            quat=(math.cos(half), math.sin(half), 0.0, 0.0),
            gyro=(0.0, 0.0, self._w),
            accel=(0.0, 0.0, 9.81 * math.cos(self.tilt)),
        )

    def lidar(self) -> LidarScan:
        angles = self.lidar_angles
        world = angles + self._yaw
        ranges = self._cast(np.cos(world), np.sin(world))
        return LidarScan(angles.copy(), ranges, self.lidar_range, self._time)

    def contacts(self) -> Contacts:
        return Contacts(bumper=self._bumper, wheels_on_floor=self.wheels_on_floor)

    def odometry(self) -> tuple[float, float]:
        return self._odom[0], self._odom[1]

    # -- stepping --------------------------------------------------------------------------
    @property
    def velocity(self) -> tuple[float, float]:
        """The velocity command being held (v, w)."""
        return self._v, self._w

    def place(self, pose: Pose2D) -> None:
        """Teleport (tests, and a person putting the robot back)."""
        self._x, self._y, self._yaw = pose.x, pose.y, pose.yaw

    def advance(self, dt: float, substeps: int = 5) -> None:
        """Integrate the held velocity for `dt` seconds of sim time."""
        h = dt / substeps
        for _ in range(substeps):
            self._time += h
            if self.held:
                continue
            v, w = self._v, self._w
            yaw_mid = self._yaw + 0.5 * w * h
            nx = self._x + v * h * math.cos(yaw_mid)
            ny = self._y + v * h * math.sin(yaw_mid)
            self._yaw = wrap_angle(self._yaw + w * h)
            if self._overlaps(nx, ny):
                if not self._bumper:
                    self.bumps += 1
                # Slide along the wall like a round body would, if one axis is free.
                self._bumper = True
                if not self._overlaps(nx, self._y):
                    ny = self._y
                elif not self._overlaps(self._x, ny):
                    nx = self._x
                else:
                    continue
            else:
                self._bumper = False
            self._x, self._y = nx, ny
            half = 0.5 * w * self.wheel_base * h
            self._odom[0] += v * h - half
            self._odom[1] += v * h + half

    # -- geometry --------------------------------------------------------------------------
    def _pixel_free(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        g = self.grid
        px = np.floor((x - g.origin[0]) / g.resolution).astype(int)
        py = np.floor(g.image_height_px - (y - g.origin[1]) / g.resolution).astype(int)
        h, w = g.pixel_free.shape
        inside = (px >= 0) & (px < w) & (py >= 0) & (py < h)
        out = np.zeros(px.shape, dtype=bool)
        out[inside] = g.pixel_free[py[inside], px[inside]]
        return out

    def _overlaps(self, x: float, y: float) -> bool:
        # Sample the disc rim and centre; enough for walls at least one pixel thick.
        a = np.linspace(0.0, 2 * math.pi, 16, endpoint=False)
        xs = np.concatenate([[x], x + self.radius * np.cos(a)])
        ys = np.concatenate([[y], y + self.radius * np.sin(a)])
        return not bool(self._pixel_free(xs, ys).all())

    def _cast(self, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
        step = min(self.grid.resolution / 2.0, 0.05)
        dist = np.arange(step, self.lidar_range + step, step)
        xs = self._x + np.outer(dx, dist)
        ys = self._y + np.outer(dy, dist)
        blocked = ~self._pixel_free(xs, ys)
        hit = blocked.any(axis=1)
        first = blocked.argmax(axis=1)
        ranges = np.where(hit, dist[first], self.lidar_range)
        return ranges.astype(float)
