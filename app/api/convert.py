"""Conversions from the runtime's typed records to the API's schemas (pure functions)."""

from __future__ import annotations

import math
from typing import Any

from app.api import schemas as s
from app.maps import Doorway, GridMap
from app.runtime import RunSnapshot
from app.runtime.state import InterventionState, RecoveryState

STOPPED_DETAIL = "stopped by command"


def cell(value: Any) -> tuple[int, int] | None:
    return None if value is None else (int(value[0]), int(value[1]))


def map_info(grid: GridMap, doorways: list[Doorway], *, source: str) -> s.MapInfo:
    return s.MapInfo(
        name=grid.name,
        source=source,
        rows=grid.rows,
        cols=grid.cols,
        reachable_cells=grid.reachable_count,
        unreachable_cells=grid.unreachable_count,
        cell_size=round(grid.cell_size, 6),
        dock=grid.dock,
        doorway_cells=sorted({c for d in doorways for c in d.cells}),
        doorways=[s.DoorwayInfo(cells=list(d.cells), passage=d.passage) for d in doorways],  # type: ignore[arg-type]
        grid=grid.to_text(),
    )


def intervention(item: InterventionState) -> s.InterventionInfo:
    return s.InterventionInfo(
        id=item.id,
        cause=item.cause,
        message=item.message,
        since=item.raised_at,
        since_wall=item.raised_wall,
        acknowledged=item.acknowledged,
        acknowledged_at=item.acked_at,
        severity=(
            s.FmeaSeverity(kind=item.severity.kind.value, level=item.severity.level.value)
            if item.severity is not None
            else None
        ),
    )


def recovery(item: RecoveryState) -> s.RecoveryInfo:
    return s.RecoveryInfo(
        id=item.id,
        cause=item.cause,
        solution=item.solution,
        started_at=item.started_at,
        ended_at=item.finished_at,
        outcome=None if item.outcome == "running" else item.outcome,
    )


def detail(snap: RunSnapshot, stopped: bool) -> str | None:
    if stopped:
        return STOPPED_DETAIL
    if snap.pending_interventions:
        return "awaiting_intervention"
    return snap.detail or None


def plain(value: Any) -> Any:
    """JSON-safe copy of event data (enums to their values, non-finite floats to None)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, str | int | float | bool) or value is None:
        return value
    return str(getattr(value, "value", value))
