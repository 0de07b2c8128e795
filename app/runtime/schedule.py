"""The anomaly schedule: a run's anomalies, from the scenario and added live, and their states.

`AnomalySchedule` is the bookkeeping; `LiveAnomalies` does the owner thread's work on it: it adds
what is due to the simulator, adds and removes anomalies on command, and tells the oracles and
the event bus each time.

Anomalies added on command are bounded: at most `max_live` in the world at once, and none on a
cell another one covers (each kind says which cells it covers), so a client cannot stack
cables or pile thresholds into one doorway. The checks run on the owner thread, where commands
are serialised, so two requests racing for one place cannot both win.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from app.anomalies import ANOMALY_KINDS, AnomalyEntry, KindContext, Placement, PlacementError
from app.maps import Cell
from app.pipeline.events import AnomalyChanged
from app.runtime.truth import GroundTruth
from app.scenario import ScenarioError
from app.sim.simulator import Simulator


class AnomalyLimitReached(RuntimeError):
    """The run already holds as many anomalies as it may (the API answers 409)."""


class CellTaken(ValueError):
    """A placement covers a cell another anomaly in the world covers (the API answers 422)."""

    def __init__(self, cell: Cell, holder: ScheduledAnomaly) -> None:
        super().__init__(
            f"cell {list(cell)} already holds anomaly {holder.sim_id} ({holder.entry.type}); "
            "anomalies do not stack"
        )
        self.cell = cell
        self.holder = holder

    def __reduce__(self) -> tuple[Any, ...]:
        # Raised in a run's own process and answered in the server's: rebuilt from its fields.
        return (type(self), (self.cell, self.holder))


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

    def occupied(self) -> dict[Cell, ScheduledAnomaly]:
        """Every cell an anomaly in the world covers, and that anomaly."""
        return {cell: item for item in self.active() for cell in item.cells}

    def by_sim_id(self, sim_id: int) -> ScheduledAnomaly | None:
        return next((i for i in self.active() if i.sim_id == sim_id), None)

    def end(self, item: ScheduledAnomaly) -> None:
        item.state = ScheduleState.ENDED


class LiveAnomalies:
    """Adds and removes a run's anomalies in the simulator (owner thread only)."""

    def __init__(
        self,
        sim: Simulator,
        ctx: KindContext,
        schedule: AnomalySchedule,
        truth: GroundTruth,
        *,
        publish: Callable[..., None],
        max_live: int | None = None,
    ) -> None:
        """`max_live` bounds the anomalies in the world that commands may add to (None: no
        bound, for headless scenarios)."""
        self._sim, self._ctx, self._schedule, self._truth = sim, ctx, schedule, truth
        self._publish = publish
        self._max_live = max_live

    def add_due(self) -> None:
        """Add every scheduled anomaly whose time has come. One that cannot be placed yet (the
        robot stands on it) waits; one that can never be placed is a scenario error."""
        now = self._sim.sim_time
        for item in self._schedule.due(now):
            try:
                self._add_to_sim(item)
            except ValueError as exc:
                if item.entry.at_s is None or now == 0.0:
                    raise ScenarioError(f"scenario: anomalies[{item.index}]: {exc}") from None
                continue

    def add(self, entry: AnomalyEntry, auto_placed: bool = False, reason: str = "") -> int:
        """Put an anomaly in the world now; returns its sim id. Raises, the world unchanged,
        AnomalyLimitReached when the run holds `max_live` already, CellTaken when one of its
        cells holds another anomaly, and ValueError when the simulator refuses it."""
        if entry.type not in ANOMALY_KINDS:
            raise ValueError(f"unknown anomaly type {entry.type!r}")
        self._check_limit()
        taken = self._schedule.occupied()
        for cell in ANOMALY_KINDS[entry.type].covered_cells(self._ctx, entry):
            if cell in taken:
                raise CellTaken(cell, taken[cell])
        item = self._schedule.append(entry)
        item.auto_placed, item.reason = auto_placed, reason
        try:
            return self._add_to_sim(item)
        except ValueError:
            self._schedule.items.remove(item)
            raise

    def place_on_route(self, kind_name: str, route: Sequence[Cell]) -> tuple[int, Placement]:
        """Add an anomaly of the kind where `route` (the robot's cell first) meets it soon:
        the kind's first candidate whose cells are free and that the simulator accepts.
        Raises AnomalyLimitReached, or PlacementError (field "type") when no place is left."""
        kind = ANOMALY_KINDS[kind_name]
        self._check_limit()
        taken = self._schedule.occupied()
        refused: ValueError | None = None
        for where in kind.route_candidates(self._ctx, route):
            if any(cell in taken for cell in kind.covered_cells(self._ctx, where.entry)):
                continue
            try:
                return self.add(where.entry, auto_placed=True, reason=where.reason), where
            except ValueError as exc:  # the simulator refused this place: try the next one
                refused = exc
        if refused is not None:
            raise PlacementError(f"type: {refused}", field="type")
        raise PlacementError(
            f"type: every place on the route ahead where a {kind.name} would go already holds "
            "an anomaly; give a position",
            field="type",
        )

    def remove(self, sim_id: int) -> None:
        """Take an anomaly out of the world."""
        self._sim.remove_anomaly(sim_id)
        item = self._schedule.by_sim_id(sim_id)
        if item is not None:
            self._schedule.end(item)
        self._truth.changed()
        if item is not None:
            self._changed(item, "removed")

    def _check_limit(self) -> None:
        live = len(self._schedule.active())
        if self._max_live is not None and live >= self._max_live:
            raise AnomalyLimitReached(
                f"the run holds {live} anomalies, the most this server allows at once; "
                "start a new run to place more"
            )

    def end_righted(self) -> None:
        """Mark ended what setting the robot upright ended (a flip)."""
        for item in self._schedule.active():
            if ANOMALY_KINDS[item.entry.type].ends_when_righted:
                self._schedule.end(item)

    def _add_to_sim(self, item: ScheduledAnomaly) -> int:
        kind = ANOMALY_KINDS[item.entry.type]
        sim_id = self._sim.add_anomaly(kind.sim_spec(item.entry))
        cells = kind.covered_cells(self._ctx, item.entry)
        self._schedule.activate(item, sim_id, self._sim.sim_time, cells)
        self._truth.changed()
        self._changed(item, "added")
        return sim_id

    def _changed(self, item: ScheduledAnomaly, action: str) -> None:
        fields: dict[str, Any] = {"anomaly": item.entry.type, "action": action}
        self._publish(AnomalyChanged, cells=tuple(item.entry.cells), **fields)
