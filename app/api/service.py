"""RunService: the one adapter between the web side (routes, websocket, viewer) and `app.runtime`.

The service starts and stops runs, forwards commands to the run's owner thread (waiting on the
future it returns), and turns the run's immutable snapshots and bus events into the API's
schemas. Nothing here touches the simulator directly: reads go through `Run.snapshot` and a tick
hook (`_Tap`) that copies, on the owner thread, the few things the snapshot does not carry yet
(cleaned cells, the route ahead, cable shapes, interventions and recoveries); work that needs
the live pipeline (placing an anomaly on the route, describing the active tree) is a command
registered on the run, so it runs on the owner thread between ticks.

Only this module knows runtime's API: when it changes, nothing else on the web side does.
"""

from __future__ import annotations

import itertools
import json
import logging
import math
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from app.api import placement
from app.api import schemas as s
from app.api.errors import InvalidInput, NotFound, WrongState
from app.config import Settings, Speed
from app.maps import Cell, Doorway, GridMap, MapError, bundled_map_names, find_doorways, load_map
from app.pipeline.events import Event, EventBus
from app.runtime import Run, RunState
from app.scenario import AnomalyEntry, Scenario, ScenarioError
from app.view import SceneFrame, TreeLine

log = logging.getLogger(__name__)

TAP_HZ = 30.0
"""How often (wall time) the tick hook copies the extras; enough for the 30 Hz viewer."""
STOPPED_DETAIL = "stopped by command"


@dataclass(frozen=True)
class _TreeShape:
    """Static shape of one tree, nodes in `root.iterate()` order (the order of snapshot.nodes)."""

    name: str
    ids: tuple[str, ...]
    names: tuple[str, ...]
    types: tuple[str, ...]
    parents: tuple[str | None, ...]


@dataclass(frozen=True)
class _Extras:
    """What the tick hook copied on the owner thread (immutable, swapped by reference)."""

    cleaned: frozenset[Cell] = frozenset()
    route_ahead: tuple[Cell, ...] = ()
    thresholds: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = ()
    cables: tuple[np.ndarray, ...] = ()
    body_wxyz: tuple[float, float, float, float] | None = None
    body_z: float = 0.0
    recoveries: tuple[dict[str, Any], ...] = ()
    interventions: tuple[dict[str, Any], ...] = ()
    real_time_factor: float = 0.0


class _Tap:
    """Tick hook: copies the extras at up to TAP_HZ wall rate, and measures the RTF."""

    def __init__(self) -> None:
        self.extras = _Extras()
        self._next = 0.0
        self._rtf_wall = time.perf_counter()
        self._rtf_sim = 0.0
        self._rtf = 0.0
        self.final = False
        self._first_seen: dict[Any, float] = {}

    def _stamped(self, item: dict[str, Any]) -> dict[str, Any]:
        """Add the wall time the request was first seen (the pipeline records sim time only)."""
        key = item.get("id")
        if key not in self._first_seen:
            self._first_seen[key] = time.time()
        return {"since_wall": self._first_seen[key], **item}

    def finalise(self, run: Run) -> None:
        """Last copy once the run has ended (hooks no longer run; the owner no longer writes
        the cleaned set, so reading it here is safe)."""
        if self.final:
            return
        self.final = True
        self.extras = replace(self.extras, cleaned=frozenset(run.cleaned), route_ahead=())

    def __call__(self, run: Run) -> None:
        now = time.perf_counter()
        if now < self._next:
            return
        self._next = now + 1.0 / TAP_HZ
        sim_now = run.sim.sim_time
        if now - self._rtf_wall >= 0.5:
            self._rtf = (sim_now - self._rtf_sim) / (now - self._rtf_wall)
            self._rtf_wall, self._rtf_sim = now, sim_now
        previous = self.extras
        cleaned = previous.cleaned
        if len(run.cleaned) != len(cleaned):
            cleaned = frozenset(run.cleaned)
        thresholds: list[tuple[tuple[float, float], tuple[float, float]]] = []
        cables: list[np.ndarray] = []
        for active in run.sim.anomalies():
            if active.strip is not None:
                thresholds.append(active.strip.endpoints())
            if active.vertices is not None:
                cables.append(active.vertices)
        quat = run.sim.imu().quat
        self.extras = _Extras(
            cleaned=cleaned,
            route_ahead=_route_ahead(run),
            thresholds=tuple(thresholds),
            cables=tuple(cables),
            body_wxyz=(float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])),
            body_z=float(run.sim.position()[2]) - 0.0,
            recoveries=tuple(_as_dict(r) for r in run.recoveries),
            interventions=tuple(self._stamped(_as_dict(i)) for i in run.interventions),
            real_time_factor=self._rtf,
        )


