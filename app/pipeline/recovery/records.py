"""Recovery records: what the run JSON keeps of every response and intervention.

`ResponseRecord` is one response to one detection (which FMEA row answered it, the tree and its
instructions, how it ended); `Intervention` is one request for a person's help and its
acknowledgement. The recovery controller fills them in as it goes; `to_dict` gives the run
JSON's `recoveries` and `interventions` entries.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol

from app.maps import Cell
from app.pipeline.detection.base import Detection
from app.pipeline.recovery.fmea import FmeaRow, Severity, SeverityKind


class ResponseOutcome(StrEnum):
    """How a response ended."""

    RUNNING = "running"
    """Not finished yet."""
    SUCCEEDED = "succeeded"
    """The recovery tree succeeded (or, for a manual solution, the person acknowledged)."""
    FAILED = "failed"
    """The recovery tree failed; a manual intervention was raised."""
    INCOMPLETE = "incomplete"
    """The recovery's instructions ran out but sensing says it did not work (a cable still on
    the lane after the sweep): another attempt followed."""
    ABORTED = "aborted"
    """Stopped by a more urgent detection (a flip during a recovery)."""
    NO_RESPONDER = "no_responder"
    """The FMEA solution has no responder yet; a manual intervention was raised."""
    UNPLANNED = "unplanned"
    """The responder could not make a plan; a manual intervention was raised."""


@dataclass
class ResponseRecord:
    """One response to one detection."""

    id: int
    detection: Detection
    row: FmeaRow
    tree: str
    started_at: float
    started_tick: int
    instructions: int = 0
    traversed_cells: tuple[Cell, ...] = ()
    details: dict[str, Any] = field(default_factory=dict)
    keep_clear: bool = False
    failure_message: str | None = None
    replan: bool | None = None
    """The plan's own replan choice (None: the run's)."""
    outcome: ResponseOutcome = ResponseOutcome.RUNNING
    finished_at: float | None = None
    intervention_id: int | None = None
    arrived_while: str = "idle"
    """The controller's state on the tick its detection arrived: "idle", or busy
    ("recovering", "awaiting_intervention")."""
    queued_tick: int | None = None
    """The tick its detection last entered the queue; None when it was answered on arrival."""
    trigger: str = "detection"
    """What started it: "detection" (a detector's or an injected one), "pre_empted" (planned
    again after a more urgent detection aborted its first response) or "sweep_check" (one more
    sweep of a cable the outcome check still saw)."""

    @property
    def settled(self) -> bool:
        """Finished: nothing in its record changes any more (a failed response's request is
        raised in the same step that ends it)."""
        return self.outcome is not ResponseOutcome.RUNNING

    @property
    def latency_ticks(self) -> int:
        """Control ticks from the detection's own tick to the start of this response: queue
        wait included."""
        return self.started_tick - self.detection.tick

    @property
    def latency_s(self) -> float:
        return self.started_at - self.detection.sim_time

    @property
    def queue_wait_ticks(self) -> int:
        """Of `latency_ticks`, the ticks spent in the queue (since it last entered it)."""
        return 0 if self.queued_tick is None else self.started_tick - self.queued_tick

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "cause": self.detection.cause.value,
            "solution": self.row.solution.to_dict(),
            "severity": self.row.severity.to_dict(),
            "tree": self.tree,
            "detected_at": self.detection.sim_time,
            "started_at": self.started_at,
            "finished_at": self.finished_at,
            "latency_ticks": self.latency_ticks,
            "latency_s": round(self.latency_s, 6),
            "queue_wait_ticks": self.queue_wait_ticks,
            "arrived_while": self.arrived_while,
            "trigger": self.trigger,
            "outcome": self.outcome.value,
            "instructions": self.instructions,
            "traversed_cells": [list(c) for c in self.traversed_cells],
            "details": self.details,
            "intervention_id": self.intervention_id,
        }


@dataclass
class Intervention:
    """A request for a person's help."""

    id: int
    cause: str
    message: str
    raised_at: float
    response_id: int | None = None
    acked_at: float | None = None
    acked_by: str | None = None
    resumed_at: float | None = None
    severity: Severity | None = None
    """The FMEA severity of the cause it is about (orders the pending list)."""

    @property
    def acknowledged(self) -> bool:
        return self.acked_at is not None

    @property
    def settled(self) -> bool:
        """Acknowledged and the run resumed after it: nothing in its record changes any more."""
        return self.resumed_at is not None

    @property
    def urgency(self) -> tuple[int, int, float, int]:
        """Sort key of the pending list, most urgent first."""
        return urgency_key(self.severity, self.raised_at, self.id)

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "cause": self.cause,
            "message": self.message,
            "raised_at": self.raised_at,
            "acked_at": self.acked_at,
            "acked_by": self.acked_by,
            "resumed_at": self.resumed_at,
            "response_id": self.response_id,
            "severity": self.severity.to_dict() if self.severity is not None else None,
        }


class _Record(Protocol):
    @property
    def id(self) -> int: ...
    @property
    def settled(self) -> bool: ...
    def to_dict(self) -> dict[str, Any]: ...


class SettledDicts:
    """`to_dict` of a list of records, made once for each record that has settled.

    The run re-reads its report every time a record changes; a long run holds thousands of
    records, almost all settled, and serialising them all again each time made a run's per-tick
    cost grow with its age. Callers must not mutate the dicts: they are shared between reports.
    """

    def __init__(self) -> None:
        self._prefix: list[dict[str, Any]] = []
        """The dicts of the leading records, all settled (records settle mostly in order)."""
        self._done: dict[int, dict[str, Any]] = {}

    def of(self, records: Sequence[_Record]) -> list[dict[str, Any]]:
        rest = []
        for record in records[len(self._prefix) :]:
            done = self._done.get(record.id)
            if done is None:
                done = record.to_dict()
                if record.settled:
                    self._done[record.id] = done
            if not rest and record.id in self._done:
                self._prefix.append(self._done.pop(record.id))  # it and all before it settled
            else:
                rest.append(done)
        return self._prefix + rest


def urgency_key(
    severity: Severity | None, raised_at: float, ident: int
) -> tuple[int, int, float, int]:
    """Pending interventions, most urgent first: the FMEA level (error, warning, info), a
    permanent cause before a transient one of the same level, then the oldest. An intervention
    without a severity comes last."""
    if severity is None:
        return (1, 1, raised_at, ident)
    return (
        -severity.level.rank,
        0 if severity.kind is SeverityKind.PERMANENT else 1,
        raised_at,
        ident,
    )


class InterventionError(ValueError):
    """An acknowledgement that does not match a pending intervention."""
