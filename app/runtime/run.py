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
actually passed (`app.pipeline.behaviour.executor.cell_centre_reached`), never the plan.

With the scenario's `pipeline` on, the recovery pipeline of issue [4] runs every control tick,
before the executor ticks: read an `Observation` (the robot's readings and the next planned
cells), run the detector bank (injected detections first), let the `RecoveryController` act on
what it found (FMEA row -> responder -> recovery tree in the executor's error state, or a manual
intervention), then tick the executor. A detection therefore starts its response on its own tick
(latency 0). The oracle detectors are told where the injected thresholds and cables are (a
cable's cells are refreshed from its live vertices whenever it moves); responders only ever see
a detection's cells. See docs/recovery.md.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np

from app.maps import Cell, GridMap, doorway_of, find_doorways, load_map
from app.pipeline.behaviour.executor import CONTROL_HZ, Executor, ExecutorMode
from app.pipeline.behaviour.recovery_trees import MOVE_CABLE, all_trees, known_tree_names
from app.pipeline.behaviour.trees import TREES
from app.pipeline.control.follower import FollowerConfig
from app.pipeline.control.footprint import cell_centre_reached
from app.pipeline.detection.bank import DetectorBank, build_detectors
from app.pipeline.detection.base import Cause, Observation
from app.pipeline.detection.oracle import InjectedAnomaly, cells_along
from app.pipeline.events import AnomalyChanged, Event, EventBus, RunFinished, StateChanged
from app.pipeline.planning.route_planners import path_finder, plan_route_with, planners_avoiding
from app.pipeline.recovery.controller import RecoveryController, ResponderState
from app.pipeline.recovery.fmea import FmeaTable, load_fmea
from app.pipeline.recovery.records import Intervention, InterventionError
from app.pipeline.recovery.responders import default_responders
from app.pipeline.recovery.responders.cable import CableResponder, SweepPushParams
from app.runtime.referee import AnomalyCells, FailureReason, Observer, Verdict
from app.scenario import AnomalyEntry, Scenario, ScenarioError, check_against_map
from app.sim.anomalies import AnomalySpec, Cable, DoorThreshold, Flip
from app.sim.simulator import TIMESTEP, Simulator

STEPS_PER_TICK = round(1.0 / CONTROL_HZ / TIMESTEP)
"""25 physics steps of 2 ms per 50 ms control tick."""

FMEA_PATH = Path(__file__).resolve().parents[2] / "fmea.json"
"""The FMEA table a run loads when it is not handed one."""

RECOVERY_PROGRESS_M = 0.10
"""While a recovery tree runs, moving this far counts as progress for the observer (the cable
sweep strokes back and forth along one row without reaching new cell centres)."""

SWEEP_PUSH = SweepPushParams(
    push_m=0.20, step_m=0.30, push_speed=0.12, travel_speed=0.18, back_off_m=0.20
)
"""The cable sweep as tuned in MuJoCo (docs/recovery.md): deeper strokes and wider stations than
the responder's defaults cut the passes, and so the sim time, by about four; travel stays
below the brush's 0.2 m/s jam speed."""

CABLE_MOVED_M = 0.01
"""A cable whose vertices moved this far since the oracle was last told is re-reported."""


class InterventionNotFound(InterventionError, LookupError):
    """`ack` named an intervention the run never raised (the API answers 404)."""


class InterventionAlreadyAcknowledged(InterventionError):
    """`ack` named an intervention that was acknowledged before (the API answers 409)."""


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
    pending_interventions: tuple[dict[str, Any], ...] = ()
    """Interventions raised and not yet acknowledged (`Intervention.to_dict()`)."""
    interventions: tuple[dict[str, Any], ...] = ()
    """Every intervention of the run so far."""
    recoveries: tuple[dict[str, Any], ...] = ()
    """Every response of the run so far (`ResponseRecord.to_dict()`)."""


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
        fmea: FmeaTable | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        """`fmea` replaces the table loaded from FMEA_PATH (the API's edited table)."""
        self.scenario = scenario
        self.grid = grid if grid is not None else load_map(scenario.map)
        check_against_map(scenario, self.grid)
        self.bus = bus or EventBus()
        self._wall_clock = wall_clock
        self.follower = follower or FollowerConfig()
        self.sim = Simulator(self.grid, seed=scenario.seed)
        self.detector_bank: DetectorBank | None = None
        self.recovery: RecoveryController | None = None
        if scenario.pipeline:
            self.detector_bank = build_detectors()
            plan_route, path_to = planners_avoiding(
                self.grid, self._keep_clear_cells, scenario.planner
            )
            trees = all_trees()
        else:
            plan_route = plan_route_with(self.grid, scenario.planner)
            path_to = path_finder(self.grid)
            trees = dict(TREES)
        self.executor = Executor(
            self.sim,
            self.grid,
            plan_route,
            path_to,
            trees=trees,
            follower=self.follower,
            bus=self.bus,
            wall_clock=wall_clock,
        )
        if scenario.pipeline:
            self.executor.skip_cleaned_on_resume = True
            self.executor.keep_clear = self._keep_clear_cells
            table = fmea
            if table is None:
                table = load_fmea(FMEA_PATH, known_trees=known_tree_names())
            responders = default_responders()
            responders[MOVE_CABLE] = CableResponder(SWEEP_PUSH)
            self.recovery = RecoveryController(
                table,
                responders,
                self.executor,
                self.grid,
                replan=scenario.replan,
                auto_ack_s=scenario.auto_ack_s,
                publish=self._publish_pipeline_event,
                on_acknowledged=self._on_acknowledged,
                detectors=self.detector_bank,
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
        """The pipeline's responses (`ResponseRecord.to_dict()`), replaced as a whole when they
        change, so readers on other threads always see a consistent list."""
        self.interventions: list[dict[str, Any]] = []
        """Interventions raised (`Intervention.to_dict()`), replaced as a whole."""
        self.detections: list[dict[str, Any]] = []
        """Detections with how they were handled, replaced as a whole."""
        self._records_dirty = False
        self._cable_vertices: dict[int, np.ndarray] = {}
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
        if self.recovery is not None:
            self._handlers["inject_detection"] = self.inject_detection
            self._handlers["ack"] = self.acknowledge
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
                result = self._handlers[name](*args)
            except Exception as exc:  # the caller sees it through the future
                future.set_exception(exc)
                continue
            # Whoever waits on the future reads the snapshot next: it must show the command's
            # effect (an anomaly added, a pause) rather than the state of the tick before.
            self._publish_snapshot()
            future.set_result(result)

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
        if self.recovery is not None:
            self._pipeline_tick()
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
        recovering = self.executor.mode is ExecutorMode.ERROR_TREE
        verdict = self.observer.update(
            self.sim,
            goal_active=self.executor.goal_active,
            watch_tilt=watch_tilt,
            moved_counts_m=RECOVERY_PROGRESS_M if recovering else None,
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

    # -- the recovery pipeline (scenario "pipeline": true) ----------------------------------

    def _pipeline_tick(self) -> None:
        """Observe, detect, respond (before the executor ticks, so latency is 0 ticks)."""
        ctl, bank = self.recovery, self.detector_bank
        assert ctl is not None and bank is not None
        self._refresh_moved_cables()
        obs = Observation.read(
            self.sim, self.grid, tick=self.ticks, planned_cells=self.executor.planned_cells()
        )
        before = ctl.current_response
        ctl.tick(obs, bank.run(obs))
        started = ctl.current_response
        if (
            started is not None
            and started is not before
            and started.tree == MOVE_CABLE
            and ctl.state is ResponderState.RECOVERING
        ):
            # What a real robot does first on a cable: reverse the brush roll so a cable caught
            # in it comes free. The sim's release is that; it is called unconditionally, the
            # pipeline never asks whether the brush was jammed.
            self.sim.release_entanglement()
        if self._records_dirty:
            self._refresh_records()

    def _publish_pipeline_event(self, event: Event) -> None:
        self._records_dirty = True
        self.bus.publish(event)

    def _refresh_records(self) -> None:
        ctl = self.recovery
        if ctl is None:
            return
        report = ctl.report()
        # New lists, assigned in one go: other threads read these attributes.
        self.recoveries = report["recoveries"]
        self.interventions = report["interventions"]
        self.detections = report["detections"]
        self._records_dirty = False

    def _keep_clear_cells(self) -> frozenset[Cell]:
        return self.recovery.keep_clear_cells() if self.recovery is not None else frozenset()

    def _injected_anomalies(self) -> list[InjectedAnomaly]:
        """What the oracle detectors are told ("detection": "oracle" only): each threshold's
        doorway cells, each cable's cells from its live vertices."""
        if self.scenario.detection != "oracle":
            return []
        out = []
        for active in self.sim.anomalies():
            spec = active.spec
            if isinstance(spec, DoorThreshold):
                door = doorway_of(self.grid, tuple(spec.cell), self._doorways)
                cells = door.cells if door is not None else (tuple(spec.cell),)
                out.append(InjectedAnomaly(f"doorway:{active.id}", Cause.DOORWAY_BOUNDARY, cells))
            elif isinstance(spec, Cable):
                if active.vertices is not None:
                    self._cable_vertices[active.id] = active.vertices
                    cable_cells = cells_along(self.grid, active.vertices)
                else:
                    cable_cells = frozenset(spec.cells)
                out.append(InjectedAnomaly(f"cable:{active.id}", Cause.CABLE, cable_cells))
        return out

    def _tell_oracles(self) -> None:
        bank = self.detector_bank
        if bank is None:
            return
        anomalies = self._injected_anomalies()
        for cause in (Cause.DOORWAY_BOUNDARY, Cause.CABLE):
            oracle = bank.oracle(cause)
            if oracle is not None:
                oracle.set_anomalies(anomalies)

    def _refresh_moved_cables(self) -> None:
        if not self._cable_vertices or self.scenario.detection != "oracle":
            return
        for active in self.sim.anomalies():
            old = self._cable_vertices.get(active.id)
            if old is None or active.vertices is None or old.shape != active.vertices.shape:
                continue
            if float(np.max(np.abs(active.vertices[:, :2] - old[:, :2]))) >= CABLE_MOVED_M:
                self._tell_oracles()
                return

    def inject_detection(self, cause: str, cells: Any = None) -> dict[str, Any]:
        """Command: the fake-detection publisher. The detection enters the detector bank's
        output on the next pipeline tick, exactly where a detector's would.

        Raises ValueError for an unknown cause.
        """
        bank = self.detector_bank
        if bank is None:
            raise KeyError("this run has no recovery pipeline (scenario pipeline is off)")
        parsed = [(int(r), int(c)) for r, c in (cells or ())]
        bank.inject(cause, parsed, evidence={"injected": True})
        return {"cause": str(cause), "cells": [list(c) for c in parsed]}

    def acknowledge(self, intervention_id: int | str | None = None) -> dict[str, Any]:
        """Command: a person acknowledges intervention `intervention_id` (None: the pending one).

        Returns the intervention's record. Raises InterventionNotFound for an id the run never
        raised and InterventionAlreadyAcknowledged for one acknowledged before (both are
        InterventionError, a ValueError).
        """
        ctl = self.recovery
        if ctl is None:
            raise InterventionNotFound("this run has no recovery pipeline: nothing to acknowledge")
        if intervention_id is not None:
            try:
                wanted = int(intervention_id)
            except (TypeError, ValueError):
                raise InterventionNotFound(f"no intervention {intervention_id!r}") from None
            known = {i.id: i for i in ctl.interventions}
            if wanted not in known:
                raise InterventionNotFound(f"no intervention {wanted} in this run")
            if known[wanted].acknowledged:
                raise InterventionAlreadyAcknowledged(
                    f"intervention {wanted} is already acknowledged"
                )
            intervention_id = wanted
        intervention = ctl.acknowledge(intervention_id)
        self._refresh_records()
        return intervention.to_dict()

    def _on_acknowledged(self, intervention: Intervention) -> None:
        """Make the person's help real: they set the robot down upright where it stands (this
        ends a flip and pulls a cable out of the brush); for a cable they also take the cable
        away, so the run does not meet it again."""
        self.sim.right_robot()
        self.observer.reset_progress()
        for item in self._scheduled:
            if item.entry.type == "flip" and item.sim_id is not None and item.sim_id >= 0:
                item.sim_id = -1  # right_robot ended the flip
        ctl = self.recovery
        record = None
        if ctl is not None:
            record = next((r for r in ctl.responses if r.id == intervention.response_id), None)
        if record is not None and record.detection.cause is Cause.CABLE:
            anomaly_id = record.detection.anomaly_id or ""
            kind, _, sim_id = anomaly_id.partition(":")
            if kind == "cable" and sim_id.isdigit():
                self.remove_anomaly(int(sim_id))
        self._refresh_anomalies()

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
                # Summaries list what has a sim id, so refresh once the id is recorded.
                self._refresh_anomalies()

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
        self._tell_oracles()
        self._publish_event(
            AnomalyChanged, anomaly=entry.type, action="added", cells=tuple(entry.cells)
        )
        return sim_id

    def add_anomaly(self, entry: AnomalyEntry) -> int:
        """Command: put an anomaly in the world now; returns its sim id."""
        item = _Scheduled(len(self._scheduled), entry)
        item.sim_id = self._add_to_sim(entry)
        self._scheduled.append(item)
        self._refresh_anomalies()
        return item.sim_id

    def remove_anomaly(self, sim_id: int) -> None:
        """Command: take an anomaly out of the world."""
        self.sim.remove_anomaly(sim_id)
        self._cable_vertices.pop(sim_id, None)
        self._tell_oracles()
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
        elif self.executor.in_error_state and self.recovery is not None:
            # A recovery is a detail of the state the run was in (cleaning or returning).
            self._set_state(self.state, self.recovery.detail)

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
        self._refresh_records()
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
            pending_interventions=tuple(i for i in self.interventions if i["acked_at"] is None),
            interventions=tuple(self.interventions),
            recoveries=tuple(self.recoveries),
        )

    def _publish_snapshot(self) -> None:
        # One reference assignment: readers on other threads see an old or a new snapshot.
        self.snapshot = self._make_snapshot()


def run_scenario(scenario: Scenario, **kwargs: Any) -> RunResult:
    """Build a run for `scenario` and run it headless to the end."""
    return Run(scenario, **kwargs).run_to_end()