def _route_ahead(run: Run, limit: int | None = s.ROUTE_AHEAD_CELLS) -> tuple[Cell, ...]:
    """The robot's cell, then the targets of the coming instructions, at most `limit` cells
    (None: the whole remaining route). Owner thread only."""
    pose = run.sim.true_pose()
    cells: list[Cell] = [run.grid.world_to_cell(pose.x, pose.y)]
    for instruction in run.executor.remaining_instructions[:limit]:
        if instruction.cell is not None and tuple(instruction.cell) != cells[-1]:
            cells.append((int(instruction.cell[0]), int(instruction.cell[1])))
    return tuple(cells[:limit])


@dataclass
class _RunRecord:
    id: str
    request: s.RunRequest
    scenario: Scenario
    run: Run
    tap: _Tap
    speed: Speed
    started_at: float
    ended_at: float | None = None
    stopped: bool = False
    tree_shapes: dict[tuple[str, int], _TreeShape] = field(default_factory=dict)
    placed: dict[int, s.AnomalyPlaced] = field(default_factory=dict)
    """What the API answered for each anomaly it placed, by sim id (cells, auto)."""
    placed_at: dict[int, float] = field(default_factory=dict)
    """Sim time at which the API placed each anomaly, by sim id."""


class RunService:
    """Starts runs, forwards commands, and serves snapshots and events (thread-safe)."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.default_map = settings.map
        self._lock = threading.RLock()
        self._grids: dict[str, tuple[GridMap, list[Doorway]]] = {}
        self._sources: dict[str, str] = {}
        """Map name (as /api/maps lists it) -> what it was loaded from (bundled name or path)."""
        self._records: dict[str, _RunRecord] = {}
        self._current: _RunRecord | None = None
        self._ids = itertools.count(1)
        self.bus = EventBus(history=0)
        """The one bus every run of this service publishes on (the websocket reads it)."""
        self._snapshot_cache: tuple[tuple[object, ...], dict[str, Any]] | None = None
        self._fmea: list[s.FmeaRow] | None = None

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Load the default map (the view shows it idle until a run starts)."""
        self._grid(self.default_map)

    def close(self) -> None:
        """Stop the current run's owner thread (called by the app's lifespan on shutdown)."""
        with self._lock:
            record = self._current
        if record is not None:
            self._end(record, stopped=not record.run.finished)

    # -- maps and FMEA -----------------------------------------------------------------------
    def _source(self, name_or_source: str) -> str:
        """What to load for a map given by its listed name, a bundled name or a path."""
        return self._sources.get(name_or_source, name_or_source)

    def _grid(self, name_or_source: str) -> tuple[GridMap, list[Doorway]]:
        source = self._source(name_or_source)
        with self._lock:
            if source not in self._grids:
                try:
                    grid = load_map(source)
                except MapError as exc:
                    raise InvalidInput(f"map: {exc}", field="map") from None
                self._grids[source] = (grid, find_doorways(grid))
                self._sources.setdefault(grid.name, source)
            return self._grids[source]

    @property
    def default_map_name(self) -> str:
        """The default map's name as /api/maps lists it (the setting may be a path)."""
        return self._grid(self.default_map)[0].name

    def maps(self) -> list[s.MapInfo]:
        sources = list(dict.fromkeys([*bundled_map_names(), self.default_map]))
        return [_map_info(*self._grid(n), source=n) for n in sources]

    def fmea(self) -> list[s.FmeaRow]:
        if self._fmea is None:
            self._fmea = _read_fmea(self.settings)
        return self._fmea

    # -- runs --------------------------------------------------------------------------------
    def start_run(self, request: s.RunRequest) -> s.RunSummary:
        map_name = self._source(request.map or self.default_map)
        grid, _ = self._grid(map_name)
        try:
            scenario = Scenario.from_dict(
                {
                    "map": map_name,
                    "seed": request.seed,
                    "pipeline": request.pipeline,
                    "replan": request.replan,
                    "planner": request.planner,
                    # A person is at the dashboard to acknowledge requests.
                    "auto_ack_s": None,
                }
            )
            run = Run(scenario, grid=grid, bus=self.bus)
        except ScenarioError as exc:
            field_name = "planner" if "planner" in str(exc) else None
            raise InvalidInput(str(exc), field=field_name) from None
        speed: Speed = request.speed if request.speed is not None else self.settings.speed
        tap = _Tap()
        run.tick_hooks.append(tap)
        run.register_command("place_on_route", _place_on_route_command(run, self))
        run.register_command("tree_shape", lambda: _tree_shape(run))
        with self._lock:
            previous = self._current
            if previous is not None and not previous.run.finished:
                self._end(previous, stopped=True)
            elif previous is not None:
                self._end(previous, stopped=False)
            record = _RunRecord(
                id=f"run-{next(self._ids)}",
                request=request,
                scenario=scenario,
                run=run,
                tap=tap,
                speed=speed,
                started_at=time.time(),
            )
            self._records[record.id] = record
            self._current = record
        run.start(None if speed == "max" else float(speed))
        return self._summary(record)

    def _end(self, record: _RunRecord, *, stopped: bool) -> None:
        """Stop a run's owner thread; `stopped` records that a person ended it."""
        run = record.run
        if stopped and not run.finished:
            record.stopped = True
            try:
                run.submit("stop").result(timeout=self.settings.command_timeout_s)
            except FutureTimeout:
                log.warning("run %s did not stop within the command timeout", record.id)
        run.shutdown()
        if record.ended_at is None:
            record.ended_at = time.time()

    def list_runs(self) -> list[s.RunSummary]:
        with self._lock:
            records = list(self._records.values())
        return [self._summary(r) for r in records]

    def get_run(self, run_id: str) -> s.RunSummary:
        with self._lock:
            record = self._records.get(run_id)
        if record is None:
            raise NotFound(f"run_id: no run with id {run_id!r}", field="run_id")
        return self._summary(record)

    def current_state(self) -> tuple[str | None, str | None]:
        record = self._current
        if record is None:
            return None, "idle"
        return record.id, str(self._state(record))

    # -- current run -------------------------------------------------------------------------
    def _require(self, *, live: bool = False) -> _RunRecord:
        record = self._current
        if record is None:
            raise WrongState("no active run: start one with POST /api/runs")
        if live and record.run.finished:
            raise WrongState(f"run {record.id} has ended ({self._state(record)}); start a new one")
        return record

    def _command(self, record: _RunRecord, name: str, *args: Any) -> Any:
        """Run a command on the owner thread and wait for the snapshot that follows it, so a
        read right after a change (GET after POST) sees the change."""
        run = record.run
        before = run.snapshot
        future: Future[Any] = run.submit(name, *args)
        try:
            result = future.result(timeout=self.settings.command_timeout_s)
        except FutureTimeout:
            raise WrongState(f"run {record.id} did not answer {name!r} in time") from None
        deadline = time.monotonic() + 1.0
        while run.snapshot is before and not run.finished and time.monotonic() < deadline:
            time.sleep(0.001)
        return result

    def snapshot(self) -> s.RunSnapshot:
        return self._snapshot(self._require())

    def pause(self) -> s.RunSnapshot:
        record = self._require(live=True)
        if record.run.snapshot.state is RunState.PAUSED:
            raise WrongState(f"run {record.id} is already paused")
        self._command(record, "pause")
        return self._snapshot(record)

    def resume(self) -> s.RunSnapshot:
        record = self._require(live=True)
        if record.run.snapshot.state is not RunState.PAUSED:
            raise WrongState(f"run {record.id} is not paused")
        self._command(record, "resume")
        return self._snapshot(record)

    def stop(self) -> s.RunSnapshot:
        record = self._require(live=True)
        self._end(record, stopped=True)
        return self._snapshot(record)

    def set_speed(self, speed: Speed) -> s.RunSnapshot:
        record = self._require(live=True)
        self._command(record, "set_speed", None if speed == "max" else float(speed))
        record.speed = speed
        return self._snapshot(record)

    def add_anomaly(self, request: s.AnomalyRequest) -> s.AnomalyPlaced:
        record = self._require(live=True)
        grid, doorways = self._grid(record.scenario.map)
        kind = request.type.value
        if kind == "flip":
            if request.cell or request.start or request.end:
                raise InvalidInput("cell: a flip takes no position", field="cell")
            where = placement.Placement((), "the robot is knocked over where it stands")
            return self._add(record, AnomalyEntry("flip"), where, auto=False)
        if kind == "doorway":
            if request.start or request.end:
                raise InvalidInput("start: a door threshold takes one 'cell'", field="start")
            if request.cell is None:
                return self._remember(record, self._command(record, "place_on_route", "doorway"))
            where = placement.doorway_at(grid, doorways, request.cell)
            clicked = (int(request.cell[0]), int(request.cell[1]))
            return self._add(record, AnomalyEntry("doorway", (clicked,)), where, auto=False)
        if request.cell is not None:
            raise InvalidInput("cell: a cable takes 'start' and 'end'", field="cell")
        if (request.start is None) != (request.end is None):
            missing = "end" if request.end is None else "start"
            raise InvalidInput(f"{missing}: a cable needs both 'start' and 'end'", field=missing)
        if request.start is None:
            return self._remember(record, self._command(record, "place_on_route", "cable"))
        where = placement.cable_between(grid, request.start, request.end)
        return self._add(record, AnomalyEntry("cable", where.cells), where, auto=False)

    def _add(
        self, record: _RunRecord, entry: AnomalyEntry, where: placement.Placement, *, auto: bool
    ) -> s.AnomalyPlaced:
        try:
            sim_id = self._command(record, "add_anomaly", entry)
        except ValueError as exc:  # the simulator refused it and changed nothing
            field_name = {"doorway": "cell", "cable": "start", "flip": "type"}[entry.type]
            raise InvalidInput(f"{field_name}: {exc}", field=field_name) from None
        return self._remember(record, _placed(sim_id, entry.type, where, auto))

    def _remember(self, record: _RunRecord, placed: s.AnomalyPlaced) -> s.AnomalyPlaced:
        record.placed[placed.id] = placed
        record.placed_at[placed.id] = record.run.snapshot.sim_time
        return placed

    def inject_detection(self, request: s.DetectionRequest) -> s.DetectionAccepted:
        record = self._require(live=True)
        causes = [row.cause for row in self.fmea()]
        if request.cause not in causes:
            raise InvalidInput(
                f"cause: unknown cause {request.cause!r} (known: {', '.join(causes)})",
                field="cause",
            )
        grid, _ = self._grid(record.scenario.map)
        cells = [placement.check_cell(grid, c, "cells") for c in request.cells or []]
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
        record = self._require()
        return [_intervention(i) for i in _interventions_now(record)]

    def acknowledge(self, intervention_id: str) -> s.InterventionInfo:
        record = self._require()
        match = next(
            (i for i in _interventions_now(record) if str(i.get("id")) == intervention_id), None
        )
        if match is None:
            raise NotFound(
                f"intervention_id: no intervention {intervention_id!r} in run {record.id}",
                field="intervention_id",
            )
        if _acked(match):
            raise WrongState(f"intervention {intervention_id} is already acknowledged")
        if record.run.finished:
            raise WrongState(f"run {record.id} has ended; nothing to acknowledge")
        result = self._command(record, "ack", match.get("id"))
        if isinstance(result, dict):
            return _intervention(result)
        updated = dict(match, acked_at=record.run.snapshot.sim_time)
        return _intervention(updated)

    def tree(self) -> s.TreeInfo:
        record = self._require()
        snap = record.run.snapshot
        shape = self._tree_shape(record)
        if shape is None:
            return s.TreeInfo(tree=snap.active_tree or "", nodes=[])
        statuses = [status for _, status in snap.nodes]
        nodes = [
            s.TreeNode(id=i, name=n, type=t, status=st, parent=p)  # type: ignore[arg-type]
            for i, n, t, p, st in zip(
                shape.ids, shape.names, shape.types, shape.parents, statuses, strict=False
            )
        ]
        return s.TreeInfo(tree=shape.name, nodes=_preorder(nodes))

    def _tree_shape(self, record: _RunRecord) -> _TreeShape | None:
        """The active tree's shape, asked of the owner thread once per tree and cached."""
        snap = record.run.snapshot
        if not snap.active_tree or not snap.nodes:
            return None
        key = (snap.active_tree, len(snap.nodes))
        shape = record.tree_shapes.get(key)
        if shape is None and not record.run.finished:
            try:
                shape = self._command(record, "tree_shape")
            except WrongState:
                return None
            if shape is not None:
                record.tree_shapes[(shape.name, len(shape.ids))] = shape
        if shape is None or (shape.name, len(shape.ids)) != key:
            return None
        return shape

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
            "data": _plain(data),
        }

    def snapshot_message(self) -> dict[str, Any] | None:
        record = self._current
        if record is None:
            return None
        # The objects themselves, compared by identity (ids of freed objects get reused).
        key = (record, record.run.snapshot, record.tap.extras, record.stopped)
        cached = self._snapshot_cache
        if cached is not None and all(a is b for a, b in zip(cached[0], key, strict=True)):
            return cached[1]
        message = self._snapshot(record).model_dump(mode="json")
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
            x, y = grid.cell_to_world(grid.dock)
            return SceneFrame(
                grid=grid,
                run_id=None,
                state="idle",
                detail=None,
                sim_time=0.0,
                coverage=0.0,
                pose=(x, y, 0.0),
            )
        snap = record.run.snapshot
        extras = _extras(record)
        shape = record.tree_shapes.get((snap.active_tree or "", len(snap.nodes)))
        return SceneFrame(
            grid=record.run.grid,
            run_id=record.id,
            state=str(self._state(record)),
            detail=snap.detail or None,
            sim_time=snap.sim_time,
            coverage=snap.coverage,
            pose=snap.pose,
            cleaned=extras.cleaned,
            path=extras.route_ahead,
            body_wxyz=extras.body_wxyz,
            body_z=extras.body_z,
            thresholds=extras.thresholds,
            cables=extras.cables,
            tree_name=snap.active_tree or "",
            tree=_tree_lines(shape, snap.nodes),
            real_time_factor=extras.real_time_factor,
        )

    # -- conversions -------------------------------------------------------------------------
    def _state(self, record: _RunRecord) -> s.ApiRunState:
        state = record.run.snapshot.state
        if record.stopped and state is RunState.ERROR:
            return s.STOPPED
        return state

    def _snapshot(self, record: _RunRecord) -> s.RunSnapshot:
        run, snap, extras = record.run, record.run.snapshot, _extras(record)
        x, y, yaw = snap.pose
        grid = run.grid
        detail = _detail(snap.detail, extras.interventions, record.stopped)
        return s.RunSnapshot(
            id=record.id,
            map=record.scenario.map,
            map_name=record.run.grid.name,
            state=self._state(record),
            detail=detail,
            sim_time=snap.sim_time,
            wall_time=snap.wall_time,
            coverage=snap.coverage,
            cleaned_cells=snap.cleaned_cells,
            reachable_cells=snap.reachable_cells,
            pose=s.Pose(x=x, y=y, yaw=yaw, cell=grid.world_to_cell(x, y), tilt=snap.tilt),
            speed=record.speed,
            real_time_factor=extras.real_time_factor,
            active_tree=snap.active_tree or "",
            anomalies=_anomalies(snap.anomalies, record),
            pending_interventions=[_intervention(i) for i in extras.interventions if not _acked(i)],
            recoveries=[_recovery(i, r) for i, r in enumerate(extras.recoveries)],
            cleaned=sorted(extras.cleaned),
            route_ahead=list(extras.route_ahead),
        )

    def _summary(self, record: _RunRecord) -> s.RunSummary:
        snap = record.run.snapshot
        extras = _extras(record)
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
            state=self._state(record),
            detail=_detail(snap.detail, extras.interventions, record.stopped),
            started_at=record.started_at,
            ended_at=ended,
            sim_time=snap.sim_time,
            coverage=snap.coverage,
            recoveries=len(extras.recoveries),
            interventions=len(extras.interventions),
        )


