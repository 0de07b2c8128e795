"""Geometry of the robot: its radius, tilt from an orientation quaternion, angle wrapping.

One home for the figures and formulas that the simulator, the follower, the behaviours and the
responders share, so that they cannot drift apart. Pure: it imports nothing from `app`, so any
room may use it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, TypeVar

if TYPE_CHECKING:
    import numpy as np

Angle = TypeVar("Angle", float, "np.ndarray")
"""A float angle, or a numpy array of them (wrap_angle keeps the type it is given)."""

ROBOT_RADIUS_M = 0.175
"""Radius of the vacuum's disc (m): a 0.35 m body, exactly one cell wide on 0.35 m cells."""


def tilt_from_quat(quat: tuple[float, float, float, float]) -> float:
    """Angle (rad) between the body z axis and world up from a (w, x, y, z) quaternion.

    acos(1 - 2 (qx^2 + qy^2)): 0 upright, pi upside down, and yaw does not count. The argument
    is clamped to [-1, 1] so rounding in a unit quaternion cannot leave acos's domain.
    """
    _, qx, qy, _ = quat
    return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))


def wrap_angle(angle: Angle) -> Angle:
    """`angle` (rad; a float or a numpy array) wrapped to [-pi, pi).

    pi itself maps to -pi. Written with the operators only, so a numpy array of angles wraps
    element by element with the same rounding as a float does.
    """
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
