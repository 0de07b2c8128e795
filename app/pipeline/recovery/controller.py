"""The responder node's central controller: detection -> FMEA row -> recovery -> coverage again.

Section 4.5.3 of the dissertation, in-process and ticked once per control tick by the run loop
(after the detectors, before the executor). On a detection that the FMEA table answers it puts
the executor into error state, asks the standalone responder of that solution for instructions,
hands the executor the tree name and the instructions, polls the tree, and on success ends the
error state (replanning when enabled). A MANUAL solution, a cause whose solution has no
responder yet, a plan that cannot be made and a recovery that fails all raise a manual
intervention; the robot is held still until it is acknowledged (by a person, or `auto_ack_s`
sim seconds later in headless runs) and the robot is upright, then coverage resumes.

The executor is reached only through the small `RecoveryExecutor` protocol below, which
`app.pipeline.behaviour.executor.Executor` satisfies; unit tests use a fake.

States (`ResponderState`): idle -> recovering -> idle, or -> awaiting_intervention -> idle. A
detection arriving while the controller is busy is never dropped: one of the anomaly being
recovered from, or of one already waiting, is `merged`; any other is `queued` and answered once
the controller is idle and it is due (its cells touch the robot's cell or the next planned
cells; at once when it has none). A cause with a MANUAL solution (a flip during a recovery)
pre-empts: the recovery is aborted and its detection queued again, to be planned afresh from
the robot's new state. Among detections due together a cable lying in a waiting doorway goes
first, then the FMEA severity, then the oldest. A response starts on the tick its detection is
taken up; `latency_ticks` counts from the detection's own tick, queue wait included. What it
keeps of each response and intervention is in `app.pipeline.recovery.records`; the requests for
a person, from raising to resuming, are kept by its `InterventionDesk`
(`app.pipeline.recovery.interventions`); the events it publishes are in `app.pipeline.events`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Mapping, Sequence
from enum import StrEnum
from typing import Any, Protocol

from py_trees.common import Status

from app.maps import Cell, GridMap, find_doorways
from app.pipeline.behaviour.instructions import Instruction
from app.pipeline.control.follower import DriveStall
from app.pipeline.detection.bank import DetectorBank
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.events import (
    DetectionEvent,
    Event,
    FmeaMatchEvent,
    RecoveryFinishedEvent,
    RecoveryStartedEvent,
)
from app.pipeline.recovery.arbitration import (
    DetectionQueue,
    cable_in_doorway,
    priority,
    same_anomaly,
)
from app.pipeline.recovery.fmea import FmeaRow, FmeaTable, SolutionKind
from app.pipeline.recovery.interventions import InterventionDesk
from app.pipeline.recovery.memory import DetectionMemory
from app.pipeline.recovery.outcome import SweepChecker, review_sweep
from app.pipeline.recovery.records import (
    Intervention,
    ResponseOutcome,
    ResponseRecord,
    SettledDicts,
)
from app.pipeline.recovery.responders import Responder, ResponseContext, ResponseError
from app.pipeline.recovery.responders.manual import TREE as AWAIT_TREE


class RecoveryExecutor(Protocol):
    """What the controller needs of the executor (`Executor` implements it)."""

    error_tree_status: Status
    """Status of the tree last started with `run_tree`: RUNNING, then SUCCESS or FAILURE."""

    @property
    def cleaned(self) -> Collection[Cell]:
        """Cells cleaned so far (the cable push direction depends on them)."""
        ...

    @property
    def drive_stalls(self) -> Sequence[DriveStall]:
        """Every DRIVE goal that stalled short of its distance, oldest first."""
        ...

    def enter_error_state(self, reason: str) -> None: ...

    def run_tree(self, name: str, instructions: list[Instruction]) -> None: ...

    def end_error_state(self, *, replan: bool) -> None: ...


class ResponderState(StrEnum):
    """What the controller is doing; the run state's detail while not idle."""

    IDLE = "idle"
    """Watching: coverage runs, detections are acted on."""
    RECOVERING = "recovering"
    """A recovery tree runs in the executor's error state."""
    AWAITING_INTERVENTION = "awaiting_intervention"
    """The robot is held still until a person acknowledges the intervention."""