# ---------------------------------------------------------------------------------------------
# Owner-thread commands
# ---------------------------------------------------------------------------------------------


def _place_on_route_command(run: Run, service: RunService) -> Callable[[str], s.AnomalyPlaced]:
    """A command: choose cells on the route ahead and add the anomaly, in one owner-thread step
    (so the route it was chosen on is the route the robot is following)."""

    def place(kind: str) -> s.AnomalyPlaced:
        grid, doorways = service._grid(run.scenario.map)
        if kind == "doorway":
            route = _route_ahead(run, limit=None)  # the next doorway, however far along
            where = placement.next_doorway(grid, doorways, route)
            door_cell = next(c for c in route if c in where.cells)
            entry = AnomalyEntry("doorway", (door_cell,))
        else:
            route = _route_ahead(run)
            where = placement.cable_ahead(grid, route, robot_cell=route[0])
            entry = AnomalyEntry("cable", where.cells)
        try:
            sim_id = run.add_anomaly(entry)
        except ValueError as exc:
            field_name = "cell" if kind == "doorway" else "start"
            raise InvalidInput(f"{field_name}: {exc}", field=field_name) from None
        return _placed(sim_id, kind, where, auto=True)

    return place


def _tree_shape(run: Run) -> _TreeShape | None:
    root = run.executor.active_root
    name = run.executor.active_tree_name
    if root is None or name is None:
        return None
    nodes = list(root.iterate())
    ids = {id(node): f"n{index}" for index, node in enumerate(nodes)}
    return _TreeShape(
        name=name,
        ids=tuple(ids[id(n)] for n in nodes),
        names=tuple(n.name for n in nodes),
        types=tuple(type(n).__name__ for n in nodes),
        parents=tuple(ids.get(id(n.parent)) if n.parent is not None else None for n in nodes),
    )


