"""The detector bank: the registry of detectors per detection mode, run each tick, plus injections.

`DetectorBank` is the detection node. It also carries the fake-detection publisher: a detection
handed to `DetectorBank.inject` comes out of the next `run` exactly where a detector's output
does, so the responder cannot tell the two apart except by `Detection.source`.
`DETECTOR_REGISTRY` is the registry, an explicit dict from detection mode to the named
detectors of that mode and how each is built: "oracle" (the dissertation's fake detection, told
the scenario's anomalies) or "detectors" (sensor detectors only, reading the robot).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from app.maps import Cell, GridMap
from app.pipeline.detection.base import (
    Cause,
    CustomCause,
    Detection,
    DetectionSource,
    Detector,
    Observation,
)
from app.pipeline.detection.cable import BrushLoadDetector, CableDetector
from app.pipeline.detection.cliff import CliffDetector
from app.pipeline.detection.oracle import InjectedAnomaly, OracleDetector
from app.pipeline.detection.progress import ProgressChecker
from app.pipeline.detection.ridges import RidgeSensor
from app.pipeline.detection.slippage import WheelSlippageDetector
from app.pipeline.detection.stranding import HighCentredDetector
from app.pipeline.detection.surface import SurfaceChangeDetector
from app.pipeline.detection.threshold import ThresholdDetector
from app.pipeline.detection.wheels import WheelsOffGroundDetector
from app.quoting import quote


class DetectorBank:
    """The detection node: runs every detector of the registry each tick, plus injections.

    `detectors` maps a name to each detector (in oracle mode the names are the causes, one
    detector each; the sensor detectors have their own names, two of them watch cables).
    `run` returns injected detections first (stamped with this tick, sim time and robot cell),
    then the detectors' output in registry order.
    """

    def __init__(self, detectors: Mapping[str, Detector]) -> None:
        self.detectors: dict[str, Detector] = dict(detectors)
        self._injected: list[Detection] = []

    def inject(
        self,
        cause: Cause | CustomCause | str,
        cells: Iterable[Cell] = (),
        *,
        evidence: Mapping[str, Any] | None = None,
        anomaly_id: str | None = None,
    ) -> None:
        """Queue a detection (the fake-detection publisher); it enters on the next `run`.

        A string names a built-in cause; a cause of the operator's own FMEA rows comes as its
        `CustomCause` (the caller checked it against the table). Raises ValueError for an
        unknown cause.
        """
        if not isinstance(cause, CustomCause):
            try:
                cause = Cause(cause)
            except ValueError:
                known = ", ".join(c.value for c in Cause)
                raise ValueError(
                    f"unknown detection cause {quote(cause)} (known: {known})"
                ) from None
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

    def oracle(self, cause: Cause | str) -> OracleDetector | None:
        """The registry's oracle for `cause`, if that cause is watched by one."""
        for detector in self.detectors.values():
            if isinstance(detector, OracleDetector) and detector.cause == cause:
                return detector
        return None

    def reset(self) -> None:
        self._injected.clear()
        for detector in self.detectors.values():
            detector.reset()


@dataclass
class DetectorContext:
    """What a detector of the registry is built from: the scenario's injected anomalies (the
    oracles' feed) and the robot's own map (the sensor detectors' walls and doorways)."""

    anomalies: Sequence[InjectedAnomaly] = ()
    grid: GridMap | None = None
    _ridges: RidgeSensor | None = field(default=None, init=False, repr=False)

    def map(self) -> GridMap:
        if self.grid is None:
            raise ValueError("the sensor detectors need the robot's map: build_detectors(grid=...)")
        return self.grid

    def ridges(self) -> RidgeSensor:
        """One ridge sensor for the bank: the threshold and cable detectors judge each ridge
        together, so it is one or the other, never both."""
        if self._ridges is None:
            self._ridges = RidgeSensor(self.map())
        return self._ridges


DetectorFactory = Callable[[DetectorContext], Detector]

DETECTOR_REGISTRY: dict[str, dict[str, DetectorFactory]] = {
    "oracle": {
        # The flip rule of the sensed mode, with the high-centred detector beside it: a robot
        # stranded upright on a threshold (wheels hanging, ~0.04 rad) is not a flip, and asking
        # the person to set it upright hid the stranding (their lift carried it over the ridge).
        Cause.WHEELS_OFF_GROUND: lambda ctx: WheelsOffGroundDetector(),
        Cause.HIGH_CENTRED: lambda ctx: HighCentredDetector(),
        Cause.DOORWAY_BOUNDARY: lambda ctx: OracleDetector(Cause.DOORWAY_BOUNDARY, ctx.anomalies),
        Cause.CABLE: lambda ctx: OracleDetector(Cause.CABLE, ctx.anomalies),
        Cause.SHEAR_CLIFF: lambda ctx: OracleDetector(Cause.SHEAR_CLIFF, ctx.anomalies),
        Cause.WHEEL_SLIPPAGE: lambda ctx: OracleDetector(Cause.WHEEL_SLIPPAGE, ctx.anomalies),
        Cause.SEMI_STATIC_OBJECT: lambda ctx: OracleDetector(
            Cause.SEMI_STATIC_OBJECT, ctx.anomalies
        ),
        Cause.SMALL_SURFACE_CHANGE: lambda ctx: OracleDetector(
            Cause.SMALL_SURFACE_CHANGE, ctx.anomalies
        ),
        # No oracle knows an error nobody listed: the progress checker watches in both modes.
        Cause.NO_PROGRESS: lambda ctx: ProgressChecker(ctx.grid),
    },
    "detectors": {
        "wheels_off_ground": lambda ctx: WheelsOffGroundDetector(),
        "threshold": lambda ctx: ThresholdDetector(ctx.ridges()),
        "cable": lambda ctx: CableDetector(ctx.ridges()),
        "brush_load": lambda ctx: BrushLoadDetector(ctx.map()),
        "high_centred": lambda ctx: HighCentredDetector(),
        "cliff": lambda ctx: CliffDetector(ctx.map()),
        "progress": lambda ctx: ProgressChecker(ctx.map()),
        "wheel_slippage": lambda ctx: WheelSlippageDetector(),
        "surface_change": lambda ctx: SurfaceChangeDetector(ctx.ridges()),
    },
}
"""The registry: detection mode -> detector name -> how to build it. Causes without a detector
in a mode can still be injected."""


def build_detectors(
    mode: str = "oracle",
    anomalies: Sequence[InjectedAnomaly] = (),
    *,
    grid: GridMap | None = None,
) -> DetectorBank:
    """A bank with the registry's detectors of `mode`.

    Args:
        mode: "oracle" (the oracles, told about `anomalies`, wheels-off-ground and
            high-centred) or "detectors" (the sensor detectors; observations must be read
            with `sensing=True`).
        anomalies: the scenario's injected anomalies, for the oracles.
        grid: the robot's map; the sensor detectors need it.

    Raises ValueError for an unknown mode, or "detectors" without a grid.
    """
    factories = DETECTOR_REGISTRY.get(mode)
    if factories is None:
        raise ValueError(f"unknown detection mode {mode!r} (known: {', '.join(DETECTOR_REGISTRY)})")
    ctx = DetectorContext(anomalies, grid)
    return DetectorBank({name: make(ctx) for name, make in factories.items()})
