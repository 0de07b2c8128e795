"""The high-centred detector: a robot stranded upright on its belly, wheels hanging.

Met at a shallow angle, a threshold passes under the belly between the wheels and lifts the
robot until both drive wheels hang: it sits nearly level (0.04 rad on the landed sim), the
wheel-drop switches both read dropped, and the wheels turn without moving it. That is a
stranding, not a flip: the tilt says upright, and the wheels-off-ground detector must not see
it. Progress is judged the way a vacuum does it without a camera: the wheel encoders say the
wheels are driving forward while the localisation pose stays put.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from app.geometry import tilt_from_quat
from app.pipeline.detection.base import Cause, Detection, Observation

UPRIGHT_TILT_RAD = 0.15
"""At most this tilt is upright. A robot stranded on a threshold tilts 0.04 rad on the landed
model and 0.13 rad on the first prototype (DESIGN.md section 4); a flip passes through far
more. The wheels-off-ground detector uses the same bound the other way round."""

NO_PROGRESS_WINDOW_S = 1.0
"""How long the wheels must drive without the robot moving. The executor's own stall check on a
DRIVE step waits as long (docs/pipeline.md)."""

MIN_WHEEL_TRAVEL_M = 0.10
"""Forward wheel travel (the mean of both encoders) over the window that counts as driving: a
third of cruise speed. Turning in place moves the mean by nothing."""

MAX_PROGRESS_M = 0.02
"""The pose may wander this far over the window and still count as no progress (localisation
noise, a rocking chassis)."""


@dataclass
class _Sample:
    time: float
    x: float
    y: float
    travel: float


@dataclass
class HighCentredDetector:
    """Upright, both wheels dropped, and no progress while the wheels drive (HIGH_CENTRED).

    Fires once per stranding; re-arms once a wheel is back down or the robot tilts.
    """

    max_tilt: float = UPRIGHT_TILT_RAD
    window_s: float = NO_PROGRESS_WINDOW_S
    min_wheel_travel_m: float = MIN_WHEEL_TRAVEL_M
    max_progress_m: float = MAX_PROGRESS_M
    cause: Cause = field(default=Cause.HIGH_CENTRED, init=False)
    _armed: bool = field(default=True, init=False, repr=False)
    _window: deque[_Sample] = field(default_factory=deque, init=False, repr=False)

    def detect(self, obs: Observation) -> Detection | None:
        if obs.wheel_drop is None or obs.odometry is None:
            raise ValueError(
                "the high-centred detector needs wheel drop and odometry: read the observation "
                "with Observation.read(...)"
            )
        tilt = tilt_from_quat(obs.imu.quat)
        if tilt > self.max_tilt or not all(obs.wheel_drop):
            self._window.clear()
            self._armed = True
            return None
        travel = 0.5 * (obs.odometry[0] + obs.odometry[1])
        window = self._window
        window.append(_Sample(obs.sim_time, obs.pose.x, obs.pose.y, travel))
        # Keep one sample at or before the window's start, so the window is always full.
        while len(window) >= 2 and window[1].time <= obs.sim_time - self.window_s + 1e-9:
            window.popleft()
        first = window[0]
        if not self._armed or obs.sim_time - first.time < self.window_s - 1e-9:
            return None
        driven = travel - first.travel
        moved = max(math.hypot(s.x - first.x, s.y - first.y) for s in window)
        if driven < self.min_wheel_travel_m or moved > self.max_progress_m:
            return None
        self._armed = False
        return Detection(
            cause=self.cause,
            cells=(obs.cell,),
            evidence={
                "rule": "wheel_drop_no_progress",
                "tilt_rad": round(tilt, 4),
                "wheel_drop": list(obs.wheel_drop),
                "wheel_travel_m": round(driven, 3),
                "progress_m": round(moved, 3),
                "window_s": self.window_s,
            },
            sim_time=obs.sim_time,
            tick=obs.tick,
            robot_cell=obs.cell,
        )

    def reset(self) -> None:
        self._armed = True
        self._window.clear()