# ---------------------------------------------------------------------------------------------
# Conversions (pure)
# ---------------------------------------------------------------------------------------------


def _extras(record: _RunRecord) -> _Extras:
    if record.run.finished:
        record.tap.finalise(record.run)
    return record.tap.extras


def _map_info(grid: GridMap, doorways: list[Doorway], *, source: str) -> s.MapInfo:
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


def _read_fmea(settings: Settings) -> list[s.FmeaRow]:
    from app.pipeline.recovery.fmea import FmeaError, FmeaTable

    try:
        data = json.loads(settings.fmea_path.read_text())
        # Tree names are checked by the run that loads the table; here it is listed only.
        table = FmeaTable.from_dict(data, known_trees=_trees_named_in(data))
    except (OSError, ValueError, FmeaError) as exc:
        log.warning("FMEA table %s unreadable: %s", settings.fmea_path, exc)
        return []
    return [s.FmeaRow.model_validate(row.to_dict()) for row in table]


def _trees_named_in(data: Any) -> set[str]:
    rows = data.get("rows", []) if isinstance(data, dict) else []
    return {
        str(r["solution"]["tree"])
        for r in rows
        if isinstance(r, dict) and isinstance(r.get("solution"), dict) and "tree" in r["solution"]
    }


def _placed(sim_id: int, kind: str, where: placement.Placement, auto: bool) -> s.AnomalyPlaced:
    return s.AnomalyPlaced(
        id=sim_id,
        type=s.AnomalyType(kind),
        cells=list(where.cells),
        auto_placed=auto,
        reason=where.reason,
    )


