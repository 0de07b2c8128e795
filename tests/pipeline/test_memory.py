"""The pipeline's memory of what it detected: matching by anomaly id, by cause and nearby cells."""

from __future__ import annotations

from app.pipeline.detection.base import Cause, Detection
from app.pipeline.recovery.memory import DetectionMemory


def det(cells, t=0.0, cause=Cause.CABLE, anomaly_id=None, **evidence):
    return Detection(cause, tuple(cells), evidence, t, anomaly_id=anomaly_id)


def test_an_anomaly_id_matches_wherever_its_cells_are_now():
    memory = DetectionMemory()
    first = memory.remember(det([(1, 1)], anomaly_id="cable:1"))
    assert memory.match(det([(9, 9)], anomaly_id="cable:1")) is first
    assert memory.match(det([(1, 1)], anomaly_id="cable:2")) is None
    again = memory.remember(det([(9, 9)], 5.0, anomaly_id="cable:1"))
    assert again is first and first.cells == {(9, 9)} and first.detections == 2
    assert first.last_seen == 5.0


def test_sensed_detections_match_by_cause_and_cells_within_a_cell():
    memory = DetectionMemory()
    entry = memory.remember(det([(4, 4), (4, 5)]))
    assert entry.key == "sensed_1"
    assert memory.match(det([(5, 6)])) is entry  # diagonal neighbour
    assert memory.match(det([(6, 6)])) is None  # two cells away
    assert memory.match(det([(4, 4)], cause=Cause.DOORWAY_BOUNDARY)) is None
    assert memory.match(det([])) is None
    other = memory.remember(det([(8, 8)]))
    assert other.key == "sensed_2" and len(memory) == 2


def test_keep_clear_holds_only_what_a_recovery_moved_and_forget_drops_it():
    memory = DetectionMemory()
    cable = memory.remember(det([(1, 1)], anomaly_id="c"))
    door = memory.remember(det([(3, 3)], cause=Cause.DOORWAY_BOUNDARY, anomaly_id="d"))
    assert memory.keep_clear() == frozenset()
    memory.moved_to(cable, [(2, 1), (2, 2)], 10.0)
    assert memory.keep_clear() == {(2, 1), (2, 2)}
    assert memory.cells_except(cable) == {(3, 3)}
    assert memory.cells_except(door) == {(2, 1), (2, 2)}
    assert cable.history[-1] == (10.0, ((2, 1), (2, 2)))
    memory.forget(cable)
    assert memory.keep_clear() == frozenset() and len(memory) == 1
