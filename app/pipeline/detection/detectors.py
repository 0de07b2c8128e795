"""Detectors: the detection node's standalone detectors, their registry and injected detections.

The dissertation's detection node polled its sensors, ran one small detector per failure cause
and handed a detection to the responder. Here every detector is an object with one method,
`detect(observation) -> Detection | None`, run every control tick (20 Hz sim time; the original
polled at 1 Hz) by a `DetectorBank`, which also carries the fake-detection publisher: a detection
handed to `DetectorBank.inject` comes out of the next `run` exactly where a detector's output
does, so the responder cannot tell the two apart except by `Detection.source`.

Detectors:

- `WheelsOffGroundDetector`: tilt from the orientation quaternion above 0.4 rad, or every wheel
  off the floor for a short hold (one tick without wheel contact happens on a bump).
- `OracleDetector`: stands in for the doorway-boundary and cable detectors the dissertation did
  not build (it triggered those by hand; autonomous detection is issue [8]). It is given the
  scenario's injected anomalies explicitly and fires when the robot's planned route is about to
  take it onto an anomaly: one of the next `lookahead` planned cells (the cell next to the
  anomaly, then the anomaly) is an anomaly cell. It reports the anomaly's cells.

Every detector fires once per anomaly episode, not once per tick: it disarms when it fires and
re-arms only when the situation has cleared.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any, Protocol

import numpy as np

from app.geometry import tilt_from_quat
from app.maps import Cell, GridMap
from app.pipeline.robot_io import Contacts, ImuReading, Pose2D, RobotIO


class Cause(StrEnum):
    """The failure causes of the FMEA table (the dissertation's Table 4.2 and its extensions)."""

    DOORWAY_BOUNDARY = "doorway_boundary"
    """A raised threshold across a doorway that strands the robot when met at a shallow angle."""
    CABLE = "cable"
    """A loose cable on the floor that the brush roll can draw in."""
    WHEELS_OFF_GROUND = "wheels_off_ground"
    """The robot is tipped or flipped: tilt above the limit or no wheel on the floor."""
    SHEAR_CLIFF = "shear_cliff"
    """A drop in the floor (stairs, a sunken room) ahead of the robot."""
    SMALL_SURFACE_CHANGE = "small_surface_change"
    """A small step between floor surfaces (rug edge, tile to carpet)."""
    WHEEL_SLIPPAGE = "wheel_slippage"
    """The wheels turn but the robot does not make progress (skill check_progress)."""
    SEMI_STATIC_OBJECT = "semi_static_object"
    """An object that blocks the route and that only a person can move (a bag, a chair)."""


class DetectionSource(StrEnum):
    """Where a detection came from."""

    DETECTOR = "detector"
    """A detector of the registry saw it in the robot's readings."""
    ORACLE = "oracle"
    """The oracle detector matched the planned route against the scenario's injected anomalies."""
    INJECTED = "injected"
    """Handed in from outside (the fake-detection publisher: API, tests, scenario scripts)."""


@dataclass(frozen=True)
class Detection:
    """One detection: what the detector saw, where, and when.

    `cells` are the anomaly's cells when the detector knows them (the oracle and injected
    detections; empty for the wheels detector). `robot_cell` is where the robot was when it was
    detected (the cable recovery returns there). `tick` is the control tick it entered the
    pipeline on, so the responder can report its latency in ticks.
    """

    cause: Cause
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
    cell is not included.
    """

    tick: int
    sim_time: float
    pose: Pose2D
    imu: ImuReading
    contacts: Contacts
    cell: Cell
    planned_cells: tuple[Cell, ...] = ()

    @classmethod
    def read(
        cls,
        robot: RobotIO,
        grid: GridMap,
        *,
        tick: int,
        planned_cells: Sequence[Cell] = (),
    ) -> Observation:
        """Read one observation from a robot (the runtime calls this once per control tick)."""
        pose = robot.pose()
        return cls(
            tick=tick,
            sim_time=robot.sim_time,
            pose=pose,
            imu=robot.imu(),
            contacts=robot.contacts(),
            cell=grid.world_to_cell(pose.x, pose.y),
            planned_cells=tuple((int(r), int(c)) for r, c in planned_cells),
        )


class Detector(Protocol):
    """A standalone detector: watches one cause, returns at most one detection per tick."""

    cause: Cause

    def detect(self, obs: Observation) -> Detection | None: ...

    def reset(self) -> None:
        """Forget episode state (a new run)."""
        ...


# ---------------------------------------------------------------------------------------------
# Wheels off ground
# ---------------------------------------------------------------------------------------------


@dataclass
class WheelsOffGroundDetector:
    """Tilt above `tilt_limit` (immediately) or no wheel on the floor for `contact_loss_s`.

    The tilt comes from the orientation quaternion (`tilt_from_quat`), not the accelerometer,
    because the accelerometer also measures the robot's own accelerations while it drives.
    One detection per episode: it re-arms once the robot is upright again (`is_upright`).
    """

    tilt_limit: float = 0.4
    """Radians; the dissertation's 0.4 rad in x or y. A stranded robot tilts ~0.13 rad."""
    contact_loss_s: float = 0.2
    """How long every wheel must be off the floor before that alone counts (bumps are shorter)."""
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
        lifted = self._lost_since is not None and lost_for >= self.contact_loss_s - 1e-9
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


# ---------------------------------------------------------------------------------------------
# The oracle for injected doorway thresholds and cables
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class InjectedAnomaly:
    """An anomaly the scenario put in the world, as the oracle is told about it.

    The runtime builds these from the simulator's anomaly list: a threshold's cells are the
    doorway's cells, a cable's are the cells its vertices lie in (`cells_along`), refreshed when
    the cable moves.
    """

    anomaly_id: str
    cause: Cause
    cells: frozenset[Cell]

    def __post_init__(self) -> None:
        object.__setattr__(self, "cells", frozenset((int(r), int(c)) for r, c in self.cells))


@dataclass
class _Watch:
    anomaly: InjectedAnomaly
    armed: bool = True
    resolved: bool = False


class OracleDetector:
    """Fires when the planned route is about to take the robot onto an injected anomaly.

    "About to" means one of the next `lookahead` planned cells is an anomaly cell while the
    robot is not on one: with the default 2 the robot is about to enter the cell next to the
    anomaly on a route that goes onto it. A route that only passes alongside does not fire, so
    a doorway is crossed by the recovery exactly as often as the coverage route crosses it.

    Per anomaly it fires once per episode and re-arms when neither the robot's cell nor its next
    `lookahead` planned cells touch the anomaly. `resolve` stops watching an anomaly that a
    recovery has dealt with for good (a cable pushed out of the way).
    """

    def __init__(
        self, cause: Cause, anomalies: Iterable[InjectedAnomaly] = (), *, lookahead: int = 2
    ) -> None:
        if lookahead < 1:
            raise ValueError(f"lookahead must be >= 1, got {lookahead}")
        self.cause = cause
        self.lookahead = lookahead
        self._watches: dict[str, _Watch] = {}
        self.set_anomalies(anomalies)

    @property
    def anomalies(self) -> list[InjectedAnomaly]:
        """The anomalies of this detector's cause still watched (not resolved)."""
        return [w.anomaly for w in self._watches.values() if not w.resolved]

    @property
    def known_anomalies(self) -> list[InjectedAnomaly]:
        """Every anomaly of this detector's cause it was told about, resolved ones included
        (where a pushed cable lies now, for the routes that keep off it)."""
        return [w.anomaly for w in self._watches.values()]

    def set_anomalies(self, anomalies: Iterable[InjectedAnomaly]) -> None:
        """Replace the anomaly list (injected, removed or moved); other causes are ignored.

        Episode and resolved state are kept for ids that stay, so a cable whose cells are
        refreshed while the robot pushes it does not fire again.
        """
        watches: dict[str, _Watch] = {}
        for anomaly in anomalies:
            if anomaly.cause != self.cause:
                continue
            old = self._watches.get(anomaly.anomaly_id)
            if old is None:
                watches[anomaly.anomaly_id] = _Watch(anomaly)
            else:
                watches[anomaly.anomaly_id] = _Watch(anomaly, old.armed, old.resolved)
        self._watches = watches

    def resolve(self, anomaly_id: str) -> None:
        """Stop watching an anomaly (unknown ids are ignored: it may have been removed)."""
        watch = self._watches.get(anomaly_id)
        if watch is not None:
            watch.resolved = True

    def detect(self, obs: Observation) -> Detection | None:
        ahead = obs.planned_cells[: self.lookahead]
        fired: Detection | None = None
        for watch in self._watches.values():
            if watch.resolved:
                continue
            cells = watch.anomaly.cells
            entering = next((c for c in ahead if c in cells), None)
            on_it = obs.cell in cells
            if entering is None and not on_it:
                watch.armed = True
                continue
            if fired is not None or not watch.armed or on_it or entering is None:
                continue
            watch.armed = False
            fired = Detection(
                cause=self.cause,
                cells=tuple(sorted(cells)),
                evidence={"entering": list(entering), "cells_ahead": ahead.index(entering) + 1},
                sim_time=obs.sim_time,
                tick=obs.tick,
                robot_cell=obs.cell,
                anomaly_id=watch.anomaly.anomaly_id,
                source=DetectionSource.ORACLE,
            )
        return fired

    def reset(self) -> None:
        for watch in self._watches.values():
            watch.armed = True
            watch.resolved = False


def cells_along(grid: GridMap, points: np.ndarray, *, spacing: float = 0.02) -> frozenset[Cell]:
    """In-bounds cells a polyline of world points (N, 2 or 3) passes through, sampled every
    `spacing` metres (for a cable's current cells from its vertices)."""
    pts = np.asarray(points, dtype=float)[:, :2]
    cells: set[Cell] = set()
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        count = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
        for k in range(count + 1):
            x, y = a + (b - a) * (k / count)
            cell = grid.world_to_cell(float(x), float(y))
            if grid.in_bounds(cell):
                cells.add(cell)
    return frozenset(cells)


# ---------------------------------------------------------------------------------------------
# The bank: registry + injections
# ---------------------------------------------------------------------------------------------


class DetectorBank:
    """The detection node: runs every detector of the registry each tick, plus injections.

    `run` returns injected detections first (stamped with this tick, sim time and robot cell),
    then the detectors' output in registry order.
    """

    def __init__(self, detectors: Mapping[Cause, Detector]) -> None:
        self.detectors: dict[Cause, Detector] = dict(detectors)
        self._injected: list[Detection] = []

    def inject(
        self,
        cause: Cause | str,
        cells: Iterable[Cell] = (),
        *,
        evidence: Mapping[str, Any] | None = None,
        anomaly_id: str | None = None,
    ) -> None:
        """Queue a detection (the fake-detection publisher); it enters on the next `run`.

        Raises ValueError for an unknown cause.
        """
        try:
            cause = Cause(cause)
        except ValueError:
            known = ", ".join(c.value for c in Cause)
            raise ValueError(f"unknown detection cause {cause!r} (known: {known})") from None
        self._injected.append(
            Detection(
                cause=cause,
                cells=tuple((int(r), int(c)) for r, c in cells),
                evidence=dict(evidence or {}),
                sim_time=0.0,
                anomaly_id=anomaly_id,
                source=DetectionSource.INJECTED,
            )
        )

    def run(self, obs: Observation) -> list[Detection]:
        out = [
            replace(d, sim_time=obs.sim_time, tick=obs.tick, robot_cell=obs.cell)
            for d in self._injected
        ]
        self._injected.clear()
        for detector in self.detectors.values():
            detection = detector.detect(obs)
            if detection is not None:
                out.append(detection)
        return out

    def oracle(self, cause: Cause) -> OracleDetector | None:
        """The registry's oracle for `cause`, if that cause is watched by one."""
        detector = self.detectors.get(cause)
        return detector if isinstance(detector, OracleDetector) else None

    def reset(self) -> None:
        self._injected.clear()
        for detector in self.detectors.values():
            detector.reset()


DetectorFactory = Callable[[Sequence[InjectedAnomaly]], Detector]

DETECTOR_FACTORIES: dict[Cause, DetectorFactory] = {
    Cause.WHEELS_OFF_GROUND: lambda anomalies: WheelsOffGroundDetector(),
    Cause.DOORWAY_BOUNDARY: lambda anomalies: OracleDetector(Cause.DOORWAY_BOUNDARY, anomalies),
    Cause.CABLE: lambda anomalies: OracleDetector(Cause.CABLE, anomalies),
}
"""The registry: cause -> how to build its detector from the scenario's injected anomalies.
Causes without an entry (shear_cliff, ...) have no detector yet; they can still be injected."""


def build_detectors(anomalies: Sequence[InjectedAnomaly] = ()) -> DetectorBank:
    """A bank with one detector per registered cause, the oracles told about `anomalies`."""
    return DetectorBank({cause: make(anomalies) for cause, make in DETECTOR_FACTORIES.items()})
