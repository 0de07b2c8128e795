"""Run: one simulator and one pipeline, stepped by one owner thread.

A `Run` joins the MuJoCo `Simulator` and the pipeline (`Executor`, `Observer`). Exactly one
thread steps it (MuJoCo kills the process if MjData is touched mid-step): either the caller's
(headless: `run_to_end()`, flat out) or the run's own thread (`start(speed)`, paced to speed x
real time). Other threads never touch the sim; they `submit()` a command and wait on the
returned future, and read the immutable `snapshot` and the events on `bus`.

One control tick (20 Hz sim time): drain commands, add the anomalies that are due, tick the
pipeline (tree, then controller: reads RobotIO, sets the velocity), step the physics 25 x 2 ms,
run the tick hooks (the detectors of [4]) and the observer, measure coverage from the sim's
ground-truth pose, publish a snapshot. Coverage and `cleaned_cells` are what the robot's centre
actually passed (`app.pipeline.executor.cell_centre_reached`), never the plan.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from app.maps import Cell, GridMap, doorway_of, find_doorways, load_map
from app.pipeline.events import AnomalyChanged, EventBus, RunFinished, StateChanged
from app.pipeline.executor import (
    CONTROL_HZ,
    Executor,
    ExecutorMode,
    cell_centre_reached,
    path_finder,
    plan_route_with,
)
from app.pipeline.motion import FollowerConfig
from app.pipeline.observer import AnomalyCells, FailureReason, Observer, Verdict
from app.scenario import AnomalyEntry, Scenario, ScenarioError, check_against_map
from app.sim.anomalies import AnomalySpec, Cable, DoorThreshold, Flip
from app.sim.simulator import TIMESTEP, Simulator

STEPS_PER_TICK = round(1.0 / CONTROL_HZ / TIMESTEP)
"""25 physics steps of 2 ms per 50 ms control tick."""


class RunState(StrEnum):
    """Run states, as robot vacuums report them (Home Assistant's vacuum states)."""

    IDLE = "idle"
    """Created, not started."""
    CLEANING = "cleaning"
    """Working through the coverage route (recoveries of [4] are a detail of cleaning)."""
    PAUSED = "paused"
    """Paused by a command; the route is kept."""
    RETURNING = "returning"
    """Every cell cleaned (by the pipeline's estimate), driving back to the dock."""
    DOCKED = "docked"
    """Back at the dock with the route done: the run succeeded."""
    ERROR = "error"
    """The run failed; `failure_reason` says why."""


@dataclass(frozen=True)
class RunSnapshot:
    """What readers (API, viewer, websocket) see of a run after a control tick."""

    sim_time: float
    wall_time: float
    state: RunState
    detail: str
    pose: tuple[float, float, float]
    command: tuple[float, float]
    tilt: float
    coverage: float
    cleaned_cells: int
    reachable_cells: int
    active_tree: str | None
    nodes: tuple[tuple[str, str], ...]
    carrot: tuple[float, float] | None
    anomalies: tuple[dict[str, Any], ...]
    failure_reason: FailureReason
    executor_mode: str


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
        }


@dataclass
class _Scheduled:
    index: int
    entry: AnomalyEntry
    sim_id: int | None = None


TickHook = Callable[["Run"], None]
CommandHandler = Callable[..., Any]


def default_max_sim_s(grid: GridMap, max_speed: float) -> float:
    """A generous time budget: 2 min plus 4x the kinematic bound over the reachable cells."""
    return 120.0 + 4.0 * grid.reachable_count * grid.cell_size / max_speed


