"""RunService: the one adapter between the web side (routes, websocket, viewer) and `app.runtime`.

The service starts and stops runs, forwards commands to the run's owner thread (waiting on the
future it returns) and turns the run's immutable `RunSnapshot` and bus events into the API's
schemas. It never touches the simulator or the pipeline: everything it shows comes from the
snapshot, and work that needs the live run (placing an anomaly on the route) is a run command.
It keeps only the current run in memory: every run's row and events go to the run history
(`app.store`), and past runs are read back from there.

Only this module knows runtime's API: when it changes, nothing else on the web side does.
"""

from __future__ import annotations

import itertools
import json
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from pathlib import Path
from typing import Any

from app.anomalies import ANOMALY_KINDS, PlacementError, PlacementRequest
from app.anomalies.base import check_request_cell
from app.api import convert
from app.api import schemas as s
from app.api.errors import InvalidInput, NotFound, WrongState
from app.api.fmea_edits import FmeaEdits
from app.api.live import (
    LiveRun,
    RunRecord,
    api_state,
    save_event,
    snapshot_of,
    stored_summary,
    summary_of,
)
from app.api.map_catalog import MapCatalog
from app.config import Settings, Speed
from app.eval.catalog import (
    EvaluationNotFound,
    evaluation_file,
    evaluation_rows,
    list_evaluations,
)
from app.maps import Doorway, GridMap, MapError
from app.pipeline.events import Event, EventBus
from app.pipeline.recovery.fmea import FmeaTable, RowChange
from app.quoting import quote
from app.runtime import (
    AnomalyLimitReached,
    CellTaken,
    InterventionAlreadyAcknowledged,
    InterventionNotFound,
    Run,
    RunEnded,
    RunState,
)
from app.runtime.process import RunProcess, warm_up
from app.scenario import Scenario, ScenarioError
from app.store import FILE_NAME, RunStore
from app.view import SceneFrame, frame_from_snapshot

log = logging.getLogger(__name__)


