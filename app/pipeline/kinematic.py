"""Kinematic robot: a unicycle on a grid map that implements `RobotIO` without physics.

The pipeline is developed and unit-tested against this body (no MuJoCo), and `bench/run.py` uses
it to measure the approach angles the follower produces at doorways quickly. It integrates the
commanded body velocity exactly, refuses moves whose disc would overlap an obstacle pixel
(pressing the bumper), casts lidar rays through the map's pixel layer, and lets a test hold the
robot in place (`held`) or tip it (`tilt`, `pitch`) to imitate a stuck or flipped robot.

The forward floor-ranging array is cast in 3-D against a synthetic floor: flat, the map's
obstacle pixels standing as tall walls, plus the raised features a test lays on it (a straight
threshold ridge, a cable polyline), with seeded range noise. Wheel drop, motor torques, the
brush load and the holes the cliff sensors find are plain attributes a test sets.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from app.geometry import ROBOT_RADIUS_M, wrap_angle
from app.maps import GridMap
from app.pipeline.robot_io import (
    BODY_ORIGIN_HEIGHT_M,
    CLIFF_SENSOR_POSITIONS,
    CLIFF_SENSOR_RANGE_M,
    CliffScan,
    Contacts,
    FloorScan,
    ImuReading,
    LidarScan,
    MotorLoads,
    Pose2D,
)

WALL_HEIGHT_M = 0.5
"""How tall the fake's obstacle pixels stand for the floor array: taller than any ray starts."""

FLOOR_MARCH_STEP_M = 0.002
"""Step of the floor array's ray march, refined by bisection: fine enough not to step over a
1 cm cable's crest on the shallowest ray."""


@dataclass(frozen=True)
class FloorArrayLayout:
    """Where the forward floor-ranging array's rays start and land, in the body frame.

    One emitter `emitter_height_m` up at the bumper (`emitter_x_m` ahead of the body origin)
    fans its rays down onto the floor in lateral rows, `ahead_m` in front of the bumper, each
    row `rays_per_row` rays evenly across `2 * half_width_m`. Rays are numbered row by row,
    left to right, so consecutive indices within a row are lateral neighbours on the floor.
    The default, four rows of eight, is 32 rays from 7 cm up like the fan measured on the landed
    sim (DESIGN.md section 4), spread from 0.05 to 0.35 m ahead of the bumper.
    """

    ahead_m: tuple[float, ...] = (0.05, 0.15, 0.25, 0.35)
    rays_per_row: int = 8
    half_width_m: float = ROBOT_RADIUS_M
    emitter_x_m: float = ROBOT_RADIUS_M
    emitter_height_m: float = 0.07
    max_range_m: float = 1.0

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame (origins, unit directions), each (N, 3)."""
        lateral = np.linspace(self.half_width_m, -self.half_width_m, self.rays_per_row)
        targets = np.array(
            [
                (self.emitter_x_m + ahead, y, -BODY_ORIGIN_HEIGHT_M)
                for ahead in self.ahead_m
                for y in lateral
            ]
        )
        origin = np.array([self.emitter_x_m, 0.0, self.emitter_height_m])
        origins = np.tile(origin, (len(targets), 1))
        directions = targets - origins
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        return origins, directions


RidgeProfile = Literal["triangle", "round", "block"]

CLIMBABLE_M = 0.03
"""The fake drives over features up to this high (ridges, cables, rugs) and stops at taller
blocks."""


@dataclass(frozen=True)
class FloorRidge:
    """A raised feature on the fake's floor: a polyline of world (x, y) points with a profile.

    "triangle" is a threshold's ridge: `height_m` on the line, falling linearly to the floor
    `base_m / 2` either side. "round" is a cable lying on the floor: a cylinder of diameter
    `height_m` (its `base_m` is ignored). "block" is a flat-topped feature: `height_m` up to
    `base_m / 2` either side of the line, with vertical faces (a low object, or a rug); the
    fake's disc cannot drive into one taller than `CLIMBABLE_M`.
    """

    points: np.ndarray
    height_m: float
    base_m: float = 0.06
    profile: RidgeProfile = "triangle"

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=float).reshape(-1, 2)
        if len(pts) < 2:
            raise ValueError("a floor ridge needs at least two points")
        object.__setattr__(self, "points", pts)

    @property
    def half_width_m(self) -> float:
        return self.height_m / 2 if self.profile == "round" else self.base_m / 2

    def surface(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Height of the feature's top surface above the floor at world (x, y), 0 off it."""
        d = _distance_to_polyline(x, y, self.points)
        if self.profile == "round":
            r = self.height_m / 2
            inside = d < r
            out = np.zeros_like(d)
            out[inside] = r + np.sqrt(r * r - d[inside] ** 2)
            return out
        if self.profile == "block":
            return np.where(d <= self.half_width_m, self.height_m, 0.0)
        return self.height_m * np.clip(1.0 - d / self.half_width_m, 0.0, None)


