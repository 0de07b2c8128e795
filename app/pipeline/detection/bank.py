"""The detector bank: the registry of detectors per cause, run each tick, plus injections.

`DetectorBank` is the detection node. It also carries the fake-detection publisher: a detection
handed to `DetectorBank.inject` comes out of the next `run` exactly where a detector's output
does, so the responder cannot tell the two apart except by `Detection.source`.
`DETECTOR_FACTORIES` is the registry, an explicit dict from cause to how its detector is built.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import replace
from typing import Any

from app.maps import Cell
from app.pipeline.detection.base import Cause, Detection, DetectionSource, Detector, Observation
from app.pipeline.detection.oracle import InjectedAnomaly, OracleDetector
from app.pipeline.detection.wheels import WheelsOffGroundDetector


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