def _anomalies(summaries: tuple[dict[str, Any], ...], record: _RunRecord) -> list[s.AnomalyInfo]:
    """The run's anomalies, as its snapshot lists them (a command publishes a snapshot before
    its answer, so one the API just placed is always there)."""
    return [_anomaly(a, record) for a in summaries]


def _anomaly(summary: dict[str, Any], record: _RunRecord) -> s.AnomalyInfo:
    sim_id = int(summary["id"])
    placed = record.placed.get(sim_id)
    # The API's answer has the whole doorway; the run keeps the one cell it was given.
    cells = placed.cells if placed is not None else [tuple(c) for c in summary.get("cells", [])]
    return s.AnomalyInfo(
        id=sim_id,
        type=summary["type"],
        cells=cells,
        added_at=record.placed_at.get(sim_id, float(summary.get("added_at", 0.0))),
        auto_placed=placed.auto_placed if placed is not None else False,
    )


def _as_dict(item: Any) -> dict[str, Any]:
    """A pipeline record (an object with to_dict, or already a dict) as a plain dict."""
    return dict(item.to_dict()) if hasattr(item, "to_dict") else dict(item)


def _interventions_now(record: _RunRecord) -> list[dict[str, Any]]:
    """Interventions as the run holds them now (a fresh copy: the tap may lag a tick)."""
    return [record.tap._stamped(_as_dict(i)) for i in list(record.run.interventions)]