class RunService:
    """Starts runs, forwards commands, and serves snapshots and events (thread-safe)."""

    def __init__(self, settings: Settings, *, store: RunStore | None = None) -> None:
        """Opens the run history in `settings.data_dir` unless given `store` (raises
        `app.store.StoreError` when it cannot be used); the service closes it."""
        self.settings = settings
        self.default_map = settings.map
        self._lock = threading.RLock()
        self._maps = MapCatalog(settings.map, settings.maps_dir)
        if store is None:
            store = RunStore(settings.data_dir / FILE_NAME, queue_size=settings.store_queue)
        self.store = store
        self._current: RunRecord | None = None
        # Ids stay unique across restarts: they go on from the history's highest.
        self._ids = itertools.count(self.store.last_number() + 1)
        self.bus = EventBus(history=0)
        """The one bus every run of this service publishes on (the websocket reads it)."""
        self.bus.subscribe(self._record_event)
        self._snapshot_cache: tuple[tuple[object, ...], dict[str, Any]] | None = None
        self.fmea_edits = FmeaEdits(settings, self.store, self._lock, self._fmea_changed)
        """The FMEA table: GET/PUT/PATCH/DELETE /api/fmea and the table each run starts with."""

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Load the default map (the view shows it idle until a run starts) and the FMEA
        table. A map or a table that cannot be used raises (MapError, FmeaError): the server
        does not start half-working."""
        # From here on runs that name no map name the default by its listed name, the one
        # name a client could give for it too.
        self.default_map = self._maps.default().name
        self.fmea_table()
        if self.settings.run_process:
            warm_up()

    def close(self) -> None:
        """Stop the current run's owner thread (called by the app's lifespan on shutdown)."""
        with self._lock:
            record = self._current
        if record is not None:
            self._end(record, stopped=not record.run.finished)
        self.store.close()

    # -- maps and the FMEA table ------------------------------------------------------------
    def _source(self, name: str) -> str:
        """The source of the map a client names (see MapCatalog.resolve); InvalidInput when
        this server does not serve that name."""
        try:
            return self._maps.resolve(name).source
        except MapError as exc:
            raise InvalidInput(f"map: {exc}", field="map") from None

    def _grid(self, source: str) -> tuple[GridMap, tuple[Doorway, ...]]:
        """A map already in the catalog, by its source or its listed name."""
        entry = self._maps.loaded(source)
        return entry.grid, entry.doorways

    @property
    def default_map_name(self) -> str:
        """The default map's name as /api/maps lists it (the setting may be a path)."""
        return self._maps.default().name

    def maps(self) -> list[s.MapInfo]:
        return [
            convert.map_info(e.grid, list(e.doorways), source=e.source)
            for e in self._maps.listing()
        ]

    def fmea_table(self) -> FmeaTable:
        """The FMEA table every run this service starts gets (see `FmeaEdits.table`)."""
        return self.fmea_edits.table()

    def _fmea_changed(self, table: FmeaTable, changed: tuple[RowChange, ...]) -> None:
        """The live run answers its next detection with `table` (FmeaEdits calls this under
        the service's lock, after saving the edit)."""
        record = self._current
        if record is None or record.run.finished or not record.request.pipeline:
            return
        try:
            self._command(record, "set_fmea", table, changed)
        except WrongState:
            if not record.run.finished:
                raise

    def anomaly_kinds(self) -> list[s.AnomalyKindInfo]:
        return [s.AnomalyKindInfo.model_validate(k.describe()) for k in ANOMALY_KINDS.values()]

    # -- evaluations (python -m app eval) ----------------------------------------------------
    def evaluations(self) -> list[s.EvaluationInfo]:
        return [
            s.EvaluationInfo.model_validate(e) for e in list_evaluations(self.settings.data_dir)
        ]

    def evaluation(self, name: str) -> s.EvaluationDetail:
        try:
            rows = evaluation_rows(self.settings.data_dir, name)
        except EvaluationNotFound as exc:
            raise NotFound(str(exc), field="name") from None
        except (OSError, ValueError):
            raise WrongState(
                f"name: evaluation {quote(name)} is being written", field="name"
            ) from None
        return s.EvaluationDetail(name=name, rows=rows)

    def evaluation_file(self, name: str, path: str) -> Path:
        try:
            return evaluation_file(self.settings.data_dir, name, path)
        except EvaluationNotFound as exc:
            raise NotFound(str(exc), field="path") from None

    # -- runs --------------------------------------------------------------------------------
    def start_run(self, request: s.RunRequest) -> s.RunSummary:
        map_name = self._source(request.map or self.default_map)
        return self._launch(
            request,
            {
                "map": map_name,
                "seed": request.seed,
                "pipeline": request.pipeline,
                "replan": request.replan,
                "detection": request.detection,
                "planner": request.planner,
                # A person is at the dashboard to acknowledge requests.
                "auto_ack_s": None,
            },
        )

    def start_evaluation_row(self, name: str, row: str, speed: Speed | None) -> s.RunSummary:
        """Run an evaluation's row again, live: its scenario file, anomalies included, on a map
        this server serves (the file names a map; the client only names the row)."""
        try:
            path = evaluation_file(self.settings.data_dir, name, f"scenarios/{row}.json")
            data = json.loads(path.read_text())
        except EvaluationNotFound as exc:
            raise NotFound(str(exc), field="row") from None
        except (OSError, ValueError):
            raise InvalidInput(
                f"row: the scenario of {quote(row)} cannot be read", field="row"
            ) from None
        if not isinstance(data, dict) or not isinstance(data.get("map"), str):
            raise InvalidInput(f"row: the scenario of {quote(row)} names no map", field="row")
        try:
            # A map this server loaded from the operator's own path keeps that path as its name.
            source = self._maps.loaded(data["map"]).source
        except KeyError:
            source = self._source(data["map"])
        data = {**data, "map": source, "auto_ack_s": None}
        request = s.RunRequest(
            map=data["map"],
            seed=data.get("seed", 0),
            pipeline=data.get("pipeline", True),
            replan=data.get("replan", True),
            planner=data.get("planner"),
            speed=speed,
        )
        return self._launch(request, data)

    def _launch(self, request: s.RunRequest, scenario_dict: dict[str, Any]) -> s.RunSummary:
        grid, doorways = self._grid(scenario_dict["map"])
        try:
            scenario = Scenario.from_dict(scenario_dict)
            table = self.fmea_table() if request.pipeline else None
            common = {
                "grid": grid,
                "bus": self.bus,
                "fmea": table,
                "max_anomalies": self.settings.max_anomalies,
            }
            run: LiveRun = (
                RunProcess(scenario, doorways=doorways, **common)
                if self.settings.run_process
                else Run(scenario, **common)
            )
        except ScenarioError as exc:
            field_name = "planner" if "planner" in str(exc) else None
            raise InvalidInput(str(exc), field=field_name) from None
        speed: Speed = request.speed if request.speed is not None else self.settings.speed
        with self._lock:
            previous = self._current
            if previous is not None and not previous.run.finished:
                self._end(previous, stopped=True)
            elif previous is not None:
                self._end(previous, stopped=False)
            number = next(self._ids)
            record = RunRecord(
                id=f"run-{number}",
                request=request,
                scenario=scenario,
                run=run,
                speed=speed,
                started_at=time.time(),
            )
            self._current = record
            latest = self.fmea_table()
            if table is not None and latest is not table:
                # Edited while this run was being built: it starts with the edit, unannounced
                # (its first tick has not run yet).
                run.submit("set_fmea", latest)
            self.store.begin_run(
                record.id, number, **self._row(record), scenario=scenario.to_dict()
            )
            self.store.watch(record.id, lambda: self._progress(record))
            # Committed before the run publishes anything: a history page always holds it.
            self.store.flush(self.settings.command_timeout_s)
        run.start(None if speed == "max" else float(speed))
        return summary_of(record)

    def _end(self, record: RunRecord, *, stopped: bool) -> None:
        """Stop a run's owner thread; `stopped` records that a person ended it."""
        run = record.run
        if stopped and not run.finished:
            record.stopped = True
            try:
                run.submit("stop").result(timeout=self.settings.command_timeout_s)
            except FutureTimeout:
                log.warning("run %s did not stop within the command timeout", record.id)
            except RunEnded:
                record.stopped = False  # it ended on its own first (docked, or failed)
        run.shutdown()
        if record.ended_at is None:
            # A run that ended by itself ended when its last snapshot was taken, not now.
            record.ended_at = run.snapshot.wall_time if run.finished else time.time()
        # The owner thread has stopped: the run's result can be read from this thread.
        result = convert.plain(run.result().to_dict())
        self.store.finish_run(record.id, **self._row(record), result=result)
        if not self.store.flush(self.settings.command_timeout_s):
            log.warning("run history: run %s's end was not committed in time", record.id)

    def list_runs(
        self, *, limit: int, offset: int = 0, newest_first: bool = False
    ) -> tuple[list[s.RunSummary], int]:
        """One page of the history (oldest first unless `newest_first`) and the number of
        runs in all; the current run is shown live."""
        rows, total = self.store.list_runs(limit=limit, offset=offset, newest_first=newest_first)
        current = self._current
        return [
            summary_of(current)
            if current is not None and row["id"] == current.id
            else stored_summary(row)
            for row in rows
        ], total

    def get_run(self, run_id: str) -> s.RunDetail:
        current = self._current
        if current is not None and current.id == run_id and not current.run.finished:
            counts = self.store.live_counts(run_id)
            if counts is not None:
                # The live run, from memory: no query waiting behind the history's commit.
                return s.RunDetail(
                    **summary_of(current).model_dump(),
                    scenario=current.scenario.to_dict(),
                    result=None,
                    events=counts[0],
                    events_dropped=counts[1],
                )
        row = self.store.get_run(run_id)
        if current is not None and current.id == run_id:
            summary = summary_of(current)
            scenario = current.scenario.to_dict()
        elif row is not None:
            summary, scenario = stored_summary(row), row["scenario"]
        else:
            raise NotFound(f"run_id: no run with id {quote(run_id)}", field="run_id")
        return s.RunDetail(
            **summary.model_dump(),
            scenario=scenario,
            result=row["result"] if row is not None else None,
            events=row["events"] if row is not None else 0,
            events_dropped=row["events_dropped"] if row is not None else 0,
        )

    def run_events(self, run_id: str, *, after_seq: int = 0, limit: int) -> list[s.StoredEvent]:
        """A run's stored events with seq > `after_seq`, oldest first (the current run's up to
        the history's last commit)."""
        events = self.store.events(run_id, after_seq=after_seq, limit=limit)
        if not events and self.store.get_run(run_id) is None:
            raise NotFound(f"run_id: no run with id {quote(run_id)}", field="run_id")
        return [s.StoredEvent.model_validate(e) for e in events]

    def current_state(self) -> tuple[str | None, str | None]:
        record = self._current
        if record is None:
            return None, "idle"
        return record.id, str(api_state(record))

    # -- current run -------------------------------------------------------------------------
    def _require(self, *, live: bool = False) -> RunRecord:
        record = self._current
        if record is None:
            raise WrongState("no active run: start one with POST /api/runs")
        if live and record.run.finished:
            raise WrongState(f"run {record.id} has ended ({api_state(record)}); start a new one")
        return record

    def _command(self, record: RunRecord, name: str, *args: Any) -> Any:
        """Run a command on the owner thread and wait for the snapshot that follows it, so a
        read right after a change (GET after POST) sees the change."""
        run = record.run
        before = run.snapshot
        future: Future[Any] = run.submit(name, *args)
        try:
            result = future.result(timeout=self.settings.command_timeout_s)
        except FutureTimeout:
            raise WrongState(f"run {record.id} did not answer {name!r} in time") from None
        except RunEnded:
            raise WrongState(
                f"run {record.id} has ended ({api_state(record)}); start a new one"
            ) from None
        deadline = time.monotonic() + 1.0
        while run.snapshot is before and not run.finished and time.monotonic() < deadline:
            time.sleep(0.001)
        return result

    def snapshot(self) -> s.RunSnapshot:
        return snapshot_of(self._require())

    def pause(self) -> s.RunSnapshot:
        record = self._require(live=True)
        if record.run.snapshot.state is RunState.PAUSED:
            raise WrongState(f"run {record.id} is already paused")
        self._command(record, "pause")
        return snapshot_of(record)

    def resume(self) -> s.RunSnapshot:
        record = self._require(live=True)
        if record.run.snapshot.state is not RunState.PAUSED:
            raise WrongState(f"run {record.id} is not paused")
        self._command(record, "resume")
        return snapshot_of(record)

    def stop(self) -> s.RunSnapshot:
        record = self._require(live=True)
        self._end(record, stopped=True)
        return snapshot_of(record)

    def set_speed(self, speed: Speed) -> s.RunSnapshot:
        record = self._require(live=True)
        self._command(record, "set_speed", None if speed == "max" else float(speed))
        record.speed = speed
        return snapshot_of(record)

    def add_anomaly(self, request: s.AnomalyRequest) -> s.AnomalyPlaced:
        record = self._require(live=True)
        kind = ANOMALY_KINDS.get(request.type)
        if kind is None:
            known = ", ".join(ANOMALY_KINDS)
            raise InvalidInput(
                f"type: unknown anomaly type {quote(request.type)} (known: {known})", field="type"
            )
        wanted = PlacementRequest(
            cell=convert.cell(request.cell),
            start=convert.cell(request.start),
            end=convert.cell(request.end),
        )
        try:
            kind.check_request(wanted)
            if kind.placement != "none" and not wanted.given():
                if not kind.auto_place:
                    raise PlacementError(f"type: a {kind.name} needs a position", field="type")
                sim_id, where = self._command(record, "place_on_route", kind.name)
                auto = True
            else:
                where = kind.place(record.run.kinds, wanted)
                sim_id = self._command(record, "add_anomaly", where.entry, False, where.reason)
                auto = False
        except AnomalyLimitReached as exc:
            raise WrongState(str(exc)) from None
        except CellTaken as exc:
            field_name = kind.request_field_of(wanted, exc.cell)
            raise InvalidInput(f"{field_name}: {exc}", field=field_name) from None
        except PlacementError as exc:
            raise InvalidInput(str(exc), field=exc.field) from None
        except ValueError as exc:  # the simulator refused it and changed nothing
            field_name = kind.cells_key if kind.cells_key in wanted.given() else None
            field_name = field_name or (wanted.given() or ["type"])[0]
            raise InvalidInput(f"{field_name}: {exc}", field=field_name) from None
        return s.AnomalyPlaced(
            id=sim_id, type=kind.name, cells=list(where.cells), auto_placed=auto,
            reason=where.reason,
        )  # fmt: skip

    def inject_detection(self, request: s.DetectionRequest) -> s.DetectionAccepted:
        record = self._require(live=True)
        causes = [row.cause.value for row in self.fmea_table()]
        if request.cause not in causes:
            raise InvalidInput(
                f"cause: unknown cause {quote(request.cause)} (known: {', '.join(causes)})",
                field="cause",
            )
        grid, _ = self._grid(record.scenario.map)
        try:
            cells = [check_request_cell(grid, c, "cells") for c in request.cells or []]
        except PlacementError as exc:
            raise InvalidInput(str(exc), field=exc.field) from None
        snap = record.run.snapshot
        if not cells:
            cells = [grid.world_to_cell(snap.pose[0], snap.pose[1])]
        try:
            self._command(record, "inject_detection", request.cause, tuple(cells))
        except KeyError:
            raise WrongState(
                f"run {record.id} has no detection pipeline to inject into "
                "(started with pipeline off?)"
            ) from None
        except ValueError as exc:
            raise InvalidInput(f"cause: {exc}", field="cause") from None
        return s.DetectionAccepted(cause=request.cause, cells=cells, sim_time=snap.sim_time)

    def interventions(self) -> list[s.InterventionInfo]:
        snap = self._require().run.snapshot
        # The open requests first, most urgent first, then the acknowledged ones as raised.
        done = [i for i in snap.interventions if i.acknowledged]
        return [convert.intervention(i) for i in (*snap.pending_interventions, *done)]

    def acknowledge(self, intervention_id: str) -> s.InterventionInfo:
        record = self._require()
        snap = record.run.snapshot
        missing = NotFound(
            f"intervention_id: no intervention {quote(intervention_id)} in run {record.id}",
            field="intervention_id",
        )
        match = next((i for i in snap.interventions if str(i.id) == intervention_id), None)
        if match is None and not (intervention_id.isdigit() and snap.interventions_total):
            raise missing
        if match is not None and match.acknowledged:
            raise WrongState(f"intervention {intervention_id} is already acknowledged")
        if record.run.finished:
            if match is None:
                raise missing
            raise WrongState(f"run {record.id} has ended; nothing to acknowledge")
        # The checks above read a snapshot, which lists the open requests and only the latest
        # acknowledged ones; the owner thread is where acknowledgements are serialised (of
        # requests racing for one intervention exactly one wins there) and knows them all.
        wanted = match.id if match is not None else int(intervention_id)
        try:
            self._command(record, "ack", wanted)
        except InterventionAlreadyAcknowledged:
            raise WrongState(f"intervention {intervention_id} is already acknowledged") from None
        except InterventionNotFound:
            raise missing from None
        acked = next((i for i in record.run.snapshot.interventions if i.id == wanted), None)
        if acked is None:  # pragma: no cover - the answer comes after the snapshot showing it
            raise missing
        return convert.intervention(acked)

    def tree(self) -> s.TreeInfo:
        snap = self._require().run.snapshot
        return s.TreeInfo(
            tree=snap.active_tree or "",
            nodes=[
                s.TreeNode(id=n.id, name=n.name, type=n.type, status=n.status, parent=n.parent)  # type: ignore[arg-type]
                for n in snap.nodes
            ],
        )

    # -- the run history ---------------------------------------------------------------------
    def _row(self, record: RunRecord) -> dict[str, Any]:
        """The run's summary as history columns."""
        return summary_of(record).model_dump(mode="json", exclude={"id"})

    def _progress(self, record: RunRecord) -> dict[str, Any]:
        """What the history asks before each commit (on its writer thread: snapshot only)."""
        snap = record.run.snapshot
        return {
            "sim_time": snap.sim_time,
            "coverage": snap.coverage,
            "recoveries": snap.recoveries_total,
            "interventions": snap.interventions_total,
            "speed": record.speed,
        }

    def _record_event(self, event: Event) -> None:
        """Bus subscriber (on the run owner's thread): hand the event to the history's queue,
        and the run's state when it changes or the run ends."""
        record = self._current
        if record is None:
            return
        try:
            message = self._event_message(event)
            save_event(self.store, record, message)
        except Exception:  # the history must never stop a run
            log.exception("run history: event %s of run %s not recorded", event.kind, record.id)

    # -- events and snapshots for the websocket and the viewer -------------------------------
    def subscribe(self, callback: Callable[[dict[str, Any]], None]) -> Callable[[], None]:
        """Call `callback(message)` for every event of every run (an `EventMessage` dict, on
        the run owner's thread); returns the unsubscribe function."""

        def forward(event: Event) -> None:
            callback(self._event_message(event))

        return self.bus.subscribe(forward)

    def _event_message(self, event: Event) -> dict[str, Any]:
        # Only the current run ticks, so the current run published it: a new run is made
        # current only after the old one's owner thread has stopped (and said so on the bus).
        record = self._current
        data = event.to_dict()
        return {
            "type": data.pop("kind"),
            "run_id": record.id if record is not None else None,
            "sim_time": data.pop("sim_time"),
            "wall_time": data.pop("wall_time"),
            "data": convert.plain(data),
        }

    def snapshot_message(self) -> dict[str, Any] | None:
        record = self._current
        if record is None:
            return None
        # The objects themselves, compared by identity (ids of freed objects get reused).
        key = (record, record.run.snapshot, record.stopped)
        cached = self._snapshot_cache
        if cached is not None and all(a is b for a, b in zip(cached[0], key, strict=True)):
            return cached[1]
        message = snapshot_of(record).model_dump(mode="json")
        # The version changes with the content, not the clock: a paused run publishes a new
        # snapshot every tick, and one that differs only in wall time is not sent again, but
        # an anomaly placed or acknowledged while paused is.
        content = {k: v for k, v in message.items() if k != "wall_time"}
        message["version"] = hash(json.dumps(content, sort_keys=True, separators=(",", ":")))
        self._snapshot_cache = (key, message)
        return message

    def scene_frame(self) -> SceneFrame | None:
        """What the viewer draws now: the current run, or the default map idle."""
        record = self._current
        if record is None:
            grid, _ = self._grid(self.default_map)
            return frame_from_snapshot(grid, None, "idle", None)
        return frame_from_snapshot(
            record.run.grid, record.id, str(api_state(record)), record.run.snapshot
        )
