"""Detection's shared vocabulary: causes, detections, the observation, the detector protocol.

The dissertation's detection node polled its sensors, ran one small detector per failure cause
and handed a detection to the responder. Here every detector is an object with one method,
`detect(observation) -> Detection | None`, run every control tick (20 Hz sim time; the original
polled at 1 Hz) on the same `Observation`. Every detector fires once per anomaly episode, not
once per tick: it disarms when it fires and re-arms only when the situation has cleared.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Protocol

from app.maps import Cell, GridMap
from app.pipeline.robot_io import (
    CliffScan,
    Contacts,
    FloorScan,
    ImuReading,
    LidarScan,
    MotorLoads,
    Pose2D,
    RobotIO,
)
from app.quoting import quote


class Cause(StrEnum):
    """The failure causes of the FMEA table (the dissertation's Table 4.2 and its extensions)."""

    DOORWAY_BOUNDARY = "doorway_boundary"
    """A raised threshold across a doorway that strands the robot when met at a shallow angle."""
    CABLE = "cable"
    """A loose cable on the floor that the brush roll can draw in."""
    WHEELS_OFF_GROUND = "wheels_off_ground"
    """The robot is tipped or flipped: tilt above the limit, or no wheel on the floor while
    tilted."""
    HIGH_CENTRED = "high_centred"
    """The robot is stranded upright on its belly (on a threshold met at a shallow angle): both
    drive wheels hang, and it makes no progress while they drive. Not a flip."""
    SHEAR_CLIFF = "shear_cliff"
    """A drop in the floor (stairs, a sunken room) ahead of the robot."""
    SMALL_SURFACE_CHANGE = "small_surface_change"
    """A small step between floor surfaces (rug edge, tile to carpet)."""
    WHEEL_SLIPPAGE = "wheel_slippage"
    """The wheels turn but the robot does not make progress (skill check_progress)."""
    SEMI_STATIC_OBJECT = "semi_static_object"
    """An object that blocks the route and that only a person can move (a bag, a chair)."""
    NO_PROGRESS = "no_progress"
    """The robot makes no progress with a goal active and no other detector knows why (the
    progress checker: an error nobody listed, such as an object the map does not show)."""


class DetectionSource(StrEnum):
    """Where a detection came from."""

    DETECTOR = "detector"
    """A detector of the registry saw it in the robot's readings."""
    ORACLE = "oracle"
    """The oracle detector matched the planned route against the scenario's injected anomalies."""
    INJECTED = "injected"
    """Handed in from outside (the fake-detection publisher: API, tests, scenario scripts)."""


CUSTOM_CAUSE_PATTERN = re.compile(r"[a-z][a-z0-9_]{0,63}")
"""What a cause of the operator's own may be called: a lower-case identifier, as the built-in
ones are (it goes into events, logs and URL paths)."""


class CustomCause(str):
    """A cause that is not one of `Cause`: a row the operator added to the FMEA table.

    No detector raises one; only the fake-detection injector does. It reads like a `Cause`
    member (`.value`, equal to its name) so the pipeline handles both alike, and one object
    stands for each name (`custom_cause`), so the identity checks that compare causes hold.
    """

    __slots__ = ()

    @property
    def value(self) -> str:
        return str.__str__(self)


_CUSTOM_CAUSES: dict[str, CustomCause] = {}


def custom_cause(name: str) -> CustomCause:
    """The one `CustomCause` of `name`. Raises ValueError for a built-in cause's name or a
    name that is not a lower-case identifier (`CUSTOM_CAUSE_PATTERN`)."""
    if not isinstance(name, str) or not CUSTOM_CAUSE_PATTERN.fullmatch(name):
        raise ValueError(
            f"{quote(name)} is not a cause name (a lower-case letter, then up to 63 lower-case "
            "letters, digits or '_')"
        )
    if name in Cause._value2member_map_:
        raise ValueError(f"{quote(name)} is a built-in cause, not a custom one")
    return _CUSTOM_CAUSES.setdefault(name, CustomCause(name))


def parse_cause(name: str) -> Cause | CustomCause:
    """A built-in cause by its value, else the custom cause of that name (ValueError when the
    name cannot be one)."""
    try:
        return Cause(name)
    except ValueError:
        return custom_cause(name)


@dataclass(frozen=True)
class Detection:
    """One detection: what the detector saw, where, and when.

    `cells` are the anomaly's cells when the detector knows them (the oracle and injected
    detections, a sensed threshold's doorway, the cells a sensed cable or a caught brush lies
    in, a stranded robot's own cell; empty for the wheels detector). `robot_cell` is where the
    robot was when it was detected (the cable recovery returns there). `tick` is the control
    tick it entered the pipeline on, so the responder can report its latency in ticks.
    """

    cause: Cause | CustomCause
    """A built-in cause; a custom one only in an injected detection."""
    cells: tuple[Cell, ...]
    evidence: Mapping[str, Any]
    sim_time: float
    tick: int = 0
    robot_cell: Cell | None = None
    anomaly_id: str | None = None
    source: DetectionSource = DetectionSource.DETECTOR

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record for events and the run JSON."""
        return {
            "cause": self.cause.value,
            "cells": [list(c) for c in self.cells],
            "evidence": dict(self.evidence),
            "sim_time": self.sim_time,
            "tick": self.tick,
            "robot_cell": list(self.robot_cell) if self.robot_cell is not None else None,
            "anomaly_id": self.anomaly_id,
            "source": self.source.value,
        }


@dataclass(frozen=True)
class Observation:
    """What every detector sees on one control tick: the robot's readings and its plan.

    `planned_cells` are the next cells the executor will drive to, nearest first (the targets
    of the coming MOVE instructions or the cells of the current GO_TO path); the robot's own
    cell is not included. `floor_scan`, `motor_loads`, `lidar` and `cliff` are None unless the
    observation was read with `sensing=True`; `wheel_drop` and `odometry` are always read (None
    only in observations built by hand).
    """

    tick: int
    sim_time: float
    pose: Pose2D
    imu: ImuReading
    contacts: Contacts
    cell: Cell
    planned_cells: tuple[Cell, ...] = ()
    floor_scan: FloorScan | None = None
    wheel_drop: tuple[bool, bool] | None = None
    motor_loads: MotorLoads | None = None
    odometry: tuple[float, float] | None = None
    """Accumulated wheel travel (left, right), metres, from the encoders."""
    lidar: LidarScan | None = None
    """The planar lidar's latest scan (with `sensing`): the ridge sensor takes what it sees off
    the map's walls for objects, whose faces the floor array would read as ridges."""
    cliff: CliffScan | None = None
    """The downward cliff sensors (with `sensing`)."""
    goal_active: bool | None = None
    """The executor is driving a coverage goal (the progress checker's clock runs only then);
    None in observations built by hand."""

    @classmethod
    def read(
        cls,
        robot: RobotIO,
        grid: GridMap,
        *,
        tick: int,
        planned_cells: Sequence[Cell] = (),
        sensing: bool = False,
        goal_active: bool | None = None,
    ) -> Observation:
        """Read one observation from a robot (the runtime calls this once per control tick).

        The wheel-drop switches and the odometry are always read: they are cheap, and the
        high-centred detector needs them in every mode (without it a stranding looks like a
        flip). With `sensing` it also reads the floor array, the motor loads, the lidar and the
        cliff sensors, which the other sensor detectors need; off, those stay None (the oracle
        detectors do without, and the floor array's cast is not free).
        """
        pose = robot.pose()
        return cls(
            tick=tick,
            sim_time=robot.sim_time,
            pose=pose,
            imu=robot.imu(),
            contacts=robot.contacts(),
            cell=grid.world_to_cell(pose.x, pose.y),
            planned_cells=tuple((int(r), int(c)) for r, c in planned_cells),
            floor_scan=robot.floor_scan() if sensing else None,
            wheel_drop=robot.wheel_drop(),
            motor_loads=robot.motor_loads() if sensing else None,
            odometry=robot.odometry(),
            lidar=robot.lidar() if sensing else None,
            cliff=robot.cliff_sensors() if sensing else None,
            goal_active=goal_active,
        )


class Detector(Protocol):
    """A standalone detector: watches one cause, returns at most one detection per tick."""

    cause: Cause

    def detect(self, obs: Observation) -> Detection | None: ...

    def reset(self) -> None:
        """Forget episode state (a new run)."""
        ...