def _acked(item: dict[str, Any]) -> bool:
    return item.get("acked_at") is not None or bool(item.get("acknowledged", False))


def _intervention(item: dict[str, Any]) -> s.InterventionInfo:
    """From the responder's Intervention.to_dict() (id, cause, message, raised_at, acked_at)."""
    return s.InterventionInfo(
        id=int(item.get("id", 0)),
        cause=str(item.get("cause", "")),
        message=str(item.get("message", "")),
        since=float(item.get("raised_at", 0.0)),
        since_wall=float(item.get("since_wall", 0.0)),
        acknowledged=_acked(item),
        acknowledged_at=item.get("acked_at"),
    )


def _recovery(index: int, item: dict[str, Any]) -> s.RecoveryInfo:
    """From the responder's ResponseRecord.to_dict() (id, cause, tree, started_at, ...)."""
    solution = item.get("solution")
    name = item.get("tree") or (solution.get("tree") if isinstance(solution, dict) else None)
    return s.RecoveryInfo(
        id=int(item.get("id", index + 1)),
        cause=str(item.get("cause", "")),
        solution=str(name or "manual"),
        started_at=float(item.get("started_at", 0.0)),
        ended_at=item.get("finished_at"),
        outcome=None if item.get("outcome") in (None, "running") else str(item["outcome"]),
    )