def _distance_to_polyline(x: np.ndarray, y: np.ndarray, points: np.ndarray) -> np.ndarray:
    px, py = np.ravel(x), np.ravel(y)
    best = np.full(px.shape, np.inf)
    for (ax, ay), (bx, by) in zip(points[:-1], points[1:], strict=True):
        ux, uy = bx - ax, by - ay
        length2 = max(ux * ux + uy * uy, 1e-12)
        t = np.clip(((px - ax) * ux + (py - ay) * uy) / length2, 0.0, 1.0)
        best = np.minimum(best, np.hypot(px - (ax + t * ux), py - (ay + t * uy)))
    return best.reshape(np.shape(x))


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
        floor_layout: FloorArrayLayout | None = None,
        floor_noise_m: float = 0.0,
        seed: int = 0,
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
        self.pitch = 0.0
        """Pitch angle (rad, nose down positive) reported by the IMU, applied after the roll."""
        self.floor_layout = floor_layout or FloorArrayLayout()
        self._floor_origins, self._floor_directions = self.floor_layout.rays()
        self.floor_noise_m = floor_noise_m
        """Standard deviation of the floor array's range noise (m)."""
        self.floor_period = 0.05
        """The floor array samples at 20 Hz: a new sweep once the last is this old."""
        self.floor_features: list[FloorRidge] = []
        """Raised features on the floor (thresholds, cables) the floor array sees."""
        self._floor_scan: FloorScan | None = None
        self._rng = np.random.default_rng(seed)
        self.holes: set[tuple[int, int]] = set()
        """Cells whose floor is missing: a cliff sensor over one reads its maximum range."""
        self.wheels_dropped = (False, False)
        """Wheel-drop switches (left, right). A held robot whose wheels both hang spins them:
        its odometry runs while its pose stays (a high-centred robot)."""
        self.wheel_torque_nm = (0.0, 0.0)
        self.wheel_torque_limit_nm = 0.6
        self.brush_load = 0.0
        """The brush roll's load the motor controller reports (0 free, 1 at rated stall)."""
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
        # The roll about x, then the pitch about the rolled y axis: q = q_roll * q_pitch.
        cr, sr = math.cos(self.tilt / 2.0), math.sin(self.tilt / 2.0)
        cp, sp = math.cos(self.pitch / 2.0), math.sin(self.pitch / 2.0)
        quat = (cr * cp, sr * cp, cr * sp, sr * sp)
        return ImuReading(
            quat=quat,
            gyro=(0.0, 0.0, self._w),
            accel=(0.0, 0.0, 9.81 * math.cos(self.tilt) * math.cos(self.pitch)),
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

    def floor_scan(self) -> FloorScan:
        """The latest sweep; a new one is cast once the last is `floor_period` old."""
        last = self._floor_scan
        if last is None or self._time - last.sim_time >= self.floor_period - 1e-9:
            self._floor_scan = self._cast_floor()
        assert self._floor_scan is not None
        return self._floor_scan

    def wheel_drop(self) -> tuple[bool, bool]:
        return self.wheels_dropped

    def cliff_sensors(self) -> CliffScan:
        """Each sensor's ray down the body's -z to the flat floor, at the robot's tilt and
        pitch; nothing within reach over a cell of `holes` or when the ray points up."""
        rot = self._body_to_world()
        down = -rot[:, 2]
        origin, ranges = np.array([self._x, self._y, BODY_ORIGIN_HEIGHT_M]), []
        for position in CLIFF_SENSOR_POSITIONS:
            x, y, z = rot @ np.asarray(position) + origin
            reach = z / -down[2] if down[2] < 0.0 else math.inf
            if self.grid.world_to_cell(x, y) in self.holes or reach > CLIFF_SENSOR_RANGE_M:
                reach = CLIFF_SENSOR_RANGE_M
            ranges.append(float(reach))
        return CliffScan(CLIFF_SENSOR_POSITIONS, tuple(ranges), CLIFF_SENSOR_RANGE_M)

    def motor_loads(self) -> MotorLoads:
        return MotorLoads(
            wheel_torque_nm=self.wheel_torque_nm,
            wheel_torque_limit_nm=self.wheel_torque_limit_nm,
            brush_load=self.brush_load,
        )

    # -- stepping --------------------------------------------------------------------------
    @property
    def velocity(self) -> tuple[float, float]:
        """The velocity command being held (v, w)."""
        return self._v, self._w

    def place(self, pose: Pose2D) -> None:
        """Teleport (tests, and a person putting the robot back)."""
        self._x, self._y, self._yaw = pose.x, pose.y, pose.yaw

    def add_ridge(
        self, start: Sequence[float], end: Sequence[float], height_m: float, base_m: float = 0.06
    ) -> FloorRidge:
        """Lay a straight triangular ridge (a door threshold) from `start` to `end` (world xy)."""
        ridge = FloorRidge(np.array([start, end], dtype=float), height_m, base_m, "triangle")
        self.floor_features.append(ridge)
        return ridge

    def add_block(
        self, start: Sequence[float], end: Sequence[float], height_m: float, depth_m: float
    ) -> FloorRidge:
        """Stand a flat-topped block `depth_m` deep with vertical faces along `start`-`end`
        (world xy): a low object, which the disc stops against as against a wall, or, up to
        `CLIMBABLE_M` high, a rug it drives onto."""
        block = FloorRidge(np.array([start, end], dtype=float), height_m, depth_m, "block")
        self.floor_features.append(block)
        return block

    def add_cable(self, points: Sequence[Sequence[float]], height_m: float = 0.02) -> FloorRidge:
        """Lay a round cable of diameter `height_m` along world (x, y) `points`."""
        cable = FloorRidge(np.array(points, dtype=float), height_m, height_m, "round")
        self.floor_features.append(cable)
        return cable

    def advance(self, dt: float, substeps: int = 5) -> None:
        """Integrate the held velocity for `dt` seconds of sim time."""
        h = dt / substeps
        for _ in range(substeps):
            self._time += h
            if self.held:
                if all(self.wheels_dropped):
                    # Both wheels hang clear of the floor: they turn, the body stays.
                    half = 0.5 * self._w * self.wheel_base * h
                    self._odom[0] += self._v * h - half
                    self._odom[1] += self._v * h + half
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
        if not self._pixel_free(xs, ys).all():
            return True
        blocks = (
            f for f in self.floor_features if f.profile == "block" and f.height_m > CLIMBABLE_M
        )
        return any(
            bool((_distance_to_polyline(xs, ys, b.points) <= b.half_width_m).any()) for b in blocks
        )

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

    def _floor_surface(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Top-surface height of the synthetic floor at world (x, y)."""
        height = np.where(self._pixel_free(x, y), 0.0, WALL_HEIGHT_M)
        for feature in self.floor_features:
            near = _near_box(x, y, feature.points, feature.half_width_m)
            if near.any():
                height[near] = np.maximum(height[near], feature.surface(x[near], y[near]))
        return height

    def _body_to_world(self) -> np.ndarray:
        """Rotation taking body-frame vectors to the world: yaw, then the IMU's roll and pitch."""
        cy, sy = math.cos(self._yaw), math.sin(self._yaw)
        cr, sr = math.cos(self.tilt), math.sin(self.tilt)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        yaw = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        roll = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        pitch = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        return yaw @ roll @ pitch

    def _cast_floor(self) -> FloorScan:
        rot = self._body_to_world()
        origins = self._floor_origins @ rot.T + np.array([self._x, self._y, BODY_ORIGIN_HEIGHT_M])
        directions = self._floor_directions @ rot.T
        max_range = self.floor_layout.max_range_m
        # March each ray until it dips under the floor's surface, as far as the flat floor
        # (nothing below it) or the array's range.
        dz = directions[:, 2]
        with np.errstate(divide="ignore"):
            to_floor = np.where(dz < 0.0, -origins[:, 2] / dz, np.inf)
        ends = np.clip(to_floor, 0.0, max_range)
        steps = np.arange(0.0, float(ends.max()) + FLOOR_MARCH_STEP_M, FLOOR_MARCH_STEP_M)
        t = np.minimum(steps[None, :], ends[:, None])
        pts = origins[:, None, :] + t[:, :, None] * directions[:, None, :]
        below = pts[..., 2] <= self._floor_surface(pts[..., 0], pts[..., 1]) + 1e-12
        hit = below.any(axis=1)
        first = below.argmax(axis=1)
        ranges = np.where(np.isfinite(to_floor) & (to_floor <= max_range), to_floor, max_range)
        rows = np.flatnonzero(hit)
        if rows.size:
            hi = t[rows, first[rows]]
            lo = t[rows, np.maximum(first[rows] - 1, 0)]
            for _ in range(10):
                mid = 0.5 * (lo + hi)
                p = origins[rows] + mid[:, None] * directions[rows]
                inside = p[:, 2] <= self._floor_surface(p[:, 0], p[:, 1])
                hi = np.where(inside, mid, hi)
                lo = np.where(inside, lo, mid)
            ranges[rows] = hi
        measured = ranges < max_range
        if self.floor_noise_m > 0.0:
            noise = self._rng.normal(0.0, self.floor_noise_m, ranges.shape)
            ranges = np.where(measured, np.maximum(ranges + noise, 0.0), ranges)
        return FloorScan(
            origins=self._floor_origins.copy(),
            directions=self._floor_directions.copy(),
            ranges=ranges.astype(float),
            max_range=max_range,
            sim_time=self._time,
        )


def _near_box(x: np.ndarray, y: np.ndarray, points: np.ndarray, margin: float) -> np.ndarray:
    """Points inside the polyline's bounding box grown by `margin` (skips far ones cheaply)."""
    lo = points.min(axis=0) - margin
    hi = points.max(axis=0) + margin
    return (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
