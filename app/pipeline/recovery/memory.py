"""The pipeline's memory of what it detected: each anomaly's sensed cells, and what was done.

The recovery controller may decide only from the robot's readings, the map and this memory.
Each entry is one anomaly as the pipeline knows it: its cause, the cells it was last sensed in
(or, after a recovery moved it, where the recovery left it until it is sensed again), and
whether a recovery moved it out of the way. Later detections are matched to an entry by the
anomaly id an oracle or injection carries, else by cause and overlapping cells (a sensor
detector sees the same cable again as a new ridge), so a cable already pushed aside is avoided
rather than pushed again.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from app.maps import Cell, cells_within
from app.pipeline.detection.base import Cause, Detection

MATCH_RADIUS_CELLS = 1
"""A detection without an anomaly id is the same anomaly as an entry of its cause when one of
its cells lies within this many cells (Chebyshev) of one of the entry's: a pushed cable is
seen again beside where the recovery expected it."""


@dataclass
class Remembered:
    """One anomaly as the pipeline knows it."""

    key: str
    """The detection's anomaly id, or "sensed_<n>" for a sensor detection."""
    cause: Cause
    cells: frozenset[Cell]
    """Where it was last sensed, or where a recovery expects it to lie after moving it."""
    first_seen: float
    last_seen: float
    detections: int = 1
    moved: bool = False
    """A recovery moved it out of the way: routes keep off its cells from then on."""
    blocked: frozenset[Cell] = frozenset()
    """Cells a recovery marked blocked in the robot's map (something there stops the robot):
    no later route enters them, and the run reports them as not cleanable."""
    history: list[tuple[float, tuple[Cell, ...]]] = field(default_factory=list)
    """(sim time, cells) of every detection and recovery outcome that placed it."""

    def to_dict(self) -> dict[str, object]:
        return {
            "key": self.key,
            "cause": self.cause.value,
            "cells": [list(c) for c in sorted(self.cells)],
            "first_seen": self.first_seen,
            "last_seen": self.last_seen,
            "detections": self.detections,
            "moved": self.moved,
            "blocked": [list(c) for c in sorted(self.blocked)],
        }


class DetectionMemory:
    """Every anomaly the pipeline detected, keyed by anomaly id or by a sensed-entry key."""

    def __init__(self, match_radius: int = MATCH_RADIUS_CELLS) -> None:
        self.match_radius = match_radius
        self._entries: dict[str, Remembered] = {}
        self._sensed = 0

    def __iter__(self) -> Iterator[Remembered]:
        return iter(self._entries.values())

    def __len__(self) -> int:
        return len(self._entries)

    def match(self, detection: Detection) -> Remembered | None:
        """The entry this detection is about, if the pipeline has met that anomaly before."""
        if detection.anomaly_id is not None:
            return self._entries.get(detection.anomaly_id)
        cells = frozenset(detection.cells)
        if not cells:
            return None
        near = cells_within(cells, self.match_radius)
        for entry in self._entries.values():
            if entry.cause is detection.cause and near & entry.cells:
                return entry
        return None

    def remember(self, detection: Detection) -> Remembered:
        """Record a detection: a new entry, or the matched one now sensed in these cells."""
        entry = self.match(detection)
        cells = frozenset(detection.cells)
        if entry is None:
            key = detection.anomaly_id
            if key is None:
                self._sensed += 1
                key = f"sensed_{self._sensed}"
            entry = Remembered(key, detection.cause, cells, detection.sim_time, detection.sim_time)
            self._entries[key] = entry
        else:
            entry.detections += 1
            entry.last_seen = detection.sim_time
            if cells:
                entry.cells = cells
        entry.history.append((detection.sim_time, tuple(sorted(cells))))
        return entry

    def moved_to(self, entry: Remembered, cells: Iterable[Cell], sim_time: float) -> None:
        """A recovery moved the anomaly: it is expected in `cells` until sensed again."""
        entry.cells = frozenset(cells)
        entry.moved = True
        entry.history.append((sim_time, tuple(sorted(entry.cells))))

    def block(self, entry: Remembered, cells: Iterable[Cell]) -> None:
        """A recovery marked `cells` blocked in the robot's map, for this anomaly."""
        entry.blocked = entry.blocked | frozenset(cells)

    def blocked(self) -> frozenset[Cell]:
        """Every cell a recovery marked blocked."""
        out: set[Cell] = set()
        for entry in self._entries.values():
            out |= entry.blocked
        return frozenset(out)

    def forget(self, entry: Remembered) -> None:
        """The anomaly is gone (a person carried it away)."""
        self._entries.pop(entry.key, None)

    def keep_clear(self) -> frozenset[Cell]:
        """Cells of every anomaly a recovery moved out of the way."""
        out: set[Cell] = set()
        for entry in self._entries.values():
            if entry.moved:
                out |= entry.cells
        return frozenset(out)

    def cells_except(self, entry: Remembered | None) -> frozenset[Cell]:
        """Cells of every remembered anomaly but `entry` (hazards for a responder's routes)."""
        out: set[Cell] = set()
        for other in self._entries.values():
            if other is not entry:
                out |= other.cells
        return frozenset(out)

    def to_list(self) -> list[dict[str, object]]:
        return [entry.to_dict() for entry in self._entries.values()]