def _detail(detail: str, interventions: tuple[dict[str, Any], ...], stopped: bool) -> str | None:
    if stopped:
        return STOPPED_DETAIL
    if any(not _acked(i) for i in interventions):
        return "awaiting_intervention"
    return detail or None


def _tree_lines(
    shape: _TreeShape | None, nodes: tuple[tuple[str, str], ...]
) -> tuple[TreeLine, ...]:
    if shape is None or len(shape.ids) != len(nodes):
        return tuple(TreeLine(name, status, 0) for name, status in nodes)
    depth: dict[str, int] = {}
    parent_of = dict(zip(shape.ids, shape.parents, strict=True))

    def depth_of(node_id: str) -> int:
        if node_id not in depth:
            parent = parent_of[node_id]
            depth[node_id] = 0 if parent is None else depth_of(parent) + 1
        return depth[node_id]

    lines = [
        s.TreeNode(id=i, name=n, type="", status=st, parent=p)  # type: ignore[arg-type]
        for i, n, p, (_, st) in zip(shape.ids, shape.names, shape.parents, nodes, strict=True)
    ]
    return tuple(TreeLine(node.name, node.status, depth_of(node.id)) for node in _preorder(lines))


def _preorder(nodes: list[s.TreeNode]) -> list[s.TreeNode]:
    """Nodes arrive children-first (py_trees iterate order); list them root-first for people."""
    children: dict[str | None, list[s.TreeNode]] = {}
    for node in nodes:
        children.setdefault(node.parent, []).append(node)
    out: list[s.TreeNode] = []

    def visit(node: s.TreeNode) -> None:
        out.append(node)
        for child in children.get(node.id, []):
            visit(child)

    for root in children.get(None, []):
        visit(root)
    return out


def _plain(value: Any) -> Any:
    """JSON-safe copy of event data (enums to their values, non-finite floats to None)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, str | int | float | bool) or value is None:
        return value
    return str(getattr(value, "value", value))
