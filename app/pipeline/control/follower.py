"""Motion controller: a regulated pure-pursuit path follower standing in for Nav2's controller.

The dissertation's robot handed each target to Nav2, whose controller followed the planned path
with a lookahead point and so cut corners. This module is that controller for our robot: it
follows a polyline of cell centres (regulated pure pursuit, after Nav2's
`nav2_regulated_pure_pursuit_controller`), drives straight, turns in place or holds a velocity,
and reports progress so behaviours can poll it. It is ticked once per control tick by the
executor, reads the pose from `RobotIO` and writes one velocity command.

Corner cutting is kept on purpose: a route that turns into a doorway meets the threshold at a
shallow angle, which is the failure the doorway recovery exists to straighten out. Only
direction reversals (cusps, where the path doubles back) are driven to and turned on the spot, as
Nav2 does at the cusps of a reversing path, because a lookahead point past a cusp would skip the
dead-end cell entirely.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from app.geometry import ROBOT_RADIUS_M, wrap_angle
from app.pipeline.control.clearance import ClearanceMap, Point
from app.pipeline.control.path_track import PathTrack
from app.pipeline.robot_io import Pose2D, RobotIO


class GoalKind(StrEnum):
    """What the controller is currently doing."""

    NONE = "none"
    """No goal: the controller commands zero velocity."""
    PATH = "path"
    """Following a polyline of waypoints (regulated pure pursuit)."""
    DRIVE = "drive"
    """Driving straight a set distance, holding the heading it started with."""
    TURN = "turn"
    """Turning in place to a world heading."""
    VELOCITY = "velocity"
    """Holding a body velocity (v, w) for a set sim time (zero velocity = wait)."""


class GoalStatus(StrEnum):
    """Outcome of the current (or last) goal, polled by behaviours."""

    IDLE = "idle"
    """No goal was ever sent."""
    ACTIVE = "active"
    """The goal is being executed."""
    SUCCEEDED = "succeeded"
    """The goal was reached."""
    CANCELLED = "cancelled"
    """The goal was cancelled before it was reached."""


@dataclass(frozen=True)
class FollowerConfig:
    """Tuning of the follower. Names and defaults follow Nav2's regulated pure pursuit.

    Nav2's defaults are for a 0.5 m/s robot; this vacuum cruises at 0.30 m/s on 0.35 m cells, so
    the speed-dependent values are scaled: a velocity-scaled lookahead of 1.0 s (0.30 m at
    cruise, clamped to 0.25-0.45 m, i.e. about one cell), and curvature regulation at the same
    lateral acceleration as Nav2's defaults. Measured kinematically on the bundled maps this
    keeps every cell centre within 0.11 m of the robot's track while cutting corners.
    """

    desired_speed: float = 0.30
    """Cruise speed (m/s): the calibrated threshold crossing speed of docs/simulation.md."""
    use_velocity_scaled_lookahead: bool = True
    lookahead: float = 0.35
    """Fixed lookahead (m) when the velocity-scaled lookahead is off."""
    lookahead_time: float = 1.0
    """Seconds of current speed projected ahead (Nav2's lookahead gain): 0.30 m at cruise."""
    min_lookahead: float = 0.25
    max_lookahead: float = 0.45
    regulated_min_radius: float = 0.35
    """Below this path radius (m) the speed is scaled down by radius / min radius. Nav2's 0.9 m
    at 0.5 m/s is a lateral acceleration of 0.28 m/s^2; the same at 0.30 m/s is ~0.35 m."""
    regulated_min_speed: float = 0.12
    """Curvature regulation never slows below this (m/s)."""
    rotate_to_heading_min_angle: float = 0.785
    """Turn in place when the lookahead point is more than this far off the heading (rad)."""
    rotate_speed: float = 1.8
    """Angular speed (rad/s) for turning in place."""
    max_angular_speed: float = 2.0
    max_linear_accel: float = 1.5
    max_angular_accel: float = 6.0
    approach_scaling_dist: float = 0.30
    """Within this distance (m) of a stop point (path end or cusp) the speed ramps down."""
    min_approach_speed: float = 0.05
    goal_tolerance: float = 0.05
    """A stop point counts as reached within this distance (m)."""
    cusp_angle: float = 2.0
    """A path turn sharper than this (rad, ~115 deg) is a cusp: drive to it, then turn."""
    heading_tolerance: float = 0.04
    """A turn-in-place goal is done within this heading error (rad)."""
    drive_stall_s: float = 1.0
    """A DRIVE goal that gains less than 5 mm in this long has stalled (a wall) and ends.
    Measured on the cable sweeps (bench/recovery.py): with a 3 s window a sweep spent a large
    part of its time waiting at strokes that had already stopped against the wall; 5 mm in 1 s
    is 4 % of what a stroke at 0.12 m/s drives in that time."""
    heading_gain: float = 3.0
    """Proportional gain (1/s) for turn and heading-hold goals."""
    control_dt: float = 0.05
    """Nominal control period (s), used for the first command of a goal."""
    body_radius: float = ROBOT_RADIUS_M
    clearance_slack: float = 0.03
    """The straight line to the lookahead point may pass this much closer (m) to a wall than the
    body radius: the pure-pursuit arc bulges outwards of that line, away from the corner."""
    wall_margin: float = 0.05
    """Waypoints beside a wall are shifted (by up to `max_waypoint_shift`) to keep this much
    room (m) between the body and the wall, where the floor allows it."""
    max_waypoint_shift: float = 0.04
    corner_pass_radius: float = 0.08
    """At a turn with a wall on its outside (a room corner) the lookahead point waits at the
    corner until the robot is this close (m), so corners get cleaned; turns with open floor on
    the outside (such as a turn into a doorway) are cut as Nav2 cuts them."""


@dataclass(frozen=True)
class DriveStall:
    """A DRIVE goal that stopped gaining ground before its distance (`drive_stall_s`)."""

    sim_time: float
    goal_id: int
    distance_m: float
    """How far it was asked to drive (negative: backwards)."""
    short_by_m: float
    """How much of that was left when it stalled."""

    def to_dict(self) -> dict[str, float]:
        return {
            "sim_time": round(self.sim_time, 3),
            "distance_m": round(self.distance_m, 4),
            "short_by_m": round(self.short_by_m, 4),
        }


@dataclass(frozen=True)
class Progress:
    """How far the current goal has got."""

    waypoints_passed: int
    """PATH goals: how many of the goal's waypoints the robot has reached or passed."""
    distance_remaining: float
    """Metres (or radians for TURN, seconds for VELOCITY) left to the goal."""


class MotionController:
    """The robot's controller: one goal at a time, ticked by the executor.

    Behaviours send a goal (`follow_path`, `drive`, `turn_to`, `hold_velocity`), poll `status`
    and `progress`, and `cancel` what they started. `tick()` must be called once per control
    tick; it reads the pose and sim time from the robot and sends one velocity command. With a
    `clearance` map the lookahead point is pulled back where the line to it meets a wall.
    """

    def __init__(
        self,
        robot: RobotIO,
        config: FollowerConfig | None = None,
        clearance: ClearanceMap | None = None,
    ) -> None:
        self.robot = robot
        self.config = config or FollowerConfig()
        self.clearance = clearance
        self.kind = GoalKind.NONE
        self.status = GoalStatus.IDLE
        self.goal_id = 0
        self.stalls: list[DriveStall] = []
        """Every DRIVE goal that ended stalled, short of its distance, oldest first."""
        self._track: PathTrack | None = None
        self._cmd = (0.0, 0.0)
        self._last_time: float | None = None
        self._rotating = False
        # DRIVE / TURN / VELOCITY parameters.
        self._origin: Point = (0.0, 0.0)
        self._drive_best = 0.0
        self._drive_best_at = 0.0
        self._heading = 0.0
        self._distance = 0.0
        self._speed = 0.0
        self._omega = 0.0
        self._end_time = 0.0
        self._remaining = 0.0
        self._waypoint_count = 0
        self._carrot: Point | None = None
        self.speed_cap: float | None = None
        """Upper bound (m/s) on the path follower's forward speed, set per tick by its owner
        (the executor slows near a pushed cable); None: cruise."""

    # -- goals ---------------------------------------------------------------------------

    def _start(self, kind: GoalKind) -> int:
        self.kind = kind
        self.status = GoalStatus.ACTIVE
        self.goal_id += 1
        self._rotating = False
        return self.goal_id

    def follow_path(self, waypoints: Sequence[Point]) -> int:
        """Follow the polyline from the current position through `waypoints` (world metres)."""
        pose = self.robot.pose()
        if self.clearance is not None:
            cfg = self.config
            target = cfg.body_radius + cfg.wall_margin
            waypoints = [
                self.clearance.keep_clear(p, target, cfg.max_waypoint_shift) for p in waypoints
            ]
        corner_test = self.clearance.is_wall_corner if self.clearance is not None else None
        self._track = PathTrack(
            (pose.x, pose.y), waypoints, self.config.cusp_angle, is_wall_corner=corner_test
        )
        self._waypoint_count = len(waypoints)
        self._remaining = self._track.total
        return self._start(GoalKind.PATH)

    def drive(self, distance_m: float, speed: float) -> int:
        """Drive straight `distance_m` (negative = backwards) at `speed` m/s, holding heading."""
        pose = self.robot.pose()
        self._origin = (pose.x, pose.y)
        self._heading = pose.yaw
        self._distance = distance_m
        self._speed = abs(speed) if speed else self.config.desired_speed
        self._remaining = abs(distance_m)
        self._drive_best, self._drive_best_at = 0.0, self.robot.sim_time
        return self._start(GoalKind.DRIVE)

    def turn_to(self, heading: float) -> int:
        """Turn in place to face world heading `heading` (rad)."""
        self._heading = heading
        self._remaining = abs(wrap_angle(heading - self.robot.pose().yaw))
        return self._start(GoalKind.TURN)

    def hold_velocity(self, v: float, w: float, duration_s: float) -> int:
        """Hold body velocity (v, w) for `duration_s` sim seconds (v = w = 0 waits)."""
        self._speed, self._omega = v, w
        self._end_time = self.robot.sim_time + duration_s
        self._remaining = duration_s
        return self._start(GoalKind.VELOCITY)

    def cancel(self) -> None:
        """Cancel the active goal (if any) and command a stop (Nav2's cancel request)."""
        if self.status is GoalStatus.ACTIVE:
            self.status = GoalStatus.CANCELLED
        self.kind = GoalKind.NONE
        self._track = None
        self._cmd = (0.0, 0.0)
        self.robot.stop()

    @property
    def active(self) -> bool:
        return self.status is GoalStatus.ACTIVE

    @property
    def progress(self) -> Progress:
        """Progress of the current goal (waypoints passed only counts for PATH goals)."""
        track = self._track
        if self.kind is GoalKind.PATH and track is not None:
            passed = int(np.searchsorted(track.waypoint_s, track.s + 1e-6, side="right"))
            return Progress(passed, max(0.0, track.total - track.s))
        if self.status is GoalStatus.SUCCEEDED and self._waypoint_count:
            return Progress(self._waypoint_count, 0.0)
        return Progress(0, self._remaining)

    @property
    def command(self) -> tuple[float, float]:
        """The last velocity command sent (v m/s, w rad/s)."""
        return self._cmd

    def carrot(self) -> Point | None:
        """The current lookahead point of a PATH goal (for viewers), else None."""
        if self.kind is not GoalKind.PATH or self._track is None:
            return None
        return self._carrot

    # -- control -------------------------------------------------------------------------

    def tick(self) -> None:
        """Compute and send this tick's velocity command."""
        now = self.robot.sim_time
        dt = self.config.control_dt if self._last_time is None else now - self._last_time
        self._last_time = now
        if dt <= 0.0:
            dt = self.config.control_dt
        if self.status is not GoalStatus.ACTIVE:
            if self._cmd != (0.0, 0.0):
                self._cmd = (0.0, 0.0)
            self.robot.set_body_velocity(0.0, 0.0)
            return
        pose = self.robot.pose()
        if self.kind is GoalKind.PATH:
            v, w = self._path_command(pose)
        elif self.kind is GoalKind.DRIVE:
            v, w = self._drive_command(pose)
        elif self.kind is GoalKind.TURN:
            v, w = self._turn_command(pose)
        else:
            v, w = self._velocity_command(now)
        if self.status is not GoalStatus.ACTIVE:
            v, w = 0.0, 0.0
            if self.kind is not GoalKind.PATH:
                self._remaining = 0.0
            self.kind = GoalKind.NONE if self.kind is not GoalKind.PATH else self.kind
        v, w = self._limit(v, w, dt)
        self._cmd = (v, w)
        self.robot.set_body_velocity(v, w)

    def _limit(self, v: float, w: float, dt: float) -> tuple[float, float]:
        """Acceleration limits (the job of Nav2's velocity smoother)."""
        cfg = self.config
        pv, pw = self._cmd
        dv = cfg.max_linear_accel * dt
        dw = cfg.max_angular_accel * dt
        v = min(max(v, pv - dv), pv + dv)
        w = min(max(w, pw - dw), pw + dw)
        w = min(max(w, -cfg.max_angular_speed), cfg.max_angular_speed)
        return v, w

    def _lookahead(self) -> float:
        cfg = self.config
        if not cfg.use_velocity_scaled_lookahead:
            return cfg.lookahead
        la = abs(self._cmd[0]) * cfg.lookahead_time
        return min(max(la, cfg.min_lookahead), cfg.max_lookahead)

    def _path_command(self, pose: Pose2D) -> tuple[float, float]:
        cfg = self.config
        track = self._track
        assert track is not None
        track.project(pose.x, pose.y, window=self._lookahead())
        stop = track.next_stop
        sx, sy = track.point_at(stop)
        stop_dist = math.hypot(sx - pose.x, sy - pose.y)
        if stop - track.s < 1e-6 and stop_dist < cfg.goal_tolerance:
            if track.stop_index == len(track.stops) - 1:
                track.s = track.total
                self.status = GoalStatus.SUCCEEDED
                return 0.0, 0.0
            track.stop_index += 1
            stop = track.next_stop
        elif stop_dist < cfg.goal_tolerance and stop - track.s < cfg.goal_tolerance:
            # Within tolerance of the stop point even if the projection lags a little.
            track.s = stop
            if track.stop_index == len(track.stops) - 1:
                self.status = GoalStatus.SUCCEEDED
                return 0.0, 0.0
            track.stop_index += 1
            stop = track.next_stop
        self._remaining = max(0.0, track.total - track.s)

        corner = track.next_corner
        while corner < stop:
            kx, ky = track.point_at(corner)
            if math.hypot(kx - pose.x, ky - pose.y) > cfg.corner_pass_radius:
                break
            track.corner_index += 1
            corner = track.next_corner
        target_s = min(track.s + self._lookahead(), stop, corner)
        cx, cy = track.point_at(target_s)
        if self.clearance is not None:
            need = cfg.body_radius - cfg.clearance_slack
            floor_s = track.s + 0.05
            while target_s > floor_s and not self.clearance.line_clear(
                (pose.x, pose.y), (cx, cy), need, skip=0.05
            ):
                target_s = max(floor_s, target_s - 0.05)
                cx, cy = track.point_at(target_s)
        self._carrot = (cx, cy)
        dx, dy = cx - pose.x, cy - pose.y
        cos_y, sin_y = math.cos(pose.yaw), math.sin(pose.yaw)
        lx = cos_y * dx + sin_y * dy
        ly = -sin_y * dx + cos_y * dy
        d2 = lx * lx + ly * ly
        angle = math.atan2(ly, lx)
        # Hysteresis on turning in place, so the robot does not chatter at the threshold.
        threshold = cfg.rotate_to_heading_min_angle * (0.5 if self._rotating else 1.0)
        if abs(angle) > threshold:
            self._rotating = True
            w = math.copysign(min(cfg.rotate_speed, cfg.heading_gain * abs(angle) + 0.3), angle)
            return 0.0, w
        self._rotating = False
        curvature = 2.0 * ly / d2 if d2 > 1e-9 else 0.0
        v = cfg.desired_speed
        if self.speed_cap is not None:
            v = min(v, self.speed_cap)
        if abs(curvature) > 1e-9:
            radius = 1.0 / abs(curvature)
            if radius < cfg.regulated_min_radius:
                v = max(v * radius / cfg.regulated_min_radius, cfg.regulated_min_speed)
        # Slow down towards the stop point (path end or cusp).
        remaining = max(0.0, stop - track.s)
        remaining = max(remaining, math.hypot(sx - pose.x, sy - pose.y))
        if remaining < cfg.approach_scaling_dist:
            v = max(v * remaining / cfg.approach_scaling_dist, cfg.min_approach_speed)
        w = v * curvature
        if abs(w) > cfg.max_angular_speed:
            # Keep the arc: scale v with w.
            v *= cfg.max_angular_speed / abs(w)
            w = math.copysign(cfg.max_angular_speed, w)
        return v, w

    def _drive_command(self, pose: Pose2D) -> tuple[float, float]:
        cfg = self.config
        ox, oy = self._origin
        travelled = (pose.x - ox) * math.cos(self._heading) + (pose.y - oy) * math.sin(
            self._heading
        )
        sign = 1.0 if self._distance >= 0.0 else -1.0
        remaining = abs(self._distance) - sign * travelled
        self._remaining = max(0.0, remaining)
        if remaining <= 0.005:
            self.status = GoalStatus.SUCCEEDED
            return 0.0, 0.0
        now = self.robot.sim_time
        if travelled * sign > self._drive_best + 0.005:
            self._drive_best, self._drive_best_at = travelled * sign, now
        elif now - self._drive_best_at >= cfg.drive_stall_s:
            # Stall and stop, as robot vacuums do on wheel current: a drive that meets a wall
            # has gone as far as it can (dead-reckoned steps along a wall drift into it by a
            # few cm). Not the bumper: pushing a cable presses the bumper too. Recorded, so
            # a recovery can say which of its strokes did not get as far as planned.
            self.status = GoalStatus.SUCCEEDED
            self.stalls.append(DriveStall(now, self.goal_id, self._distance, remaining))
            return 0.0, 0.0
        v = min(self._speed, math.sqrt(2.0 * cfg.max_linear_accel * remaining) + 0.02)
        err = wrap_angle(self._heading - pose.yaw)
        return sign * v, cfg.heading_gain * err

    def _turn_command(self, pose: Pose2D) -> tuple[float, float]:
        cfg = self.config
        err = wrap_angle(self._heading - pose.yaw)
        self._remaining = abs(err)
        if abs(err) < cfg.heading_tolerance:
            self.status = GoalStatus.SUCCEEDED
            return 0.0, 0.0
        return 0.0, math.copysign(min(cfg.rotate_speed, cfg.heading_gain * abs(err) + 0.2), err)

    def _velocity_command(self, now: float) -> tuple[float, float]:
        self._remaining = max(0.0, self._end_time - now)
        if now >= self._end_time - 1e-9:
            self.status = GoalStatus.SUCCEEDED
            return 0.0, 0.0
        return self._speed, self._omega
