"""Typed events and the in-process event bus.

Everything that happens in a run and is worth telling someone (state changes, trees starting and
finishing, the executor's error state, anomalies, detections, FMEA matches, recoveries and
interventions, the end of the run) is one immutable event carrying the sim time and the wall
time it happened at. Every event type is defined here, whichever room publishes it. The run's
owner thread publishes; websocket handlers, the log and the run store subscribe. Subscribers are
called on the publishing thread, so they must be quick (put the event on their own queue); a
subscriber that raises is dropped from the bus rather than breaking the run.
"""

from __future__ import annotations

import dataclasses
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

from app.maps import Cell


@dataclass(frozen=True, kw_only=True)
class Event:
    """Base of all events. `kind` names the event type in JSON."""

    kind: ClassVar[str] = "event"
    sim_time: float
    wall_time: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: the fields plus `kind` (tuples become lists)."""
        out: dict[str, Any] = {"kind": self.kind}
        for f in dataclasses.fields(self):
            out[f.name] = _jsonable(getattr(self, f.name))
        return out


def _jsonable(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    return value


@dataclass(frozen=True, kw_only=True)
class StateChanged(Event):
    """The run's state changed (idle, cleaning, paused, returning, docked, error)."""

    kind: ClassVar[str] = "state_changed"
    state: str
    previous: str
    detail: str = ""


@dataclass(frozen=True, kw_only=True)
class TreeStarted(Event):
    """The executor started ticking a tree."""

    kind: ClassVar[str] = "tree_started"
    tree: str
    instructions: int


@dataclass(frozen=True, kw_only=True)
class TreeFinished(Event):
    """A tree the executor was ticking finished (SUCCESS or FAILURE; INVALID if stopped)."""

    kind: ClassVar[str] = "tree_finished"
    tree: str
    status: str


@dataclass(frozen=True, kw_only=True)
class ErrorStateEntered(Event):
    """The executor paused its coverage instructions."""

    kind: ClassVar[str] = "error_state_entered"
    reason: str
    remaining_instructions: int


@dataclass(frozen=True, kw_only=True)
class ErrorStateEnded(Event):
    """The executor resumed coverage, with a new plan (`replan`) or the remaining instructions."""

    kind: ClassVar[str] = "error_state_ended"
    replan: bool
    instructions: int


@dataclass(frozen=True, kw_only=True)
class PlanMade(Event):
    """plan_route produced a coverage route."""

    kind: ClassVar[str] = "plan_made"
    start: Cell
    moves: int
    cleaned_before: int
    source: str = "planner"
    """"planner" (a fresh plan) or "repaired" (the old route cut short after a recovery)."""


@dataclass(frozen=True, kw_only=True)
class AnomalyChanged(Event):
    """An anomaly was added to or removed from the world (ground truth, for the record)."""

    kind: ClassVar[str] = "anomaly_changed"
    anomaly: str
    action: str
    cells: tuple[Cell, ...] = ()


@dataclass(frozen=True, kw_only=True)
class RunFinished(Event):
    """The run ended; `failure_reason` is "none" on success."""

    kind: ClassVar[str] = "run_finished"
    success: bool
    state: str
    failure_reason: str
    coverage: float


@dataclass(frozen=True, kw_only=True)
class DetectionEvent(Event):
    """A detector (or an injection) reported something; `handling` says what was done with it:
    "responding", "queued", "merged", "keep_clear" or "no_fmea_row". `fmea_row` is the row the
    table answered it with when it came in (`{"cause", "solution"}`), None without one; a
    queued detection is looked up again when it is taken up (its fmea_match event says)."""

    kind: ClassVar[str] = "detection"
    cause: str
    source: str
    cells: tuple[Cell, ...]
    robot_cell: Cell | None
    anomaly_id: str | None
    tick: int
    handling: str
    fmea_row: dict[str, Any] | None = None


@dataclass(frozen=True, kw_only=True)
class FmeaMatchEvent(Event):
    """The FMEA row that answers a detection."""

    kind: ClassVar[str] = "fmea_match"
    cause: str
    solution_kind: str
    solution: str
    severity_kind: str
    severity_level: str


@dataclass(frozen=True, kw_only=True)
class FmeaChangedEvent(Event):
    """A row of the live run's FMEA table was added, changed or removed (an edit through the
    API); it answers detections from the next tick on. `fields` are the row fields that
    changed; the solutions (`{"kind", "tree"}` or `{"kind", "message"}`) are None where there
    is no row."""

    kind: ClassVar[str] = "fmea_changed"
    cause: str
    change: str
    fields: tuple[str, ...]
    old_solution: dict[str, str] | None
    new_solution: dict[str, str] | None


@dataclass(frozen=True, kw_only=True)
class RecoveryStartedEvent(Event):
    """A recovery tree was handed to the executor."""

    kind: ClassVar[str] = "recovery_started"
    response_id: int
    cause: str
    tree: str
    instructions: int
    latency_ticks: int


@dataclass(frozen=True, kw_only=True)
class RecoveryFinishedEvent(Event):
    """A response ended (see ResponseOutcome)."""

    kind: ClassVar[str] = "recovery_finished"
    response_id: int
    cause: str
    tree: str
    outcome: str
    duration_s: float


@dataclass(frozen=True, kw_only=True)
class InterventionRaisedEvent(Event):
    """A person is asked to help."""

    kind: ClassVar[str] = "intervention_raised"
    intervention_id: int
    cause: str
    message: str


@dataclass(frozen=True, kw_only=True)
class InterventionAckedEvent(Event):
    """The intervention was acknowledged (`by` "person" or "auto")."""

    kind: ClassVar[str] = "intervention_acked"
    intervention_id: int
    by: str
    waited_s: float


Subscriber = Callable[[Event], None]


class EventBus:
    """Publish/subscribe in one process, with a bounded history for late readers."""

    def __init__(self, history: int = 1000) -> None:
        self._subscribers: list[Subscriber] = []
        self._history: deque[Event] = deque(maxlen=history)
        self._lock = threading.Lock()

    def subscribe(self, callback: Subscriber) -> Callable[[], None]:
        """Call `callback(event)` for every event published from now on; returns unsubscribe."""
        with self._lock:
            self._subscribers.append(callback)

        def unsubscribe() -> None:
            with self._lock:
                if callback in self._subscribers:
                    self._subscribers.remove(callback)

        return unsubscribe

    def publish(self, event: Event) -> None:
        with self._lock:
            self._history.append(event)
            subscribers = list(self._subscribers)
        for callback in subscribers:
            try:
                callback(event)
            except Exception:  # one bad reader must not stop the run
                with self._lock:
                    if callback in self._subscribers:
                        self._subscribers.remove(callback)

    def history(self, kind: str | None = None) -> list[Event]:
        """Events still held, oldest first (optionally only one `kind`)."""
        with self._lock:
            events = list(self._history)
        return [e for e in events if kind is None or e.kind == kind]
