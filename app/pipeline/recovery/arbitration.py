"""Arbitration: which detection the recovery controller answers next, and what waits.

A detection that arrives while the controller is busy waits in a `DetectionQueue`, never
dropped; one of an anomaly already waiting is merged into it. A waiting detection with cells (a
threshold, a cable seen ahead) becomes due when the robot's cell or its next planned cells touch
them; one without cells (a lift, a stranding) or a reactive one (the brush caught something) is
due at once. A doorway that is due makes a waiting cable lying in it due as well. Among
detections due together a cable lying in a doorway that is also due goes first (the cable is
moved before the doorway is crossed perpendicularly), then the FMEA severity, then the oldest.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

from app.maps import Cell, cells_within
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.recovery.fmea import FmeaRow

QUEUE_LOOKAHEAD_CELLS = 3
"""A queued detection with cells becomes due when they touch the robot's cell or one of its
next this many planned cells (as the sensed ridge detectors report)."""


def same_anomaly(a: Detection, b: Detection | None, radius: int = 1) -> bool:
    """Whether two detections are of one anomaly: same cause, and the same anomaly id, or
    (sensed, no id) cells within `radius` cells of each other."""
    if b is None or a.cause is not b.cause:
        return False
    if a.anomaly_id is not None or b.anomaly_id is not None:
        return a.anomaly_id == b.anomaly_id
    if not a.cells and not b.cells:
        return True
    return bool(cells_within(b.cells, radius) & set(a.cells))


def cable_in_doorway(d: Detection, door_cells: Iterable[Cell]) -> bool:
    """Whether `d` is a cable lying in (or within a cell of) a doorway's cells: crossing that
    doorway over it strands the robot, so the cable is moved first."""
    return d.cause is Cause.CABLE and bool(cells_within(door_cells) & set(d.cells))


def _door_cells(detections: Iterable[Detection]) -> list[Cell]:
    return [c for d in detections if d.cause is Cause.DOORWAY_BOUNDARY for c in d.cells]


def priority(d: Detection, row: FmeaRow, others: Sequence[Detection]) -> tuple[int, int, int]:
    """Sort key among detections due together (largest first): a cable touching a doorway that
    is also due, then the FMEA severity, then the oldest."""
    blocks_door = cable_in_doorway(d, _door_cells(others))
    return (int(blocks_door), row.severity.level.rank, -d.tick)


def is_due(detection: Detection, obs: Observation) -> bool:
    """Whether a waiting detection matters now (see the module docstring)."""
    if not detection.cells or detection.evidence.get("rule") == "brush_load":
        return True
    cells = set(detection.cells)
    return any(c in cells for c in (obs.cell, *obs.planned_cells[:QUEUE_LOOKAHEAD_CELLS]))


class DetectionQueue:
    """Detections waiting for the controller, oldest first (a pre-empted one goes first)."""

    def __init__(self, radius: int = 1) -> None:
        self.radius = radius
        self._items: list[Detection] = []

    def __len__(self) -> int:
        return len(self._items)

    @property
    def items(self) -> tuple[Detection, ...]:
        return tuple(self._items)

    def holds(self, detection: Detection) -> bool:
        """Whether a detection of the same anomaly is waiting already."""
        return any(same_anomaly(detection, q, self.radius) for q in self._items)

    def add(self, detection: Detection, *, first: bool = False) -> None:
        self._items.insert(0 if first else len(self._items), detection)

    def take_same(self, detection: Detection) -> list[Detection]:
        """Remove and return the waiting detections of `detection`'s anomaly (it is being
        answered now)."""
        same = [q for q in self._items if same_anomaly(q, detection, self.radius)]
        self._items = [q for q in self._items if q not in same]
        return same

    def next_due(
        self, obs: Observation, lookup: Callable[[Cause], FmeaRow | None]
    ) -> tuple[Detection, FmeaRow] | None:
        """Remove and return the detection to answer now, with its row; None when none is due.
        A waiting detection whose cause lost its FMEA row is dropped (nothing can answer it)."""
        self._items = [q for q in self._items if lookup(q.cause) is not None]
        due = [q for q in self._items if is_due(q, obs)]
        if not due:
            return None
        # A doorway about to be crossed makes a waiting cable lying in it due too (and first):
        # crossing a threshold with the cable on it strands the robot.
        door_cells = _door_cells(due)
        if door_cells:
            due += [q for q in self._items if q not in due and cable_in_doorway(q, door_cells)]
        rows = {id(d): lookup(d.cause) for d in due}
        pick = max(due, key=lambda d: priority(d, rows[id(d)], due))  # type: ignore[arg-type]
        self._items.remove(pick)
        row = rows[id(pick)]
        assert row is not None
        return pick, row
