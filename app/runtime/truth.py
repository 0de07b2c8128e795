"""The ground-truth feed: where the anomalies really are, for the two readers allowed to know.

Ground truth goes to the referee (to label a failure "stuck on a cable" rather than "stuck"), to
the oracle detectors (the dissertation's fake detection, scenario `"detection": "oracle"`) and to
the person who acknowledges a request for help (who sees the cable they are asked about).
Each oracle pulls the anomalies of its cause from `GroundTruth.oracle_anomalies` inside its own
`detect`, so it knows an anomaly's cells only when deciding whether to fire, and reports them
only in the detection it fires. Nothing else in the pipeline reads the simulator's anomaly
list (tests/runtime/test_ground_truth_guard.py runs whole scenarios with a feed that raises
for any other reader).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

from app.anomalies import ANOMALY_KINDS, KindContext
from app.maps import Cell, cells_within
from app.pipeline.detection.bank import DetectorBank
from app.pipeline.detection.base import Cause
from app.pipeline.detection.oracle import InjectedAnomaly
from app.runtime.referee import AnomalyCells, FailureReason
from app.sim.simulator import Simulator

if TYPE_CHECKING:
    from app.runtime.schedule import AnomalySchedule

CABLE_MOVED_M = 0.01
"""A deformable anomaly whose vertices moved this far since the oracles last read it has its
cells recomputed."""


class GroundTruth:
    """Reads the simulator's anomalies for the referee and the oracles (owner thread only).

    `oracles`: the detector bank whose oracle detectors are given `oracle_anomalies` as their
    feed (None: no oracles read ground truth, the "detectors" mode).
    """

    def __init__(
        self,
        sim: Simulator,
        ctx: KindContext,
        schedule: AnomalySchedule,
        *,
        oracles: DetectorBank | None,
    ) -> None:
        self._sim, self._ctx, self._schedule = sim, ctx, schedule
        self._told: list[InjectedAnomaly] | None = None
        self._told_vertices: dict[int, np.ndarray] = {}
        self._moved_at: tuple[float, bool] | None = None
        if oracles is not None:
            for cause in {Cause(k.cause) for k in ANOMALY_KINDS.values()}:
                oracle = oracles.oracle(cause)
                if oracle is not None:
                    oracle.feed = self.oracle_anomalies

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

    def within_reach(self, cause: Cause, cells: Iterable[Cell]) -> list[int]:
        """Sim ids of the anomalies of `cause` a person can carry away lying within one cell of
        `cells` now: what a person asked for help there sees and takes (the run's
        acknowledgement only, when the detection did not name the anomaly)."""
        near = cells_within(set(cells), 1)
        return [
            int(item.sim_id or 0)
            for item, kind, verts in self._live()
            if kind.removed_by_person
            and Cause(kind.cause) is cause
            and near.intersection(kind.current_cells(self._ctx, item.entry, verts))
        ]

    def changed(self) -> None:
        """An anomaly was added to or removed from the world: the next read recomputes."""
        self._told = None

    def oracle_anomalies(self) -> list[InjectedAnomaly]:
        """Every anomaly an oracle watches, with its cells as it lies now (recomputed when one
        was added or removed, or a deformable one moved `CABLE_MOVED_M`)."""
        if self._told is not None and not self._moved():
            return self._told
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
        self._told, self._moved_at = anomalies, None
        return anomalies

    def _moved(self) -> bool:
        if not self._told_vertices:
            return False
        # Every oracle asks on every tick: compare the vertices once per sim time.
        now = self._sim.sim_time
        if self._moved_at is not None and self._moved_at[0] == now:
            return self._moved_at[1]
        moved = self._vertices_moved()
        self._moved_at = (now, moved)
        return moved

    def _vertices_moved(self) -> bool:
        for active in self._sim.anomalies():
            old = self._told_vertices.get(active.id)
            if old is None or active.vertices is None or old.shape != active.vertices.shape:
                continue
            if float(np.max(np.abs(active.vertices[:, :2] - old[:, :2]))) >= CABLE_MOVED_M:
                return True
        return False
