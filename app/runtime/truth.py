"""The ground-truth feed: where the anomalies really are, for the two readers allowed to know.

Ground truth goes to the referee (to label a failure "stuck on a cable" rather than "stuck") and
to the oracle detectors (the dissertation's fake detection, scenario `"detection": "oracle"`),
which are told each anomaly's cells and fire when the route is about to enter them. Nothing
else in the pipeline reads the simulator's anomaly list.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from app.anomalies import ANOMALY_KINDS, KindContext
from app.pipeline.detection.bank import DetectorBank
from app.pipeline.detection.base import Cause
from app.pipeline.detection.oracle import InjectedAnomaly
from app.runtime.referee import AnomalyCells, FailureReason
from app.sim.simulator import Simulator

if TYPE_CHECKING:
    from app.runtime.schedule import AnomalySchedule

CABLE_MOVED_M = 0.01
"""A deformable anomaly whose vertices moved this far since the oracles were last told is
re-reported to them."""


class GroundTruth:
    """Reads the simulator's anomalies for the referee and the oracles (owner thread only)."""

    def __init__(
        self,
        sim: Simulator,
        ctx: KindContext,
        schedule: AnomalySchedule,
        *,
        oracles: DetectorBank | None,
    ) -> None:
        self._sim, self._ctx, self._schedule = sim, ctx, schedule
        self._oracles = oracles
        self._told_vertices: dict[int, np.ndarray] = {}

    def _live(self):  # (item, kind, vertices) for every anomaly in the world, in sim order
        for active in self._sim.anomalies():
            item = self._schedule.by_sim_id(active.id)
            if item is not None:
                yield item, ANOMALY_KINDS[item.entry.type], active.vertices

    def referee_cells(self) -> list[AnomalyCells]:
        """Each anomaly's label and its cells now (the referee's failure label only)."""
        return [
            AnomalyCells(
                FailureReason(kind.failure_label),
                kind.current_cells(self._ctx, item.entry, verts),
            )
            for item, kind, verts in self._live()
        ]

    def tell_oracles(self) -> None:
        """Give every oracle detector the anomalies of its cause, as they lie now."""
        bank = self._oracles
        if bank is None:
            return
        anomalies = []
        self._told_vertices = {}
        for item, kind, verts in self._live():
            cells = kind.oracle_cells(self._ctx, item.entry, verts)
            if cells is None:
                continue
            if verts is not None:
                self._told_vertices[int(item.sim_id or 0)] = verts
            anomalies.append(
                InjectedAnomaly(f"{kind.name}:{item.sim_id}", Cause(kind.cause), cells)
            )
        for cause in {Cause(k.cause) for k in ANOMALY_KINDS.values()}:
            oracle = bank.oracle(cause)
            if oracle is not None:
                oracle.set_anomalies(anomalies)

    def refresh_if_moved(self) -> None:
        """Re-tell the oracles once a deformable anomaly they know has moved."""
        if self._oracles is None or not self._told_vertices:
            return
        for active in self._sim.anomalies():
            old = self._told_vertices.get(active.id)
            if old is None or active.vertices is None or old.shape != active.vertices.shape:
                continue
            if float(np.max(np.abs(active.vertices[:, :2] - old[:, :2]))) >= CABLE_MOVED_M:
                self.tell_oracles()
                return
