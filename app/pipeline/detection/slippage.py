"""The wheel-slippage detector: the wheels turn freely and the robot does not follow them.

What a vacuum's controller can see of a floor its wheels cannot grip: the encoders report the
wheels turning (`RobotIO.odometry()`), the pose estimate says the body moves otherwise, and the
motor currents stay low, because a wheel that spins on nothing needs no torque. Each wheel's
encoder travel is compared with how far the floor under it moved, from the pose estimate
(the body's forward displacement minus or plus the half track times its turn). A wheel
pressed against something (a box, a wall, a caught cable) also turns without the robot
moving, but at its torque limit; a wheel hanging (high-centred) reads dropped. Neither is
slippage: the torque bound and the wheel-drop switches keep them out, the bumper too.

It fires only when *both* wheels slip: with one wheel gripping the robot still moves under
its own power (it yaws about that wheel, and the follower corrects), and a recovery that
drives has something to push with. With neither, no motion command helps, and the detection
says so (`no_grip`), so the response can ask a person at once.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from app.geometry import tilt_from_quat, wrap_angle
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.stranding import UPRIGHT_TILT_RAD

HALF_TRACK_M = 0.10
"""Half the distance between the drive wheels (the simulator's `VacuumParams.half_track`)."""
SLIP_WINDOW_S = 1.0
MIN_SLIP_M = 0.05
"""Per wheel, encoder travel and floor travel must differ by this much over the window: a sixth
of a second at cruise. On grippy floor the two agree to a few millimetres per second, turns in
place included (measured: 7 % of a turn's wheel travel, 2 cm over 3 s)."""
MIN_SLIP_FRACTION = 0.5
"""... and by at least half of the larger of the two: a wheel that mostly grips is not slipping."""
FREE_TORQUE_FRACTION = 0.25
"""A wheel spinning freely needs almost no torque (< 0.06 N m measured on a frictionless
floor); one pushing against a box or a tether is at its limit (0.6 N m)."""
POSE_JUMP_M = 0.05
"""A pose step this long in one tick is a person moving the robot (the wheels' top speed is
0.5 m/s, 2.5 cm per tick), not motion: the window starts again."""


@dataclass
class _Sample:
    time: float
    x: float
    y: float
    yaw: float
    wheel: tuple[float, float]
    """Accumulated encoder travel (left, right)."""
    floor: tuple[float, float]
    """Accumulated travel of the floor under each wheel, from the pose estimate."""
    torque: float
    """The larger wheel torque magnitude on this tick, N m."""


@dataclass
class WheelSlippageDetector:
    """Both wheels turning freely, far from what the pose says they drive (WHEEL_SLIPPAGE).

    Needs the motor loads (an observation read with `sensing=True`). Fires once per episode;
    re-arms once a whole window passes with either wheel gripping again.
    """

    window_s: float = SLIP_WINDOW_S
    min_slip_m: float = MIN_SLIP_M
    min_slip_fraction: float = MIN_SLIP_FRACTION
    free_torque_fraction: float = FREE_TORQUE_FRACTION
    half_track_m: float = HALF_TRACK_M
    cause: Cause = field(default=Cause.WHEEL_SLIPPAGE, init=False)
    _armed: bool = field(default=True, init=False, repr=False)
    _window: deque[_Sample] = field(default_factory=deque, init=False, repr=False)

    def detect(self, obs: Observation) -> Detection | None:
        if obs.odometry is None or obs.wheel_drop is None or obs.motor_loads is None:
            raise ValueError(
                "the wheel-slippage detector needs odometry, wheel drop and motor loads: read "
                "the observation with Observation.read(..., sensing=True)"
            )
        loads = obs.motor_loads
        usable = (
            tilt_from_quat(obs.imu.quat) <= UPRIGHT_TILT_RAD
            and not any(obs.wheel_drop)
            and all(obs.contacts.wheels_on_floor)
            and not obs.contacts.bumper
        )
        if not usable:
            self._window.clear()
            return None
        sample = self._advance(obs, max(abs(t) for t in loads.wheel_torque_nm))
        if sample is None:
            return None
        window = self._window
        window.append(sample)
        while len(window) >= 2 and window[1].time <= obs.sim_time - self.window_s + 1e-9:
            window.popleft()
        first = window[0]
        if obs.sim_time - first.time < self.window_s - 1e-9:
            return None
        wheel = [sample.wheel[k] - first.wheel[k] for k in (0, 1)]
        floor = [sample.floor[k] - first.floor[k] for k in (0, 1)]
        slip = [abs(wheel[k] - floor[k]) for k in (0, 1)]
        free = max(s.torque for s in window) <= self.free_torque_fraction * (
            loads.wheel_torque_limit_nm
        )
        slipping = free and all(
            slip[k] >= self.min_slip_m
            and slip[k] >= self.min_slip_fraction * max(abs(wheel[k]), abs(floor[k]))
            for k in (0, 1)
        )
        if not slipping:
            self._armed = True
            return None
        if not self._armed:
            return None
        self._armed = False
        return Detection(
            cause=self.cause,
            cells=(obs.cell,),
            evidence={
                "rule": "wheels_spin_free",
                "no_grip": True,
                "wheel_travel_m": [round(v, 3) for v in wheel],
                "floor_travel_m": [round(v, 3) for v in floor],
                "slip_m": [round(v, 3) for v in slip],
                "max_wheel_torque_nm": round(max(s.torque for s in window), 4),
                "window_s": self.window_s,
            },
            sim_time=obs.sim_time,
            tick=obs.tick,
            robot_cell=obs.cell,
        )

    def _advance(self, obs: Observation, torque: float) -> _Sample | None:
        """This tick's sample, the floor's travel under each wheel integrated from the last
        one; None when the pose jumped (the window starts again from here)."""
        assert obs.odometry is not None
        pose = obs.pose
        wheel = (float(obs.odometry[0]), float(obs.odometry[1]))
        last = self._window[-1] if self._window else None
        if last is None or math.hypot(pose.x - last.x, pose.y - last.y) > POSE_JUMP_M:
            self._window.clear()
            self._window.append(_Sample(obs.sim_time, pose.x, pose.y, pose.yaw, wheel, (0, 0), 0))
            return None
        turn = wrap_angle(pose.yaw - last.yaw)
        mid = last.yaw + turn / 2
        forward = (pose.x - last.x) * math.cos(mid) + (pose.y - last.y) * math.sin(mid)
        b = self.half_track_m
        floor = (last.floor[0] + forward - b * turn, last.floor[1] + forward + b * turn)
        return _Sample(obs.sim_time, pose.x, pose.y, pose.yaw, wheel, floor, torque)

    def reset(self) -> None:
        self._armed = True
        self._window.clear()
