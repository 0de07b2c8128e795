"""The shared robot geometry: tilt from a quaternion, angle wrapping, one robot radius."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.geometry import ROBOT_RADIUS_M, tilt_from_quat, wrap_angle
from app.pipeline.control.follower import FollowerConfig
from app.pipeline.recovery.responders.cable import SweepPushParams
from app.sim.robot import VacuumParams


def _roll(angle: float) -> tuple[float, float, float, float]:
    return (math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0)


def test_tilt_from_quaternion():
    assert tilt_from_quat((1.0, 0.0, 0.0, 0.0)) == 0.0
    assert tilt_from_quat(_roll(0.5)) == pytest.approx(0.5)
    pitch = (math.cos(0.3), 0.0, math.sin(0.3), 0.0)
    assert tilt_from_quat(pitch) == pytest.approx(0.6)
    assert tilt_from_quat(_roll(math.pi)) == pytest.approx(math.pi)
    # Yaw is not tilt.
    assert tilt_from_quat((math.cos(1.0), 0.0, 0.0, math.sin(1.0))) == 0.0
    # A quaternion a rounding error longer than unit length stays in acos's domain.
    assert tilt_from_quat((0.0, 1.0 + 1e-12, 0.0, 0.0)) == pytest.approx(math.pi)


def test_wrap_angle_is_half_open_at_minus_pi():
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(math.pi) == -math.pi
    assert wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-5 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_wrap_angle_of_an_array_matches_the_floats():
    angles = np.linspace(-10.0, 10.0, 101)
    wrapped = wrap_angle(angles)
    assert wrapped.tolist() == [wrap_angle(float(a)) for a in angles]
    assert ((wrapped >= -math.pi) & (wrapped < math.pi)).all()


def test_every_body_radius_default_is_the_one_robot_radius():
    assert VacuumParams().radius == ROBOT_RADIUS_M
    assert FollowerConfig().body_radius == ROBOT_RADIUS_M
    assert SweepPushParams().robot_radius_m == ROBOT_RADIUS_M