class Run:
    """One robot vacuum run: a scenario in a simulator, driven by the pipeline."""

    def __init__(
        self,
        scenario: Scenario,
        *,
        grid: GridMap | None = None,
        bus: EventBus | None = None,
        follower: FollowerConfig | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.scenario = scenario
        self.grid = grid if grid is not None else load_map(scenario.map)
        check_against_map(scenario, self.grid)
        self.bus = bus or EventBus()
        self._wall_clock = wall_clock
        self.follower = follower or FollowerConfig()
        self.sim = Simulator(self.grid, seed=scenario.seed)
        self.executor = Executor(
            self.sim,
            self.grid,
            plan_route_with(self.grid, scenario.planner),
            path_finder(self.grid),
            follower=self.follower,
            bus=self.bus,
            wall_clock=wall_clock,
        )
        max_sim = scenario.max_sim_s or default_max_sim_s(self.grid, self.follower.desired_speed)
        self.observer = Observer(self.grid, max_sim_s=max_sim, anomaly_cells=self._anomaly_cells)
        self._doorways = find_doorways(self.grid)
        self.state = RunState.IDLE
        self.detail = ""
        self.failure_reason = FailureReason.NONE
        self.verdict: Verdict | None = None
        self.cleaned: set[Cell] = set()
        """Cells whose centre region the robot's centre passed (ground truth)."""
        self.recoveries: list[dict[str, Any]] = []
        self.interventions: list[dict[str, Any]] = []
        self.detections: list[dict[str, Any]] = []
        self.tick_hooks: list[TickHook] = []
        """Called after each physics chunk, before the observer ([4]'s detectors/responder)."""
        self.ticks = 0
        self._scheduled = [_Scheduled(i, e) for i, e in enumerate(scenario.anomalies)]
        self._commands: queue.Queue[tuple[str, tuple[Any, ...], Future[Any]]] = queue.Queue()
        self._handlers: dict[str, CommandHandler] = {
            "pause": self.pause,
            "resume": self.resume,
            "stop": self.stop_run,
            "add_anomaly": self.add_anomaly,
            "remove_anomaly": self.remove_anomaly,
            "set_speed": self._set_speed,
        }
        self._speed: float | None = None
        self._thread: threading.Thread | None = None
        self._stop_thread = threading.Event()
        self._wall_start: float | None = None
        self._wall_elapsed = 0.0
        self._finished = threading.Event()
        self._anomaly_summaries: tuple[dict[str, Any], ...] = ()
        self.snapshot: RunSnapshot = self._make_snapshot()

    # -- properties ------------------------------------------------------------------------

    @property
    def finished(self) -> bool:
        return self.state in (RunState.DOCKED, RunState.ERROR)

    @property
    def coverage(self) -> float:
        reachable = self.grid.reachable_count
        return len(self.cleaned) / reachable if reachable else 1.0

    def register_command(self, name: str, handler: CommandHandler) -> None:
        """Add a command the owner thread runs between ticks (e.g. [4]'s "ack")."""
        self._handlers[name] = handler

    # -- commands (any thread) ---------------------------------------------------------------

    def submit(self, name: str, *args: Any) -> Future[Any]:
        """Queue a command; the owner thread runs it at the start of its next tick.

        The future holds the handler's result or its exception.
        """
        future: Future[Any] = Future()
        if name not in self._handlers:
            future.set_exception(KeyError(f"unknown command {name!r}"))
            return future
        self._commands.put((name, args, future))
        return future

    def _drain_commands(self) -> None:
        while True:
            try:
                name, args, future = self._commands.get_nowait()
            except queue.Empty:
                return
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(self._handlers[name](*args))
            except Exception as exc:  # the caller sees it through the future
                future.set_exception(exc)

    # -- owner-thread operations -------------------------------------------------------------

    def start(self, speed: float | None = None) -> None:
        """Step on the run's own thread, paced to `speed` x real time (None = flat out)."""
        if self._thread is not None:
            return
        self._speed = speed
        self._stop_thread.clear()
        self._thread = threading.Thread(target=self._thread_main, name="run-owner", daemon=True)
        self._thread.start()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the run to finish; returns whether it did."""
        return self._finished.wait(timeout)

    def shutdown(self) -> None:
        """Stop the owner thread (the run stays where it is)."""
        self._stop_thread.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def _thread_main(self) -> None:
        wall0 = time.perf_counter()
        sim0 = self.sim.sim_time
        while not self._stop_thread.is_set() and not self.finished:
            self.tick()
            speed = self._speed
            if speed is not None and speed > 0:
                ahead = (self.sim.sim_time - sim0) / speed - (time.perf_counter() - wall0)
                if ahead > 0:
                    time.sleep(min(ahead, 0.1))
            if self.state is RunState.PAUSED:
                time.sleep(0.01)
                wall0, sim0 = time.perf_counter(), self.sim.sim_time
        self._drain_commands()

    def _set_speed(self, speed: float | None) -> float | None:
        self._speed = speed
        return speed

    def run_to_end(
        self,
        progress: Callable[[Run], None] | None = None,
        progress_every_s: float = 60.0,
    ) -> RunResult:
        """Headless: step on the caller's thread, flat out, until docked or failed."""
        next_report = progress_every_s
        while not self.finished:
            self.tick()
            if progress is not None and self.sim.sim_time >= next_report:
                progress(self)
                next_report += progress_every_s
        return self.result()

    def tick(self) -> None:
        """One control tick (see the module docstring). Owner thread only."""
        if self.finished:
            return
        if self._wall_start is None:
            self._wall_start = time.perf_counter()
        t_wall = time.perf_counter()
        self._drain_commands()
        if self.state is RunState.IDLE:
            self._begin()
        self._add_due_anomalies()
        if self.state is RunState.PAUSED:
            self.sim.stop()
            self._wall_elapsed += time.perf_counter() - t_wall
            self._publish_snapshot()
            return
        self.executor.tick()
        self.sim.step(STEPS_PER_TICK)
        self.ticks += 1
        for hook in self.tick_hooks:
            hook(self)
        true = self.sim.true_pose()
        cell = cell_centre_reached(self.grid, true.x, true.y)
        if cell is not None and self.grid.is_reachable(cell):
            self.cleaned.add(cell)
        watch_tilt = not self.executor.in_error_state
        verdict = self.observer.update(
            self.sim, goal_active=self.executor.goal_active, watch_tilt=watch_tilt
        )
        if verdict is not None:
            self._fail(verdict)
        else:
            self._update_state()
        self._wall_elapsed += time.perf_counter() - t_wall
        self._publish_snapshot()

    def _begin(self) -> None:
        self.executor.start()
        self._set_state(RunState.CLEANING)

    def _add_due_anomalies(self) -> None:
        now = self.sim.sim_time
        for item in self._scheduled:
            if item.sim_id is None and (item.entry.at_s is None or now >= item.entry.at_s - 1e-9):
                try:
                    item.sim_id = self._add_to_sim(item.entry)
                except ValueError as exc:
                    if item.entry.at_s is None or now == 0.0:
                        raise ScenarioError(f"scenario: anomalies[{item.index}]: {exc}") from None
                    # A timed anomaly that cannot be placed now (the robot stands on it) waits.
                    continue

    def _add_to_sim(self, entry: AnomalyEntry) -> int:
        spec: AnomalySpec
        if entry.type == "doorway":
            kwargs = {} if entry.height_m is None else {"height_m": entry.height_m}
            spec = DoorThreshold(cell=entry.cells[0], **kwargs)
        elif entry.type == "cable":
            spec = Cable(cells=entry.cells)
        else:
            spec = Flip(direction=entry.direction)
        sim_id = self.sim.add_anomaly(spec)
        self._refresh_anomalies()
        self._publish_event(
            AnomalyChanged, anomaly=entry.type, action="added", cells=tuple(entry.cells)
        )
        return sim_id

    def add_anomaly(self, entry: AnomalyEntry) -> int:
        """Command: put an anomaly in the world now; returns its sim id."""
        item = _Scheduled(len(self._scheduled), entry)
        item.sim_id = self._add_to_sim(entry)
        self._scheduled.append(item)
        return item.sim_id

    def remove_anomaly(self, sim_id: int) -> None:
        """Command: take an anomaly out of the world."""
        self.sim.remove_anomaly(sim_id)
        for item in self._scheduled:
            if item.sim_id == sim_id:
                self._publish_event(
                    AnomalyChanged,
                    anomaly=item.entry.type,
                    action="removed",
                    cells=tuple(item.entry.cells),
                )
                item.sim_id = -1
        self._refresh_anomalies()

    def pause(self) -> RunState:
        if self.state in (RunState.CLEANING, RunState.RETURNING):
            self.executor.pause()
            self.sim.stop()
            self._set_state(RunState.PAUSED)
        return self.state

    def resume(self) -> RunState:
        if self.state is RunState.PAUSED:
            self.executor.resume()
            self._set_state(RunState.CLEANING)
        return self.state

    def stop_run(self) -> RunState:
        """Command: end the run now as failed (a person stopped it)."""
        if not self.finished:
            self._fail(
                Verdict(FailureReason.STUCK, self.sim.sim_time, self._cell(), "stopped by command")
            )
        return self.state

    # -- state -----------------------------------------------------------------------------

    def _cell(self) -> Cell:
        p = self.sim.true_pose()
        return self.grid.world_to_cell(p.x, p.y)

    def _update_state(self) -> None:
        mode = self.executor.mode
        if mode is ExecutorMode.FINISHED:
            if self._cell() == self.grid.dock:
                self._set_state(RunState.DOCKED, "route done")
                self._finish()
            else:
                self._fail(
                    Verdict(FailureReason.STUCK, self.sim.sim_time, self._cell(), "not at dock")
                )
        elif mode is ExecutorMode.FAILED:
            self._fail(
                Verdict(
                    FailureReason.STUCK, self.sim.sim_time, self._cell(), "coverage tree failed"
                )
            )
        elif mode is ExecutorMode.COVERAGE:
            self._set_state(RunState.RETURNING if self.executor.returning else RunState.CLEANING)

    def _set_state(self, state: RunState, detail: str = "") -> None:
        if state is self.state and detail == self.detail:
            return
        previous = self.state
        self.state, self.detail = state, detail
        if state is not previous:
            self._publish_event(
                StateChanged, state=state.value, previous=previous.value, detail=detail
            )

    def _fail(self, verdict: Verdict) -> None:
        self.verdict = verdict
        self.failure_reason = verdict.reason
        self.executor.stop()
        self.sim.stop()
        self._set_state(RunState.ERROR, verdict.detail)
        self._finish()

    def _finish(self) -> None:
        if self.state is RunState.DOCKED:
            self.executor.stop()
            self.sim.stop()
        result = self.result()
        self._publish_event(
            RunFinished,
            success=result.success,
            state=result.state.value,
            failure_reason=result.failure_reason.value,
            coverage=result.coverage,
        )
        self._finished.set()

    def result(self) -> RunResult:
        return RunResult(
            success=self.state is RunState.DOCKED,
            state=self.state,
            failure_reason=self.failure_reason,
            sim_time_s=self.sim.sim_time,
            wall_time_s=self._wall_elapsed,
            coverage=self.coverage,
            cleaned_cells=len(self.cleaned),
            reachable_cells=self.grid.reachable_count,
            recoveries=list(self.recoveries),
            interventions=list(self.interventions),
            detections=list(self.detections),
            detail=self.detail,
        )

    # -- ground truth for labels and snapshots -----------------------------------------------

    def _anomaly_cells(self) -> list[AnomalyCells]:
        """Ground truth for the observer's failure label only (where anomalies are now)."""
        out = []
        for active in self.sim.anomalies():
            spec = active.spec
            if isinstance(spec, DoorThreshold):
                door = doorway_of(self.grid, tuple(spec.cell), self._doorways)
                cells = door.cells if door is not None else (tuple(spec.cell),)
                out.append(AnomalyCells("doorway", tuple(cells)))
            elif isinstance(spec, Cable):
                cells = set(spec.cells)
                if active.vertices is not None:
                    for x, y, _ in active.vertices:
                        cells.add(self.grid.world_to_cell(float(x), float(y)))
                out.append(AnomalyCells("cable", tuple(sorted(cells))))
        return out

    def _refresh_anomalies(self) -> None:
        summaries = []
        for item in self._scheduled:
            if item.sim_id is not None and item.sim_id >= 0:
                summaries.append(
                    {
                        "id": item.sim_id,
                        "type": item.entry.type,
                        "cells": [list(c) for c in item.entry.cells],
                    }
                )
        self._anomaly_summaries = tuple(summaries)

    def _publish_event(self, event_type: type, **fields: Any) -> None:
        self.bus.publish(
            event_type(sim_time=self.sim.sim_time, wall_time=self._wall_clock(), **fields)
        )

    def _make_snapshot(self) -> RunSnapshot:
        pose = self.sim.true_pose()
        executor = self.executor
        return RunSnapshot(
            sim_time=self.sim.sim_time,
            wall_time=self._wall_clock(),
            state=self.state,
            detail=self.detail,
            pose=(pose.x, pose.y, pose.yaw),
            command=executor.motion.command,
            tilt=self.sim.tilt(),
            coverage=self.coverage,
            cleaned_cells=len(self.cleaned),
            reachable_cells=self.grid.reachable_count,
            active_tree=executor.active_tree_name,
            nodes=tuple(executor.node_statuses()),
            carrot=executor.motion.carrot(),
            anomalies=self._anomaly_summaries,
            failure_reason=self.failure_reason,
            executor_mode=executor.mode.value,
        )

    def _publish_snapshot(self) -> None:
        # One reference assignment: readers on other threads see an old or a new snapshot.
        self.snapshot = self._make_snapshot()


def run_scenario(scenario: Scenario, **kwargs: Any) -> RunResult:
    """Build a run for `scenario` and run it headless to the end."""
    return Run(scenario, **kwargs).run_to_end()
