"""Run: one simulator and one pipeline, stepped by one owner thread.

A `Run` joins the MuJoCo `Simulator`, the pipeline wired by `build_pipeline` and the referee.
Exactly one thread steps it (see `app.runtime.owner`): the caller's (`run_to_end()`, flat out)
or the run's own (`start(speed)`). Other threads `submit()` commands and read the immutable
`snapshot` and the events on `bus`.

One control tick (20 Hz sim time): run the queued commands, add the anomalies that are due,
then, with the scenario's pipeline on, read an `Observation` (the robot's readings and the next
planned cells), run the detector bank (injected detections first) and let the recovery
controller act on what it found (FMEA row -> responder -> recovery tree in the executor's
error state, or a manual intervention); tick the executor (tree, then controller: reads RobotIO,
sets the velocity); step the physics 25 x 2 ms; let the referee judge from ground truth; measure
coverage from the sim's ground-truth pose; publish a snapshot. Detection therefore runs before
the physics step of its tick and a response starts on the tick of its detection. Coverage and
`cleaned` are what the robot's centre actually passed (`cell_centre_reached`), never the plan.

A physics state that is no longer finite raises (FloatingPointError) rather than stepping on.
On the run's own thread, an exception from a tick ends the run in state error with detail
"internal error: ..." and failure reason `internal_error`, logs the traceback, and leaves the
last good snapshot in place (the live state may hold NaN); the process and the next run go on.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import Any

import numpy as np

from app.anomalies import ANOMALY_KINDS, AnomalyEntry, KindContext, Placement
from app.config import Settings
from app.maps import Cell, GridMap, find_doorways, load_map, without_cells
from app.pipeline.behaviour.executor import CONTROL_HZ, ExecutorMode
from app.pipeline.behaviour.recovery_trees import MOVE_CABLE
from app.pipeline.control.follower import FollowerConfig
from app.pipeline.control.footprint import cell_centre_reached
from app.pipeline.detection.base import Cause, Observation
from app.pipeline.events import Event, EventBus, FmeaChangedEvent, RunFinished, StateChanged
from app.pipeline.recovery.controller import ResponderState
from app.pipeline.recovery.fmea import FmeaTable, RowChange
from app.pipeline.recovery.records import Intervention, InterventionError
from app.runtime.build import build_pipeline, load_run_fmea
from app.runtime.owner import CommandHandler, CommandQueue, OwnerThread, RateMeter, RunEnded
from app.runtime.referee import FailureReason, Referee, Verdict
from app.runtime.schedule import AnomalySchedule, LiveAnomalies
from app.runtime.snapshots import SnapshotBuilder
from app.runtime.state import RunResult, RunSnapshot, RunState
from app.runtime.truth import GroundTruth
from app.scenario import Scenario, check_against_map
from app.sim.simulator import TIMESTEP, Simulator

log = logging.getLogger(__name__)

STEPS_PER_TICK = round(1.0 / CONTROL_HZ / TIMESTEP)
"""25 physics steps of 2 ms per 50 ms control tick."""

RECOVERY_PROGRESS_M = 0.10
"""While a recovery tree runs, moving this far counts as progress for the referee (the cable
sweep strokes back and forth along one row without reaching new cell centres)."""


class InterventionNotFound(InterventionError, LookupError):
    """`ack` named an intervention the run never raised (the API answers 404)."""


class InterventionAlreadyAcknowledged(InterventionError):
    """`ack` named an intervention that was acknowledged before (the API answers 409)."""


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
        settings: Settings | None = None,
        wall_clock: Callable[[], float] = time.time,
        max_anomalies: int | None = None,
    ) -> None:
        """`fmea` is the table the run uses; without it, the one at `settings.fmea_path`
        (`VACUUM_FMEA_PATH`) is loaded when the pipeline is on. `max_anomalies` bounds the
        anomalies commands may have in the world at once (None: no bound)."""
        self.scenario = scenario
        self.sensing = scenario.pipeline
        """The pipeline reads the floor array, motor loads and wheel drop: the sensor detectors
        decide from them, and in both modes a cable sweep checks its outcome with the array."""
        self.grid = grid if grid is not None else load_map(scenario.map)
        check_against_map(scenario, self.grid)
        self.bus = bus or EventBus()
        self._wall_clock = wall_clock
        self.follower = follower or FollowerConfig()
        self.sim = Simulator(
            self.grid,
            seed=scenario.seed,
            pose_noise_m=scenario.pose_noise_m,
            heading_noise_rad=scenario.heading_noise_rad,
            floor_ranging=self.sensing,
        )
        if scenario.pipeline and fmea is None:
            fmea = load_run_fmea((settings or Settings()).fmea_path)
        self.fmea = fmea
        pipeline = build_pipeline(
            scenario,
            self.grid,
            self.sim,
            fmea=fmea,  # type: ignore[arg-type]
            bus=self.bus,
            follower=self.follower,
            wall_clock=wall_clock,
            publish=self._publish_pipeline_event,
            on_acknowledged=self._on_acknowledged,
        )
        self.executor = pipeline.executor
        self.detector_bank = pipeline.detectors
        self.recovery = pipeline.recovery
        self.kinds = KindContext(self.grid, tuple(find_doorways(self.grid)))
        self.schedule = AnomalySchedule(scenario.anomalies)
        self.truth = GroundTruth(
            self.sim,
            self.kinds,
            self.schedule,
            oracles=self.detector_bank if scenario.detection == "oracle" else None,
        )
        self.anomalies = LiveAnomalies(
            self.sim,
            self.kinds,
            self.schedule,
            self.truth,
            publish=self._publish_event,
            max_live=max_anomalies,
        )
        max_sim = scenario.max_sim_s or default_max_sim_s(self.grid, self.follower.desired_speed)
        self.referee = Referee(self.grid, max_sim_s=max_sim, anomaly_cells=self.truth.referee_cells)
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
        self._blocked_seen: frozenset[Cell] = frozenset()
        self._not_cleanable: set[Cell] = set()
        """Interventions raised (`Intervention.to_dict()`), replaced as a whole."""
        self.detections: list[dict[str, Any]] = []
        """Detections with how they were handled, replaced as a whole."""
        self._records_dirty = False
        self.ticks = 0
        self._commands = CommandQueue()
        handlers: dict[str, CommandHandler] = {
            "pause": self.pause,
            "resume": self.resume,
            "stop": self.stop_run,
            "add_anomaly": self.add_anomaly,
            "place_on_route": self.place_on_route,
            "remove_anomaly": self.remove_anomaly,
            "set_speed": self._set_speed,
        }
        if self.recovery is not None:
            handlers["inject_detection"] = self.inject_detection
            handlers["ack"] = self.acknowledge
            handlers["set_fmea"] = self.set_fmea
        for name, handler in handlers.items():
            self._commands.register(name, handler)
        self._owner = OwnerThread(
            self.tick,
            sim_time=lambda: self.sim.sim_time,
            done=lambda: self.finished,
            paused=lambda: self.state is RunState.PAUSED,
            on_exit=self._owner_exited,
            on_error=self._owner_failed,
            wake=self._commands.arrived,
        )
        self._rate = RateMeter()
        self._wall_start: float | None = None
        self._wall_elapsed = 0.0
        self._finished_event = threading.Event()
        self._snapshots = SnapshotBuilder(self, wall_clock)
        self._snapshot_each_tick = True
        self.snapshot_period_s = 0.0
        """Least wall time between the snapshots ticks build (0: every tick). Commands, a
        change of state and the end always build one."""
        self.on_snapshot: Callable[[RunSnapshot], None] | None = None
        """Called on the owner thread with each snapshot built (a run in its own process sends
        them to the server)."""
        self._snapshot_wall = 0.0
        self.snapshot: RunSnapshot = self._snapshots.build()

    # -- properties ------------------------------------------------------------------------

    @property
    def finished(self) -> bool:
        return self.state in (RunState.DOCKED, RunState.ERROR)

    @property
    def stepping(self) -> bool:
        """Whether the run's own thread is stepping it now."""
        return self._owner.alive

    @property
    def coverage(self) -> float:
        reachable = self.grid.reachable_count
        return len(self.cleaned) / reachable if reachable else 1.0

    @property
    def real_time_factor(self) -> float:
        return self._rate.rate

    # -- commands (any thread) ---------------------------------------------------------------

    def submit(self, name: str, *args: Any) -> Future[Any]:
        """Queue a command; the owner thread runs it at the start of its next tick.

        The future holds the handler's result or its exception; by the time it resolves the
        snapshot shows the command's effect.
        """
        return self._commands.submit(name, *args)

    def _drain_commands(self) -> None:
        self._commands.drain(after_each=self._publish_snapshot)

    def _owner_exited(self) -> None:
        self._drain_commands()  # empty after a failure: that closed the queue already
        if not self.finished:
            self._publish_snapshot()  # stopped between ticks: the last one may be throttled
        self._commands.close(lambda: RunEnded(f"the run has ended ({self.state.value})"))

    def _owner_failed(self, exc: Exception) -> None:
        """A tick raised on the owner thread: end the run in error, keep the process going."""
        log.error(
            "run on %s failed at sim time %.2f s; it ends in error",
            self.grid.name,
            self.sim.sim_time,
            exc_info=exc,
        )
        # Commands waiting for this run would wait out their timeout: fail them now.
        self._commands.close(lambda: RunEnded("the run stopped on an internal error"))
        message = " ".join(str(exc).split())[:160]
        detail = f"internal error: {type(exc).__name__}" + (f": {message}" if message else "")
        previous = self.state
        self.state, self.detail = RunState.ERROR, detail
        self.failure_reason = FailureReason.INTERNAL_ERROR
        # What is left of the run may be what failed: each step is tried on its own.
        for step in (self.executor.stop, self.sim.stop, self._refresh_records):
            try:
                step()
            except Exception:
                log.debug("cleaning up the failed run: %s failed too", step, exc_info=True)
        try:
            self._publish_event(
                StateChanged, state=RunState.ERROR.value, previous=previous.value, detail=detail
            )
            self._publish_event(
                RunFinished,
                success=False,
                state=RunState.ERROR.value,
                failure_reason=FailureReason.INTERNAL_ERROR.value,
                coverage=self.coverage,
            )
        except Exception:
            log.exception("announcing the failed run failed")
        self._set_snapshot(
            dataclasses.replace(
                self.snapshot,
                state=RunState.ERROR,
                detail=detail,
                failure_reason=FailureReason.INTERNAL_ERROR,
            )
        )
        self._finished_event.set()

    # -- owner-thread operations -------------------------------------------------------------

    def start(self, speed: float | None = None) -> None:
        """Step on the run's own thread, paced to `speed` x real time (None = flat out)."""
        self._owner.start(speed)

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the run to finish; returns whether it did."""
        return self._finished_event.wait(timeout)

    def shutdown(self) -> None:
        """Stop the owner thread (the run stays where it is)."""
        self._owner.stop()

    def _set_speed(self, speed: float | None) -> float | None:
        self._owner.speed = speed
        return speed

    def run_to_end(
        self,
        progress: Callable[[Run], None] | None = None,
        progress_every_s: float = 60.0,
        each_tick: Callable[[Run], None] | None = None,
    ) -> RunResult:
        """Headless: step on the caller's thread, flat out, until docked or failed.

        `progress` is called every `progress_every_s` of sim time with the snapshot current;
        `each_tick` after every tick, without one (it reads the run itself)."""
        next_report = progress_every_s
        # No other thread reads this run: build the snapshot only where the caller can look.
        self._snapshot_each_tick = False
        try:
            while not self.finished:
                self.tick()
                if each_tick is not None:
                    each_tick(self)
                if progress is not None and self.sim.sim_time >= next_report:
                    self._publish_snapshot()
                    progress(self)
                    next_report += progress_every_s
        finally:
            self._snapshot_each_tick = True
            self._publish_snapshot()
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
        self.anomalies.add_due()
        if self.state is RunState.PAUSED:
            self.sim.stop()
            self._wall_elapsed += time.perf_counter() - t_wall
            self._tick_snapshot()
            return
        if self.recovery is not None:
            self._pipeline_tick()
        self.executor.tick()
        self.sim.step(STEPS_PER_TICK)
        data = self.sim.data
        if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
            raise FloatingPointError(
                f"the physics state is not finite after sim time {self.sim.sim_time:.2f} s"
            )
        self.ticks += 1
        self._rate.update(self.sim.sim_time)
        true = self.sim.true_pose()
        cell = cell_centre_reached(self.grid, true.x, true.y)
        if cell is not None and self.grid.is_reachable(cell):
            self.cleaned.add(cell)
        recovering = self.executor.mode is ExecutorMode.ERROR_TREE
        verdict = self.referee.update(
            self.sim,
            goal_active=self.executor.goal_active,
            watch_tilt=not self.executor.in_error_state,
            moved_counts_m=RECOVERY_PROGRESS_M if recovering else None,
        )
        if verdict is not None:
            self._fail(verdict)
        else:
            self._update_state()
        self._wall_elapsed += time.perf_counter() - t_wall
        if self._snapshot_each_tick:
            self._tick_snapshot()

    def _begin(self) -> None:
        self.executor.start()
        self._set_state(RunState.CLEANING)

    # -- the recovery pipeline (scenario "pipeline": true) ----------------------------------

    def _pipeline_tick(self) -> None:
        """Observe, detect, respond (before the executor ticks, so latency is 0 ticks)."""
        ctl, bank = self.recovery, self.detector_bank
        assert ctl is not None and bank is not None
        obs = Observation.read(
            self.sim,
            self.grid,
            tick=self.ticks,
            planned_cells=self.executor.planned_cells(),
            sensing=self.sensing,
            goal_active=self.executor.coverage_goal_active,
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

    def inject_detection(self, cause: str, cells: Any = None) -> dict[str, Any]:
        """Command: the fake-detection publisher. The detection enters the detector bank's
        output on the next pipeline tick, exactly where a detector's would. `cause` is a
        built-in cause or one of the run's FMEA table (a custom cause: only this injector
        raises those); ValueError for any other."""
        bank = self.detector_bank
        if bank is None:
            raise KeyError("this run has no recovery pipeline (scenario pipeline is off)")
        parsed = [(int(r), int(c)) for r, c in (cells or ())]
        row = self.fmea.lookup(cause) if self.fmea is not None else None
        bank.inject(row.cause if row is not None else cause, parsed, evidence={"injected": True})
        return {"cause": str(cause), "cells": [list(c) for c in parsed]}

    def set_fmea(self, table: FmeaTable, changed: Sequence[RowChange] = ()) -> int:
        """Command: answer detections with `table` from the next tick on (a live edit). A
        response already running keeps the row it started with; queued detections are looked
        up in the new table when taken up. Publishes one fmea_changed event per change in
        `changed`; returns how many."""
        ctl = self.recovery
        if ctl is None:
            raise KeyError("this run has no recovery pipeline (scenario pipeline is off)")
        # Commands run between ticks on the owner thread: the controller never sees a table
        # change in the middle of a lookup.
        self.fmea = table
        ctl.fmea = table
        for change in changed:
            self._publish_event(
                FmeaChangedEvent,
                cause=change.cause,
                change=change.change,
                fields=change.fields,
                old_solution=change.old_solution,
                new_solution=change.new_solution,
            )
        return len(changed)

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
        ends a flip and pulls a cable out of the brush); an anomaly the person is asked about
        and can carry away (a cable) goes with them, so the run does not meet it again."""
        self.sim.right_robot()
        self.referee.reset_progress()
        self.anomalies.end_righted()  # right_robot ended them
        ctl = self.recovery
        record = None
        if ctl is not None:
            record = next((r for r in ctl.responses if r.id == intervention.response_id), None)
        if record is None:
            return
        kind_name, _, sim_id = (record.detection.anomaly_id or "").partition(":")
        kind = ANOMALY_KINDS.get(kind_name)
        if kind is not None:
            if kind.removed_by_person and record.detection.cause is Cause(kind.cause):
                if sim_id.isdigit():
                    self.remove_anomaly(int(sim_id))
            return
        # A sensed detection names no anomaly: the person takes what they find where they
        # were sent (the detection's cells and the robot's).
        where = {tuple(c) for c in record.detection.cells} | {self._cell()}
        for found in self.truth.within_reach(record.detection.cause, where):
            self.remove_anomaly(found)

    # -- anomalies (commands; the work is LiveAnomalies') ------------------------------------

    def add_anomaly(self, entry: AnomalyEntry, auto_placed: bool = False, reason: str = "") -> int:
        """Command: put an anomaly in the world now; returns its sim id. Raises ValueError (the
        world unchanged) when the simulator refuses it."""
        return self.anomalies.add(entry, auto_placed, reason)

    def place_on_route(self, kind_name: str) -> tuple[int, Placement]:
        """Command: choose where on the remaining route the robot will meet an anomaly of the
        kind, and add it, in one owner-thread step (so the route it was chosen on is the route
        the robot is following). Returns (sim id, the kind's Placement)."""
        return self.anomalies.place_on_route(kind_name, self._snapshots.route_ahead(limit=None))

    def remove_anomaly(self, sim_id: int) -> None:
        """Command: take an anomaly out of the world."""
        self.anomalies.remove(sim_id)

    # -- state -----------------------------------------------------------------------------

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

    def _cell(self) -> Cell:
        p = self.sim.true_pose()
        return self.grid.world_to_cell(p.x, p.y)

    def _update_state(self) -> None:
        mode = self.executor.mode
        if mode is ExecutorMode.FINISHED:
            if self._cell() == self.grid.dock:
                missed = self.missed_cells()
                if missed:
                    # Docked, but a run that leaves reachable floor dirty is not a success.
                    self.failure_reason = FailureReason.CELLS_MISSED
                    detail = f"route done, {len(missed)} reachable cell(s) never cleaned"
                    self._set_state(RunState.DOCKED, detail)
                else:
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
        self._finished_event.set()

    def missed_cells(self) -> list[Cell]:
        """Reachable cells the robot's centre never cleaned (ground truth), sorted, less the
        ones the pipeline reported not cleanable (`not_cleanable_cells`)."""
        return sorted(set(self.grid.reachable_cells()) - self.cleaned - self.not_cleanable_cells())

    def blocked_cells(self) -> list[Cell]:
        """Cells the pipeline sensed as blocked (its recoveries marked them in its map)."""
        return sorted(self.recovery.blocked_cells()) if self.recovery is not None else []

    def not_cleanable_cells(self) -> set[Cell]:
        """The blocked cells and the reachable cells they cut off from the dock: the floor the
        pipeline reports it could not clean, and why (it sensed something there)."""
        blocked = frozenset(self.blocked_cells())
        if blocked != self._blocked_seen:
            left = without_cells(self.grid, blocked).reachable
            self._blocked_seen = blocked
            self._not_cleanable = set(self.grid.reachable_cells()) - {
                (int(r), int(c)) for r, c in np.argwhere(left)
            }
        return set(self._not_cleanable)

    @property
    def cleanable_coverage(self) -> float:
        """Cleaned share of the reachable cells the pipeline did not report not cleanable."""
        not_cleanable = self.not_cleanable_cells()
        cleanable = self.grid.reachable_count - len(not_cleanable)
        return len(self.cleaned - not_cleanable) / cleanable if cleanable > 0 else 1.0

    def result(self) -> RunResult:
        not_cleanable = self.not_cleanable_cells()
        missed = self.missed_cells() if self.state is RunState.DOCKED else []
        return RunResult(
            success=self.state is RunState.DOCKED and not missed,
            missed_cells=missed,
            state=self.state,
            failure_reason=self.failure_reason,
            sim_time_s=self.sim.sim_time,
            wall_time_s=self._wall_elapsed,
            coverage=self.coverage,
            cleaned_cells=len(self.cleaned),
            reachable_cells=self.grid.reachable_count,
            blocked_cells=self.blocked_cells(),
            not_cleanable_cells=sorted(not_cleanable),
            cleanable_coverage=self.cleanable_coverage,
            recoveries=list(self.recoveries),
            interventions=list(self.interventions),
            detections=list(self.detections),
            detail=self.detail,
        )

    def _publish_event(self, event_type: type, **fields: Any) -> None:
        self.bus.publish(
            event_type(sim_time=self.sim.sim_time, wall_time=self._wall_clock(), **fields)
        )

    def _tick_snapshot(self) -> None:
        period = self.snapshot_period_s
        if (
            period <= 0
            or self.state is not self.snapshot.state
            or time.perf_counter() - self._snapshot_wall >= period
        ):
            self._publish_snapshot()

    def _publish_snapshot(self) -> None:
        self._set_snapshot(self._snapshots.build())

    def _set_snapshot(self, snapshot: RunSnapshot) -> None:
        # One reference assignment: readers on other threads see an old or a new snapshot.
        self.snapshot = snapshot
        self._snapshot_wall = time.perf_counter()
        if self.on_snapshot is not None:
            self.on_snapshot(snapshot)


def run_scenario(scenario: Scenario, **kwargs: Any) -> RunResult:
    """Build a run for `scenario` and run it headless to the end."""
    return Run(scenario, **kwargs).run_to_end()
