"""The wheel-slippage detector and the retreat's answer to it, on hand-built observations.

No simulator: each test feeds the detector what a robot's readings would be on one kind of
floor, tick by tick, and checks what it concludes (the MuJoCo patch is tests/sim).
"""

from __future__ import annotations

import math

import pytest

from app.maps import GridMap
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.detection.slippage import HALF_TRACK_M, WheelSlippageDetector
from app.pipeline.recovery.fmea import Solution, SolutionKind
from app.pipeline.recovery.responders.base import ResponseContext
from app.pipeline.recovery.responders.retreat import TREE, RetreatResponder
from app.pipeline.robot_io import Contacts, ImuReading, MotorLoads, Pose2D

TICK = 0.05
GRID = GridMap.from_text("\n".join(["#######", "#.....#", "#D....#", "#.....#", "#######"]))
UPRIGHT = ImuReading(quat=(1.0, 0.0, 0.0, 0.0), gyro=(0.0, 0.0, 0.0), accel=(0.0, 0.0, 9.81))


def feed(
    detector: WheelSlippageDetector,
    seconds: float,
    *,
    wheel_speeds: tuple[float, float],
    body: tuple[float, float] = (0.0, 0.0),
    torque: float = 0.005,
    dropped: tuple[bool, bool] = (False, False),
    bumper: bool = False,
    jump_at_s: float | None = None,
    state: dict | None = None,
) -> list[Detection]:
    """Run `seconds` of ticks: the encoders turn at `wheel_speeds` (m/s of tyre), the pose
    moves at `body` (forward m/s, yaw rate rad/s), the wheel motors read `torque`. `state`
    carries time, pose and encoders on from an earlier call."""
    state = {} if state is None else state
    (x0, y0) = GRID.cell_to_world((2, 3))
    x, y, yaw = state.get("x", x0), state.get("y", y0), state.get("yaw", 0.0)
    left, right, k0 = state.get("left", 0.0), state.get("right", 0.0), state.get("k", 0)
    found = []
    for k in range(k0, k0 + round(seconds / TICK) + 1):
        t = k * TICK
        if jump_at_s is not None and abs(t - jump_at_s) < TICK / 2:
            x += 0.30  # a person carried it
        obs = Observation(
            tick=k,
            sim_time=t,
            pose=Pose2D(x, y, yaw),
            imu=UPRIGHT,
            contacts=Contacts(bumper=bumper, wheels_on_floor=(True, True)),
            cell=GRID.world_to_cell(x, y),
            wheel_drop=dropped,
            odometry=(left, right),
            motor_loads=MotorLoads((torque, -torque), 0.6, 0.0),
        )
        detection = detector.detect(obs)
        if detection is not None:
            found.append(detection)
        left += wheel_speeds[0] * TICK
        right += wheel_speeds[1] * TICK
        x += body[0] * TICK * math.cos(yaw + body[1] * TICK / 2)
        y += body[0] * TICK * math.sin(yaw + body[1] * TICK / 2)
        yaw += body[1] * TICK
    state.update(x=x, y=y, yaw=yaw, left=left, right=right, k=k + 1)
    return found


def test_wheels_spinning_in_place_on_a_floor_that_does_not_turn_the_robot_fire_once():
    found = feed(WheelSlippageDetector(), 3.0, wheel_speeds=(0.18, -0.18))
    assert [d.cause for d in found] == [Cause.WHEEL_SLIPPAGE]
    hit = found[0]
    assert hit.sim_time == pytest.approx(1.0)  # one full window
    assert hit.cells == (GRID.world_to_cell(*GRID.cell_to_world((2, 3))),)
    assert hit.evidence["no_grip"] is True
    assert hit.evidence["slip_m"] == pytest.approx([0.18, 0.18], abs=0.01)


def test_driving_forward_without_moving_on_free_spinning_wheels_fires():
    assert len(feed(WheelSlippageDetector(), 2.0, wheel_speeds=(0.3, 0.3))) == 1


def test_a_robot_gliding_on_while_its_wheels_brake_fires():
    # On ice the body keeps its speed while the commanded wheels slow to a stop.
    found = feed(WheelSlippageDetector(), 2.0, wheel_speeds=(0.0, 0.0), body=(0.2, 0.0))
    assert len(found) == 1 and found[0].evidence["floor_travel_m"] == pytest.approx([0.2, 0.2])


