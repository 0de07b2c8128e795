"""What readers see of a run: its state, the typed snapshot after each tick, and its result.

`RunSnapshot` is the only read path for the API, the websocket and the 3D view: everything they
show (pose and orientation, cleaned cells, the route ahead, anomaly geometry, the behaviour
tree's shape and statuses, interventions and recoveries) is copied into it by the owner thread,
so no reader ever touches the simulator or the pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from app.anomalies import Drawing
from app.maps import Cell
from app.pipeline.recovery.fmea import Severity
from app.pipeline.recovery.records import urgency_key
from app.runtime.referee import FailureReason


class RunState(StrEnum):
    """Run states, as robot vacuums report them (Home Assistant's vacuum states)."""

    IDLE = "idle"
    """Created, not started."""
    CLEANING = "cleaning"
    """Working through the coverage route (a recovery is a detail of cleaning)."""
    PAUSED = "paused"
    """Paused by a command; the route is kept."""
    RETURNING = "returning"
    """Every cell cleaned (by the pipeline's estimate), driving back to the dock."""
    DOCKED = "docked"
    """Back at the dock with the route done: the run succeeded."""
    ERROR = "error"
    """The run failed; `failure_reason` says why."""


@dataclass(frozen=True)
class AnomalyState:
    """An anomaly in the world: where it was placed and how it looks now."""

    id: int
    type: str
    cells: tuple[Cell, ...]
    """The cells it covers as placed (a threshold: its whole doorway)."""
    added_at: float
    """Sim time it entered the world."""
    auto_placed: bool = False
    reason: str = ""
    drawing: Drawing = field(default_factory=Drawing)


@dataclass(frozen=True)
class TreeNodeState:
    """One node of the active behaviour tree (nodes are listed root first, depth first)."""

    id: str
    name: str
    type: str
    status: str
    """INVALID, RUNNING, SUCCESS or FAILURE."""
    parent: str | None
    depth: int


@dataclass(frozen=True)
class InterventionState:
    """A request for a person's help."""

    id: int
    cause: str
    message: str
    raised_at: float
    """Sim time."""
    raised_wall: float
    """Wall (Unix) time the run first published it."""
    acked_at: float | None = None
    response_id: int | None = None
    severity: Severity | None = None
    """The FMEA severity of its cause."""

    @property
    def acknowledged(self) -> bool:
        return self.acked_at is not None


@dataclass(frozen=True)
class RecoveryState:
    """One response of the pipeline to a detection."""

    id: int
    cause: str
    solution: str
    """The recovery tree's name, or "manual"."""
    started_at: float
    finished_at: float | None
    outcome: str
    """"running" while it runs, then the controller's outcome."""


@dataclass(frozen=True)
class RunSnapshot:
    """What readers see of a run after a control tick (immutable; swapped by reference)."""

    sim_time: float
    wall_time: float
    state: RunState
    detail: str
    pose: tuple[float, float, float]
    """Ground-truth world x, y (metres) and yaw (radians)."""
    command: tuple[float, float]
    tilt: float
    coverage: float
    cleaned_cells: int
    reachable_cells: int
    active_tree: str | None
    nodes: tuple[TreeNodeState, ...]
    carrot: tuple[float, float] | None
    failure_reason: FailureReason
    executor_mode: str
    body_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    """The chassis orientation (shows a flipped robot)."""
    body_z: float = 0.0
    cleaned: frozenset[Cell] = frozenset()
    route_ahead: tuple[Cell, ...] = ()
    """The robot's cell, then the targets of the coming instructions."""
    anomalies: tuple[AnomalyState, ...] = ()
    interventions: tuple[InterventionState, ...] = ()
    """Every request still open and the latest `snapshots.RECENT_RECORDS` acknowledged ones, as
    raised."""
    recoveries: tuple[RecoveryState, ...] = ()
    """The latest `snapshots.RECENT_RECORDS` recoveries, oldest first (the result has all)."""
    interventions_total: int = 0
    recoveries_total: int = 0
    real_time_factor: float = 0.0
    """Sim seconds per wall second over the last half second of stepping."""
    blocked: tuple[Cell, ...] = ()
    """Cells the pipeline sensed as blocked (its recoveries marked them in its map)."""
    cleanable_coverage: float = 1.0
    """Cleaned share of the cells left cleanable (`coverage` less the blocked and cut off)."""

    @property
    def pending_interventions(self) -> tuple[InterventionState, ...]:
        """Every request not acknowledged yet, most urgent first (the FMEA level, permanent
        before transient, then the oldest): the dashboard's banner shows the first."""
        pending = (i for i in self.interventions if not i.acknowledged)
        return tuple(sorted(pending, key=lambda i: urgency_key(i.severity, i.raised_at, i.id)))


@dataclass
class RunResult:
    """The outcome of a run, as `python -m app run --json` prints it."""

    success: bool
    state: RunState
    failure_reason: FailureReason
    sim_time_s: float
    wall_time_s: float
    coverage: float
    cleaned_cells: int
    reachable_cells: int
    recoveries: list[dict[str, Any]] = field(default_factory=list)
    interventions: list[dict[str, Any]] = field(default_factory=list)
    detections: list[dict[str, Any]] = field(default_factory=list)
    detail: str = ""
    missed_cells: list[tuple[int, int]] = field(default_factory=list)
    """Docked with these cleanable cells never cleaned: not a success (`cells_missed`)."""
    blocked_cells: list[tuple[int, int]] = field(default_factory=list)
    """Cells the pipeline sensed as blocked (something there the robot could not pass)."""
    not_cleanable_cells: list[tuple[int, int]] = field(default_factory=list)
    """The blocked cells and the reachable cells they cut off: reported, not missed."""
    cleanable_coverage: float = 1.0
    """Cleaned share of the reachable cells that stayed cleanable (`coverage` is over every
    reachable cell of the map; the two differ only when cells were reported blocked)."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "success": self.success,
            "state": self.state.value,
            "failure_reason": self.failure_reason.value,
            "sim_time_s": round(self.sim_time_s, 3),
            "wall_time_s": round(self.wall_time_s, 3),
            "coverage": round(self.coverage, 6),
            "cleaned_cells": self.cleaned_cells,
            "reachable_cells": self.reachable_cells,
            "recoveries": list(self.recoveries),
            "interventions": list(self.interventions),
            "detections": list(self.detections),
            "missed_cells": [list(c) for c in self.missed_cells],
            "blocked_cells": [list(c) for c in self.blocked_cells],
            "not_cleanable_cells": [list(c) for c in self.not_cleanable_cells],
            "cleanable_coverage": round(self.cleanable_coverage, 6),
        }
