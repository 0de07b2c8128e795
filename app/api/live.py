"""The live run as the service holds it, and its views in the API's schemas."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from app.api import convert
from app.api import schemas as s
from app.config import Speed
from app.runtime import Run, RunSnapshot, RunState
from app.runtime.process import RunProcess
from app.scenario import Scenario
from app.store import RunStore

LiveRun = Run | RunProcess
"""A run the server steps: on a thread of its own process, or in a process of its own."""


@dataclass
class RunRecord:
    """The current run: what was asked for, the run, and how the service is driving it."""

    id: str
    request: s.RunRequest
    scenario: Scenario
    run: LiveRun
    speed: Speed
    started_at: float
    ended_at: float | None = None
    stopped: bool = False


def api_state(record: RunRecord) -> s.ApiRunState:
    state = record.run.snapshot.state
    if record.stopped and state is RunState.ERROR:
        return s.STOPPED
    return state


def snapshot_of(record: RunRecord) -> s.RunSnapshot:
    snap: RunSnapshot = record.run.snapshot
    x, y, yaw = snap.pose
    grid = record.run.grid
    return s.RunSnapshot(
        id=record.id,
        map=record.scenario.map,
        map_name=grid.name,
        state=api_state(record),
        detail=convert.detail(snap, record.stopped),
        sim_time=snap.sim_time,
        wall_time=snap.wall_time,
        coverage=snap.coverage,
        cleaned_cells=snap.cleaned_cells,
        reachable_cells=snap.reachable_cells,
        blocked_cells=list(snap.blocked),
        cleanable_coverage=snap.cleanable_coverage,
        pose=s.Pose(x=x, y=y, yaw=yaw, cell=grid.world_to_cell(x, y), tilt=snap.tilt),
        speed=record.speed,
        real_time_factor=snap.real_time_factor,
        active_tree=snap.active_tree or "",
        anomalies=[
            s.AnomalyInfo(
                id=a.id,
                type=a.type,
                cells=list(a.cells),
                added_at=a.added_at,
                auto_placed=a.auto_placed,
            )  # fmt: skip
            for a in snap.anomalies
        ],
        pending_interventions=[convert.intervention(i) for i in snap.pending_interventions],
        recoveries=[convert.recovery(r) for r in snap.recoveries],
        recoveries_total=snap.recoveries_total,
        cleaned=sorted(snap.cleaned),
        route_ahead=list(snap.route_ahead),
    )


def summary_of(record: RunRecord) -> s.RunSummary:
    """The live record's summary (the current run)."""
    snap = record.run.snapshot
    ended = record.ended_at
    if ended is None and record.run.finished:
        ended = snap.wall_time
    return s.RunSummary(
        id=record.id,
        map=record.scenario.map,
        map_name=record.run.grid.name,
        seed=record.scenario.seed,
        pipeline=record.scenario.pipeline,
        replan=record.scenario.replan,
        planner=record.scenario.planner or "default",
        speed=record.speed,
        state=api_state(record),
        detail=convert.detail(snap, record.stopped),
        started_at=record.started_at,
        ended_at=ended,
        sim_time=snap.sim_time,
        coverage=snap.coverage,
        recoveries=snap.recoveries_total,
        interventions=snap.interventions_total,
    )


def stored_summary(row: dict[str, Any]) -> s.RunSummary:
    """A history row as the run list shows it."""
    return s.RunSummary.model_validate({k: row[k] for k in s.RunSummary.model_fields})


def save_event(store: RunStore, record: RunRecord, message: dict[str, Any]) -> None:
    """Hand one event message of the current run to the history, and the run's state when it
    changes or the run ends (on the run owner's thread)."""
    kind, data = message["type"], message["data"]
    urgent = kind in ("state_changed", "run_finished")
    store.add_event(record.id, kind, message["sim_time"], message["wall_time"], data, urgent=urgent)
    if not urgent:
        return
    state = str(data.get("state"))
    stopped = record.stopped and state == RunState.ERROR
    if kind == "state_changed":
        detail = data.get("detail") or None
        store.update_run(
            record.id,
            state=s.STOPPED if stopped else state,
            detail=convert.STOPPED_DETAIL if stopped else detail,
        )
    else:
        # On the owner thread the live result is safe to read, and the snapshot is a
        # tick behind; the end is saved now, not when the next run replaces this one.
        result = record.run.result()
        store.unwatch(record.id)  # its snapshot would be older than the result
        store.update_run(
            record.id,
            state=s.STOPPED if stopped else state,
            detail=convert.STOPPED_DETAIL if stopped else (result.detail or None),
            ended_at=message["wall_time"],
            sim_time=result.sim_time_s,
            coverage=result.coverage,
            recoveries=len(result.recoveries),
            interventions=len(result.interventions),
            result=convert.plain(result.to_dict()),
        )
