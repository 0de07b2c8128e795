"""The anomaly schedule: a run's anomalies, from the scenario and added live, and their states."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from app.anomalies import AnomalyEntry
from app.maps import Cell


class ScheduleState(StrEnum):
    """Where a scheduled anomaly is in its life."""

    PENDING = "pending"
    """Not in the world yet (its `at_s` is still ahead, or it could not be placed yet)."""
    ACTIVE = "active"
    """In the world; `sim_id` is its simulator id."""
    ENDED = "ended"
    """Taken out again (removed, or ended by a person setting the robot upright)."""


@dataclass
class ScheduledAnomaly:
    index: int
    entry: AnomalyEntry
    state: ScheduleState = ScheduleState.PENDING
    sim_id: int | None = None
    added_at: float = 0.0
    cells: tuple[Cell, ...] = ()
    """The cells it covers as placed (the kind's `covered_cells`)."""
    auto_placed: bool = False
    reason: str = ""


class AnomalySchedule:
    """The run's anomalies in the order they were scheduled."""

    def __init__(self, entries: tuple[AnomalyEntry, ...] = ()) -> None:
        self.items = [ScheduledAnomaly(i, e) for i, e in enumerate(entries)]

    def due(self, now: float) -> list[ScheduledAnomaly]:
        """Pending anomalies whose time has come (no `at_s`: from the start)."""
        return [
            item
            for item in self.items
            if item.state is ScheduleState.PENDING
            and (item.entry.at_s is None or now >= item.entry.at_s - 1e-9)
        ]

    def append(self, entry: AnomalyEntry) -> ScheduledAnomaly:
        item = ScheduledAnomaly(len(self.items), entry)
        self.items.append(item)
        return item

    def activate(
        self, item: ScheduledAnomaly, sim_id: int, now: float, cells: tuple[Cell, ...]
    ) -> None:
        item.state, item.sim_id, item.added_at, item.cells = (
            ScheduleState.ACTIVE,
            sim_id,
            now,
            cells,
        )

    def active(self) -> list[ScheduledAnomaly]:
        return [item for item in self.items if item.state is ScheduleState.ACTIVE]

    def by_sim_id(self, sim_id: int) -> ScheduledAnomaly | None:
        return next((i for i in self.active() if i.sim_id == sim_id), None)

    def end(self, item: ScheduledAnomaly) -> None:
        item.state = ScheduleState.ENDED
