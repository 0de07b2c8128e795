"""The wheels-off-ground detector: a tipped or flipped robot.

It fires on a tilt from the orientation quaternion above 0.4 rad, or on every wheel off the
floor for a short hold while the robot is tilted (one tick without wheel contact happens on a
bump). A robot stranded on a threshold sits nearly level with its drive wheels hanging: that is
high-centred (see `stranding`), not a flip, and neither rule sees it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from app.geometry import tilt_from_quat
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.stranding import UPRIGHT_TILT_RAD


@dataclass
class WheelsOffGroundDetector:
    """Tilt above `tilt_limit` (immediately), or no wheel on the floor for `contact_loss_s`
    while tilted above `lifted_min_tilt`.

    The tilt comes from the orientation quaternion (`tilt_from_quat`), not the accelerometer,
    because the accelerometer also measures the robot's own accelerations while it drives.
    One detection per episode: it re-arms once the robot is upright again (`is_upright`).
    """

    tilt_limit: float = 0.4
    """Radians; the dissertation's 0.4 rad in x or y. A robot stranded on a threshold tilts
    ~0.04 rad on the landed model (docs/simulation.md), far below it."""
    contact_loss_s: float = 0.2
    """How long every wheel must be off the floor before that alone counts (bumps are shorter)."""
    lifted_min_tilt: float | None = UPRIGHT_TILT_RAD
    """Wheels off the floor count only above this tilt: an upright robot with hanging wheels is
    high-centred, not flipped (stranded on a threshold it tilts 0.04-0.13 rad; a robot tipping
    over, or resting against a wall on its edge, is past 0.15 well before it loses its wheels).
    None counts every lift, whatever the tilt (the rule before high-centring had a detector)."""
    cause: Cause = field(default=Cause.WHEELS_OFF_GROUND, init=False)
    _armed: bool = field(default=True, init=False, repr=False)
    _lost_since: float | None = field(default=None, init=False, repr=False)

    def is_upright(self, obs: Observation) -> bool:
        """Tilt within the limit and at least one wheel on the floor."""
        return tilt_from_quat(obs.imu.quat) <= self.tilt_limit and any(obs.contacts.wheels_on_floor)

    def detect(self, obs: Observation) -> Detection | None:
        tilt = tilt_from_quat(obs.imu.quat)
        wheels = obs.contacts.wheels_on_floor
        if any(wheels):
            self._lost_since = None
        elif self._lost_since is None:
            self._lost_since = obs.sim_time
        lost_for = 0.0 if self._lost_since is None else obs.sim_time - self._lost_since
        tilted = tilt > self.tilt_limit
        lifted = (
            self._lost_since is not None
            and lost_for >= self.contact_loss_s - 1e-9
            and (self.lifted_min_tilt is None or tilt > self.lifted_min_tilt)
        )
        if not (tilted or lifted):
            if self.is_upright(obs):
                self._armed = True
            return None
        if not self._armed:
            return None
        self._armed = False
        return Detection(
            cause=self.cause,
            cells=(),
            evidence={
                "tilt_rad": round(tilt, 4),
                "wheels_on_floor": list(wheels),
                "rule": "tilt" if tilted else "wheel_contact",
            },
            sim_time=obs.sim_time,
            tick=obs.tick,
            robot_cell=obs.cell,
        )

    def reset(self) -> None:
        self._armed = True
        self._lost_since = None