class RecoveryController:
    """The responder node: runs one response at a time through the executor's error state.

    Args:
        fmea: the validated table.
        responders: solution name -> responder (`responders.default_responders()`).
        executor: the executor (or any `RecoveryExecutor`).
        grid: the map responders plan on.
        replan: end recoveries with a new coverage plan (scenario "replan") rather than the
            remaining original instructions.
        auto_ack_s: acknowledge an intervention this many sim seconds after it was raised
            (headless runs stand in for the person); None waits for `acknowledge`.
        publish: event sink (`EventBus.publish`).
        on_acknowledged: called with the intervention when it is acknowledged; the runtime
            makes the person's help real there (`Simulator.right_robot()`).
        detectors: the detector bank, whose oracles' anomaly cells are the hazards responders
            route around.
        tilt_limit: the robot counts as upright at or below this tilt with a wheel on the floor.
        settled_by_person: causes whose anomaly the person deals with for good when they
            acknowledge an intervention about it (a cable the robot could not move is picked
            up): the oracle stops watching it, so the route does not run into it again and
            again. A doorway threshold stays: the person only helped the robot over it once.
    """

    def __init__(
        self,
        fmea: FmeaTable,
        responders: Mapping[str, Responder],
        executor: RecoveryExecutor,
        grid: GridMap,
        *,
        replan: bool = True,
        auto_ack_s: float | None = None,
        publish: Callable[[Event], None] | None = None,
        on_acknowledged: Callable[[Intervention], None] | None = None,
        detectors: DetectorBank | None = None,
        tilt_limit: float = 0.4,
        settled_by_person: Collection[Cause] = (Cause.CABLE, Cause.SEMI_STATIC_OBJECT),
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.fmea = fmea
        self.responders = dict(responders)
        self.executor = executor
        self.grid = grid
        self.replan = replan
        self.publish = publish
        self._wall_clock = wall_clock
        self.state = ResponderState.IDLE
        self.responses: list[ResponseRecord] = []
        self._response_dicts = SettledDicts()
        self._intervention_dicts = SettledDicts()
        self.detections: list[dict[str, Any]] = []
        self._current: ResponseRecord | None = None
        self._queued_tick: dict[int, int] = {}
        """id(detection) -> the tick it last entered the queue."""
        self._pre_empted: set[int] = set()
        """id(detection) of detections queued again after their response was aborted."""
        self._sim_time = 0.0
        self._queue = DetectionQueue()
        self._detection_entries: dict[int, dict[str, Any]] = {}
        self.sweep_checker = SweepChecker(grid)
        self._doorway_cells = frozenset(c for d in find_doorways(grid) for c in d.cells)
        self.memory = DetectionMemory()
        """Every anomaly detected so far, where it was sensed, and what was done about it."""
        self.desk = InterventionDesk(
            self.memory,
            self._queue,
            record_of=self._record_of,
            finish=lambda record: self._finish(ResponseOutcome.SUCCEEDED, record),
            mark=self._mark,
            emit=self._emit,
            clock=lambda: self._sim_time,
            auto_ack_s=auto_ack_s,
            on_acknowledged=on_acknowledged,
            detectors=detectors,
            tilt_limit=tilt_limit,
            settled_by_person=settled_by_person,
        )

    # -- views ----------------------------------------------------------------------------

    @property
    def detail(self) -> str:
        """The run state's detail: "" when idle, else the state's value."""
        return "" if self.state is ResponderState.IDLE else self.state.value

    @property
    def interventions(self) -> list[Intervention]:
        """Every intervention raised, oldest first."""
        return self.desk.interventions

    @property
    def pending_interventions(self) -> tuple[Intervention, ...]:
        """Every request not acknowledged yet, most urgent first (FMEA level, permanent before
        transient, then the oldest)."""
        return self.desk.pending

    @property
    def pending_intervention(self) -> Intervention | None:
        """The most urgent unacknowledged request; once all are acknowledged, the most urgent
        one the robot is still held for (until it is upright); None when nothing is open."""
        return self.desk.current

    @property
    def current_response(self) -> ResponseRecord | None:
        return self._current

    def keep_clear_cells(self) -> frozenset[Cell]:
        """Cells later routes should keep off: where the memory has the anomalies a recovery
        moved out of the way (where the recovery expected to leave them, until they are sensed
        again). While a keep-clear recovery runs, the anomaly it is moving counts too, where it
        was detected and where it is expected to end up: the executor then drives the
        recovery's own MOVE steps near it at caution speed (measured: the trip back after a
        sweep turned at cruise speed over the cable's tail and the brush jammed,
        custom_house)."""
        cells = set(self.memory.keep_clear())
        record = self._current
        if record is not None and record.keep_clear and self.state is ResponderState.RECOVERING:
            cells |= set(record.detection.cells)
            cells |= {(int(r), int(c)) for r, c in record.details.get("expected_cable_cells", ())}
        return frozenset(cells)

    def report(self) -> dict[str, list[dict[str, Any]]]:
        """The run JSON's `recoveries`, `interventions` and `detections`."""
        return {
            "recoveries": self._response_dicts.of(self.responses),
            "interventions": self._intervention_dicts.of(self.interventions),
            "detections": list(self.detections),
        }

    # -- the tick -------------------------------------------------------------------------

    def tick(self, obs: Observation, detections: Sequence[Detection] = ()) -> None:
        """One control tick: act on this tick's detections, poll the running response, then,
        when idle, take the next queued detection whose time has come."""
        self._sim_time = obs.sim_time
        arrived_while = self.state.value
        rows = {id(d): self.fmea.lookup(d.cause) for d in detections}
        chosen = self._choose(detections, rows)
        avoided = None
        if chosen is not None and self._already_moved(chosen):
            avoided, chosen = chosen, None
        for d in detections:
            if rows[id(d)] is None:
                handling = "no_fmea_row"
            elif d is chosen:
                handling = "responding"
            elif d is avoided:
                handling = "keep_clear"
            elif self._being_answered(d):
                handling = "merged"  # seen again while its own recovery or request is open
            elif self._queue.holds(d):
                handling = "merged"  # already waiting
            else:
                self._queue.add(d)
                handling = "queued"
            # Idle, but answering another detection of this same tick: it waits like one that
            # came while busy, and is counted with those.
            came = "took_another" if handling == "queued" and chosen is not None else arrived_while
            self._record_detection(d, handling, rows[id(d)], came)
            if handling == "queued":
                self._queued_tick[id(d)] = obs.tick
            self.memory.remember(d)
        if avoided is not None:
            self._avoid(avoided)
            return
        if chosen is not None:
            row = rows[id(chosen)]
            assert row is not None
            self._respond(chosen, row, obs)
            return
        if self.state is ResponderState.RECOVERING:
            self._poll_recovery(obs)
        if self.state is ResponderState.AWAITING_INTERVENTION:
            self._poll_intervention(obs)
        if self.state is ResponderState.IDLE and self._queue:
            self._serve_queue(obs)

    @property
    def queued(self) -> tuple[Detection, ...]:
        """Detections waiting for the controller, oldest first."""
        return self._queue.items

    def _serve_queue(self, obs: Observation) -> None:
        found = self._queue.next_due(obs, self.fmea.lookup)
        if found is None:
            return
        pick, row = found
        self._mark(pick, "dequeued_at", obs.sim_time)
        if self._already_moved(pick):
            self._mark(pick, "handling", "keep_clear")
            self._avoid(pick)
            return
        self._mark(pick, "handling", "responding")
        self._respond(pick, row, obs)

    def _being_answered(self, detection: Detection) -> bool:
        """Whether the running response, or an open unacknowledged request, is about the same
        anomaly."""
        if self._current is not None and same_anomaly(detection, self._current.detection):
            return True
        return self.desk.answering(detection)

    def _record_of(self, intervention: Intervention) -> ResponseRecord | None:
        return next((r for r in self.responses if r.id == intervention.response_id), None)

    def _mark(self, detection: Detection, key: str, value: Any) -> None:
        entry = self._detection_entries.get(id(detection))
        if entry is not None:
            entry[key] = value

    def _already_moved(self, detection: Detection) -> bool:
        """A pre-emptive detection of an anomaly a recovery already moved out of the way (a
        pushed cable seen again): the route goes around it instead of pushing it again. A
        reactive one (the brush has caught it) still gets its response."""
        if self.state is not ResponderState.IDLE or detection.evidence.get("rule") == "brush_load":
            return False
        entry = self.memory.match(detection)
        return entry is not None and entry.moved

    def _avoid(self, detection: Detection) -> None:
        """Keep the route off a known, already moved anomaly where it was just sensed: its
        entry now holds these cells (remembered above), so the repaired or replanned route
        keeps off the cleaned ones and crosses the rest at caution speed."""
        entry = self.memory.match(detection)
        assert entry is not None
        entry.moved = True
        self.executor.enter_error_state(detection.cause.value)
        self.executor.end_error_state(replan=self.replan)

    def _choose(
        self, detections: Sequence[Detection], rows: Mapping[int, FmeaRow | None]
    ) -> Detection | None:
        """The detection to act on now: the most severe answered one (first on ties). While
        busy, only one that pre-empts is acted on (`_pre_empts`): it aborts a running recovery,
        and a MANUAL one, while a person is already asked for something else, raises its own
        request beside the open ones (one of the same anomaly as an open request is merged
        into it)."""
        answered = [(d, row) for d in detections if (row := rows[id(d)]) is not None]
        if self.state is not ResponderState.IDLE:
            answered = [(d, row) for d, row in answered if self._pre_empts(d, row)]
            if self.state is ResponderState.AWAITING_INTERVENTION:
                answered = [(d, row) for d, row in answered if not self._being_answered(d)]
        if not answered:
            return None
        found = [d for d, _ in answered]
        return max(answered, key=lambda pair: priority(pair[0], pair[1], found)[:2])[0]

    def _pre_empts(self, detection: Detection, row: FmeaRow) -> bool:
        """Whether a detection is acted on while busy: a MANUAL-solution cause (the robot on
        its back), or, while a recovery runs, one whose FMEA level is above the recovery's (the
        robot high-centred on a ridge mid-sweep: the sweep cannot go on, its own recovery can),
        or a cable in the doorway a crossing is crossing."""
        if row.solution.kind is SolutionKind.MANUAL:
            return True
        current = self._current
        if self.state is not ResponderState.RECOVERING or current is None:
            return False
        if same_anomaly(detection, current.detection):
            return False
        if row.severity.level.rank > current.row.severity.level.rank:
            return True
        # A cable found lying in the doorway being crossed: crossing over it strands, so it is
        # moved first (as when both are known before the crossing starts).
        return current.detection.cause is Cause.DOORWAY_BOUNDARY and cable_in_doorway(
            detection, current.detection.cells
        )

    def _record_detection(
        self, d: Detection, handling: str, row: FmeaRow | None, arrived_while: str
    ) -> None:
        # The row as it was when the detection came in: the table may be edited live later.
        matched = {"cause": row.cause.value, "solution": row.solution.to_dict()} if row else None
        entry = d.to_dict()
        entry["handling"] = handling
        entry["fmea_row"] = matched
        entry["arrived_while"] = arrived_while
        self.detections.append(entry)
        self._detection_entries[id(d)] = entry
        # A new object may reuse the id of one that is gone.
        self._queued_tick.pop(id(d), None)
        self._pre_empted.discard(id(d))
        self._emit(
            DetectionEvent,
            cause=d.cause.value,
            source=d.source.value,
            cells=d.cells,
            robot_cell=d.robot_cell,
            anomaly_id=d.anomaly_id,
            tick=d.tick,
            handling=handling,
            fmea_row=matched,
        )

    # -- starting a response --------------------------------------------------------------

    def _respond(
        self, detection: Detection, row: FmeaRow, obs: Observation, *, attempt: int = 1
    ) -> None:
        solution = row.solution
        self._emit(
            FmeaMatchEvent,
            cause=row.cause.value,
            solution_kind=solution.kind.value,
            solution=solution.name,
            severity_kind=row.severity.kind.value,
            severity_level=row.severity.level.value,
        )
        if self._current is not None and self.state is ResponderState.RECOVERING:
            aborted = self._current
            self._finish(ResponseOutcome.ABORTED)
            if aborted.row.solution.kind is SolutionKind.BT and aborted.detection is not detection:
                # Pre-empted (a flip): planned again from the robot's new state once it is due.
                self._queue.add(aborted.detection, first=True)
                self._mark(aborted.detection, "requeued_at", obs.sim_time)
                self._queued_tick[id(aborted.detection)] = obs.tick
                self._pre_empted.add(id(aborted.detection))
        # Awaiting: a manual response held for an open request stays open beside this one.
        self._current = None
        # Detections of the same anomaly waiting in the queue are answered by this response.
        for waiting in self._queue.take_same(detection):
            self._mark(waiting, "handling", "merged")
        self.executor.enter_error_state(detection.cause.value)
        entry = self._detection_entries.get(id(detection), {})
        trigger = "sweep_check" if attempt > 1 else "detection"
        if id(detection) in self._pre_empted:
            self._pre_empted.discard(id(detection))
            trigger = "pre_empted"
        record = ResponseRecord(
            id=len(self.responses) + 1,
            detection=detection,
            row=row,
            tree=solution.name if solution.kind is SolutionKind.BT else AWAIT_TREE,
            started_at=obs.sim_time,
            started_tick=obs.tick,
            arrived_while=str(entry.get("arrived_while", ResponderState.IDLE.value)),
            queued_tick=self._queued_tick.pop(id(detection), None),
            trigger=trigger,
        )
        self.responses.append(record)
        self._current = record
        responder = self.responders.get(solution.name)
        if responder is None:
            self._fail(
                ResponseOutcome.NO_RESPONDER,
                f"No responder for solution '{solution.name}' (cause {row.cause.value}) yet: "
                "please help the robot past it, then acknowledge",
            )
            return
        ctx = ResponseContext(
            grid=self.grid,
            detection=detection,
            solution=solution,
            robot_cell=obs.cell,
            pose=obs.pose,
            cleaned=frozenset(self.executor.cleaned),
            planned_cells=obs.planned_cells,
            hazard_cells=self._hazards(detection),
            replan=self.replan,
            seen=entry.detections if (entry := self.memory.match(detection)) else 1,
            blocked_cells=self.memory.blocked(),
        )
        try:
            plan = responder.plan(ctx)
        except ResponseError as exc:
            self._fail(
                ResponseOutcome.UNPLANNED,
                f"Recovery '{solution.name}' for {row.cause.value} could not be planned ({exc}): "
                "please help the robot, then acknowledge",
            )
            return
        record.tree = plan.tree
        record.instructions = len(plan.instructions)
        record.traversed_cells = plan.traversed_cells
        record.details = dict(plan.details)
        if attempt > 1:
            record.details["attempt"] = attempt
        record.keep_clear = plan.keep_clear
        record.failure_message = plan.failure_message
        record.replan = plan.replan
        if plan.blocks:
            self._block(detection, plan.blocks)
            record.details["blocked_cells"] = [list(c) for c in plan.blocks]
        if plan.intervention is not None:
            self._hold_still()
            self._raise(plan.intervention, record)
            return
        try:
            self.executor.run_tree(plan.tree, list(plan.instructions))
        except (KeyError, RuntimeError) as exc:
            self._fail(
                ResponseOutcome.UNPLANNED,
                f"Recovery tree '{plan.tree}' could not be started ({exc}): please help the "
                "robot, then acknowledge",
            )
            return
        self.state = ResponderState.RECOVERING
        self._emit(
            RecoveryStartedEvent,
            response_id=record.id,
            cause=row.cause.value,
            tree=plan.tree,
            instructions=len(plan.instructions),
            latency_ticks=record.latency_ticks,
        )

    def blocked_cells(self) -> frozenset[Cell]:
        """Cells recoveries marked blocked in the robot's map (routes never enter them; the
        run reports them as not cleanable)."""
        return self.memory.blocked()

    def _block(self, detection: Detection, cells: Sequence[Cell]) -> None:
        entry = self.memory.match(detection) or self.memory.remember(detection)
        self.memory.block(entry, cells)

    def _hazards(self, detection: Detection) -> frozenset[Cell]:
        """Cells of every other anomaly the pipeline remembers, for the responder's routes."""
        entry = self.memory.match(detection)
        cells = set(self.keep_clear_cells()) | set(self.memory.cells_except(entry))
        return frozenset(cells - set(detection.cells))

    def _hold_still(self) -> None:
        # The await tree only keeps the robot stopped; without it the executor's error state
        # holds the robot still as well, so a registry without it is not an error.
        try:
            self.executor.run_tree(AWAIT_TREE, [])
        except (KeyError, RuntimeError):
            pass

    # -- polling --------------------------------------------------------------------------

    def _poll_recovery(self, obs: Observation) -> None:
        status = self.executor.error_tree_status
        if status is Status.RUNNING:
            return
        record = self._current
        assert record is not None
        # Forward strokes only: a short back-off ending a few mm early is not worth a word.
        stalls = [
            s
            for s in self.executor.drive_stalls
            if s.sim_time >= record.started_at and s.distance_m > 0
        ]
        if stalls:
            record.details["stalled_strokes"] = [s.to_dict() for s in stalls]
        if status is Status.SUCCESS and record.keep_clear:
            if not self._sweep_done(record, obs):
                return
        if status is Status.SUCCESS:
            self._finish(ResponseOutcome.SUCCEEDED)
            self.state = ResponderState.IDLE
            self.executor.end_error_state(
                replan=self.replan if record.replan is None else record.replan
            )
            return
        self._fail(
            ResponseOutcome.FAILED,
            record.failure_message
            or f"Recovery '{record.tree}' for {record.detection.cause.value} failed: please help "
            "the robot, then acknowledge",
        )

    def _sweep_done(self, record: ResponseRecord, obs: Observation) -> bool:
        """Check a finished sweep by sensing and remember where the cable lies. Returns False
        when it did not clear the lane: then another sweep has started, or after the last one
        a person is asked."""
        review = review_sweep(
            record,
            obs,
            self.sweep_checker,
            self.memory,
            self._sim_time,
            doorway_cells=self._doorway_cells,
        )
        if review.cleared:
            return True
        if review.again is None:
            assert review.message is not None
            self._fail(ResponseOutcome.FAILED, review.message)
            return False
        self._finish(ResponseOutcome.INCOMPLETE)
        self._record_detection(review.again, "responding", record.row, self.state.value)
        self.memory.remember(review.again)
        self._respond(review.again, record.row, obs, attempt=review.attempt + 1)
        return False

    def _poll_intervention(self, obs: Observation) -> None:
        """Hold the robot until every open request is acknowledged and it is upright; each is
        acknowledged on its own (by a person, or `auto_ack_s` after it was raised)."""
        if not self.desk.open:
            self.state = ResponderState.IDLE
            self.executor.end_error_state(replan=self.replan)
            return
        replan = self.desk.poll(obs, replan=self.replan)
        if replan is None:
            return
        self._current = None
        self.state = ResponderState.IDLE
        self.executor.end_error_state(replan=replan)

    # -- interventions --------------------------------------------------------------------

    def acknowledge(
        self, intervention_id: int | None = None, *, by: str = "person"
    ) -> Intervention:
        """Acknowledge one pending intervention (the person has helped): `intervention_id`, or
        None for the most urgent one. The others stay pending.

        Coverage resumes on the first tick on which every open request is acknowledged and the
        robot is upright. Raises InterventionError when nothing is pending or the id is not a
        pending one.
        """
        return self.desk.acknowledge(intervention_id, by=by)

    def _raise(self, message: str, record: ResponseRecord) -> None:
        self.state = ResponderState.AWAITING_INTERVENTION
        self.desk.request(message, record)

    def _fail(self, outcome: ResponseOutcome, message: str) -> None:
        """End the current response with `outcome` and ask a person instead."""
        record = self._current
        assert record is not None
        self._finish(outcome)
        self._hold_still()
        self._raise(message, record)

    def _finish(self, outcome: ResponseOutcome, record: ResponseRecord | None = None) -> None:
        """End `record` (default: the current response) with `outcome`."""
        record = record if record is not None else self._current
        if record is None:
            return
        record.outcome = outcome
        record.finished_at = self._sim_time
        if record is self._current:
            self._current = None
        self._emit(
            RecoveryFinishedEvent,
            response_id=record.id,
            cause=record.detection.cause.value,
            tree=record.tree,
            outcome=outcome.value,
            duration_s=self._sim_time - record.started_at,
        )

    def _emit(self, event_type: type[Event], **fields: Any) -> None:
        if self.publish is not None:
            self.publish(
                event_type(sim_time=self._sim_time, wall_time=self._wall_clock(), **fields)
            )