@pytest.mark.parametrize(
    ("wheels", "body"),
    [((0.3, 0.3), (0.3, 0.0)), ((0.18, -0.18), (0.0, -0.18 / HALF_TRACK_M))],
    ids=["cruising", "turning_in_place"],
)
def test_wheels_that_grip_do_not_fire(wheels, body):
    assert feed(WheelSlippageDetector(), 3.0, wheel_speeds=wheels, body=body) == []


def test_one_wheel_gripping_is_not_slippage():
    # The left wheel turns and the robot pivots about it; the right spins on nothing.
    w = 0.2 / (2 * HALF_TRACK_M)
    found = feed(WheelSlippageDetector(), 3.0, wheel_speeds=(0.2, 0.2), body=(0.1, w))
    assert found == []


@pytest.mark.parametrize(
    "situation",
    [
        {"torque": 0.6},  # pressing against a box or held by a tether: at the torque limit
        {"dropped": (True, True)},  # high-centred: the wheels hang
        {"bumper": True},
    ],
    ids=["at_torque_limit", "wheels_dropped", "bumper"],
)
def test_wheels_turning_without_progress_for_other_reasons_are_not_slippage(situation):
    assert feed(WheelSlippageDetector(), 3.0, wheel_speeds=(0.3, 0.3), **situation) == []


def test_a_person_moving_the_robot_is_not_motion_of_the_floor():
    # Wheels gripping at cruise, then the pose jumps 0.3 m in one tick: no slip is seen.
    found = feed(
        WheelSlippageDetector(), 3.0, wheel_speeds=(0.3, 0.3), body=(0.3, 0.0), jump_at_s=1.5
    )
    assert found == []


def test_it_rearms_only_after_a_window_with_grip():
    detector, state = WheelSlippageDetector(), {}
    assert len(feed(detector, 3.0, wheel_speeds=(0.3, 0.3), state=state)) == 1
    assert feed(detector, 3.0, wheel_speeds=(0.3, 0.3), state=state) == []  # the same episode
    assert feed(detector, 2.0, wheel_speeds=(0.3, 0.3), body=(0.3, 0.0), state=state) == []
    assert len(feed(detector, 3.0, wheel_speeds=(0.3, 0.3), state=state)) == 1


def test_it_refuses_an_observation_without_motor_loads():
    obs = Observation(
        tick=0,
        sim_time=0.0,
        pose=Pose2D(0.5, 0.5, 0.0),
        imu=UPRIGHT,
        contacts=Contacts(bumper=False, wheels_on_floor=(True, True)),
        cell=(1, 1),
        wheel_drop=(False, False),
        odometry=(0.0, 0.0),
    )
    with pytest.raises(ValueError, match="sensing=True"):
        WheelSlippageDetector().detect(obs)


def _retreat_context(evidence: dict) -> ResponseContext:
    cell = (2, 3)
    x, y = GRID.cell_to_world(cell)
    detection = Detection(
        cause=Cause.WHEEL_SLIPPAGE,
        cells=(cell,),
        evidence=evidence,
        sim_time=10.0,
        robot_cell=cell,
    )
    return ResponseContext(
        grid=GRID,
        detection=detection,
        solution=Solution(SolutionKind.BT, tree=TREE),
        robot_cell=cell,
        pose=Pose2D(x, y, 0.0),
    )


def test_the_retreat_asks_a_person_at_once_when_no_wheel_grips_and_blocks_that_cell():
    plan = RetreatResponder().plan(_retreat_context({"no_grip": True}))
    assert plan.intervention is not None and "cannot grip" in plan.intervention
    assert plan.instructions == ()
    assert plan.blocks == ((2, 3),)  # the floor under the robot is what holds it
    assert plan.replan is True


def test_the_retreat_still_backs_off_and_spares_the_robots_cell_otherwise():
    plan = RetreatResponder().plan(_retreat_context({}))
    assert plan.intervention is None and plan.tree == TREE
    assert plan.blocks == ()
    assert len(plan.instructions) == 2  # reverse, then a quarter turn
