"""Request and response bodies of the REST API and the websocket (pydantic models).

These models are the API's contract: every JSON key the dashboard, the tests and
outside clients rely on is declared here once, and OpenAPI (/docs) is generated from them.
Cells are `[row, col]` pairs with row 0 at the top of the map; poses are world metres.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, WithJsonSchema

from app.config import MAX_SPEED, MIN_SPEED
from app.maps import MAX_MAP_NAME_CHARS
from app.runtime import RunState

CellModel = Annotated[
    tuple[int, int],
    # A pair of integers said without `prefixItems`, which not every OpenAPI tool reads right
    # (schemathesis sometimes turns it into a draft-4 tuple and rejects its own result).
    WithJsonSchema({"type": "array", "items": {"type": "integer"}, "minItems": 2, "maxItems": 2}),
]
"""A grid cell as [row, col]."""

SpeedValue = Annotated[float, Field(ge=MIN_SPEED, le=MAX_SPEED)] | Literal["max"]

NAME_CHARS = 64
"""Longest name a request may give where a kind, a cause or a planner belongs."""
MAX_SEED = 2**32 - 1
"""Seeds are unsigned 32-bit (the simulator's generator refuses negative ones)."""
MAX_REQUEST_CELLS = 64
"""Most cells a fake detection may point at."""


STOPPED = "stopped"
"""The one state the API adds to `app.runtime.RunState`: a person ended the run (stop, or a new
run started over it). The run itself records that as error with detail "stopped by command";
the API tells it apart so a run list shows who ended what."""

INTERRUPTED = "interrupted"
"""The state of a run in the history that was still going when its server died (a crash, a
kill -9): its events are kept up to the last commit."""

ApiRunState = RunState | Literal["stopped", "interrupted"]
"""A run's state as the API reports it: the run's own states (idle, cleaning, paused,
returning, docked, error; recovering and awaiting_intervention are details), "stopped", or, in
the history, "interrupted"."""


class ErrorBody(BaseModel):
    """Every error answer: a sentence for people, the field at fault for programs."""

    detail: str
    field: str | None = None


class ValidationIssue(BaseModel):
    loc: list[str | int]
    msg: str
    type: str


class ValidationErrorBody(ErrorBody):
    """A 422: the ErrorBody, and for a body pydantic rejected, its first errors as pydantic
    lists them."""

    errors: list[ValidationIssue] = []


class Health(BaseModel):
    status: Literal["ok"] = "ok"
    version: str
    map: str
    """The default map's name, as /api/maps lists it."""
    viser_port: int | None
    """The port viser really listens on (it moves to the next one when the asked one is busy)."""
    viser_loopback: bool
    """Viser listens on a loopback address only: a browser on another machine cannot show it."""
    auth: bool
    """The API needs `Authorization: Bearer <token>` (VACUUM_API_TOKEN is set)."""
    run_id: str | None
    state: str | None


class DoorwayInfo(BaseModel):
    cells: list[CellModel]
    passage: Literal["vertical", "horizontal"]


class MapInfo(BaseModel):
    """A map as the dashboard draws it."""

    name: str
    """What runs name it by (RunRequest.map, RunSnapshot.map_name)."""
    source: str
    """What the server loaded it from: a bundled map's name or a file path."""
    rows: int
    cols: int
    reachable_cells: int
    unreachable_cells: int
    cell_size: float
    """Cell side, metres."""
    dock: CellModel
    doorway_cells: list[CellModel]
    doorways: list[DoorwayInfo]
    grid: list[str]
    """One string per row: '#' obstacle, '.' reachable floor, 'x' free but unreachable."""


class RunRequest(BaseModel):
    """A scenario to run (the fields of a headless run)."""

    model_config = ConfigDict(extra="forbid")

    map: str | None = Field(None, max_length=MAX_MAP_NAME_CHARS)
    """A name from /api/maps, a bundled map name, or a path relative to the server's maps
    folder (`VACUUM_MAPS_DIR`); the default map when omitted."""
    seed: int = Field(0, ge=0, le=MAX_SEED)
    pipeline: bool = True
    """Run the detection + recovery pipeline; off gives the baseline that only cleans."""
    replan: bool = True
    """Replan the coverage route over what is still dirty after each recovery."""
    detection: Literal["oracle", "detectors"] = "oracle"
    """"oracle": the dissertation's fake detection, told where the anomalies are; "detectors":
    only the sensor detectors, reading the robot's senses."""
    planner: str | None = Field(None, max_length=NAME_CHARS)
    speed: SpeedValue | None = None
    """Multiple of real time, or "max"; the server's default when omitted."""


class SpeedRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    speed: SpeedValue


class Pose(BaseModel):
    x: float
    y: float
    yaw: float
    cell: CellModel
    tilt: float = 0.0
    """Angle between the robot's up axis and the world's, radians."""


class AnomalyInfo(BaseModel):
    id: int
    type: str
    """An anomaly kind's name (GET /api/anomaly-kinds)."""
    cells: list[CellModel]
    added_at: float
    """Sim time it was placed, seconds."""
    auto_placed: bool = False


class InterventionInfo(BaseModel):
    id: int
    cause: str
    message: str
    since: float
    """Sim time the request was raised, seconds."""
    since_wall: float
    """Unix time the request was raised."""
    acknowledged: bool
    acknowledged_at: float | None = None
    severity: FmeaSeverity | None = None
    """The FMEA severity of its cause: the pending list is ordered by it, most severe first."""


class RecoveryInfo(BaseModel):
    id: int
    cause: str
    solution: str
    """Recovery tree name, or "manual"."""
    started_at: float
    ended_at: float | None = None
    outcome: str | None = None
    """None while it runs; then e.g. "succeeded", "failed", "cancelled"."""


class TreeNode(BaseModel):
    id: str
    name: str
    type: str
    status: Literal["INVALID", "RUNNING", "SUCCESS", "FAILURE"]
    parent: str | None


class TreeInfo(BaseModel):
    tree: str
    """Name of the active tree (the coverage tree, or the recovery tree while recovering)."""
    nodes: list[TreeNode]


class RunSnapshot(BaseModel):
    """The current run as one consistent picture (taken by the owner thread after a tick)."""

    id: str
    map: str
    """The scenario's map as given (a bundled name or a path)."""
    map_name: str
    """The map's name as /api/maps lists it."""
    state: ApiRunState
    detail: str | None
    """recovering / awaiting_intervention, else None."""
    sim_time: float
    wall_time: float
    coverage: float
    """Cleaned fraction of the reachable cells, 0..1."""
    cleaned_cells: int
    reachable_cells: int
    blocked_cells: list[CellModel] = []
    """Cells the pipeline sensed as blocked (something there it cannot pass); not cleanable."""
    cleanable_coverage: float = 1.0
    """Cleaned fraction of the reachable cells less the blocked ones and those they cut off."""
    pose: Pose
    speed: float | Literal["max"]
    real_time_factor: float
    """Sim seconds per wall second over the last second."""
    active_tree: str
    anomalies: list[AnomalyInfo]
    pending_interventions: list[InterventionInfo]
    recoveries: list[RecoveryInfo]
    """The latest 50 recoveries, oldest first (`recoveries_total` counts them all; the run's
    result and its events have every one)."""
    recoveries_total: int = 0
    cleaned: list[CellModel]
    """Every cell cleaned so far (the dashboard shades them)."""
    route_ahead: list[CellModel]
    """The next cells of the planned route, robot's cell first (at most
    `app.runtime.snapshots.ROUTE_AHEAD_CELLS`)."""


class RunSummary(BaseModel):
    """A run in the run list (current or ended)."""

    id: str
    map: str
    """The scenario's map as given (a bundled name or a path)."""
    map_name: str
    """The map's name as /api/maps lists it."""
    seed: int
    pipeline: bool
    replan: bool
    planner: str
    speed: float | Literal["max"]
    state: ApiRunState
    detail: str | None
    started_at: float
    """Unix time."""
    ended_at: float | None
    sim_time: float
    coverage: float
    recoveries: int
    interventions: int


class RunDetail(RunSummary):
    """One run as the history keeps it: its summary, what it ran and how it ended."""

    scenario: dict[str, Any]
    """The scenario the run was built from (the format of `python -m app run --scenario`)."""
    result: dict[str, Any] | None
    """The run's result (as `python -m app run --json` prints it) once it has ended; None while
    it goes and for an interrupted run."""
    events: int
    """Events stored so far (GET /api/runs/{id}/events); the current run's lag up to a second."""
    events_dropped: int
    """Events the history lost because its write queue was full (their seq numbers are gaps)."""


class StoredEvent(BaseModel):
    """One event of a run as the history keeps it: the websocket's message plus its `seq`."""

    seq: int
    """1, 2, ... within the run, in publishing order."""
    type: str
    run_id: str
    sim_time: float
    wall_time: float
    data: dict[str, Any]


class AnomalyKindInfo(BaseModel):
    """An anomaly kind, as the dashboard builds its tool from it."""

    name: str
    """The kind's one name: the `type` of requests, snapshots and scenarios."""
    label: str
    placement: Literal["cell", "straight_run", "none"]
    """How it is placed: one cell (`cell`), both ends of a straight run (`start`, `end`), or
    no position."""
    cells_from: Literal["doorway_cells", "reachable"] | None
    """Which cells the dashboard offers while placing it (the map's doorway cells, any
    reachable floor cell) or None."""
    max_cells: int
    auto_place: bool
    """Whether the server can choose where (a request with only the type)."""
    cause: str
    """The FMEA cause its detection raises."""
    colour: str
    description: str


class AnomalyRequest(BaseModel):
    """An anomaly to place in the current run.

    - doorway: a raised threshold across the doorway holding `cell`;
    - cable: a cable along the straight run of cells from `start` to `end` (both included);
    - flip: a knock that tips the robot over, no position;
    - box: a heavy box the map does not show, on `cell`.

    Without a position the server places it where the robot will meet it soon.
    """

    model_config = ConfigDict(extra="forbid")

    type: str = Field(max_length=NAME_CHARS)
    """An anomaly kind's name (GET /api/anomaly-kinds)."""
    cell: CellModel | None = None
    start: CellModel | None = None
    end: CellModel | None = None


class AnomalyPlaced(BaseModel):
    id: int
    type: str
    cells: list[CellModel]
    auto_placed: bool
    """True when the server chose where (the request gave only the type)."""
    reason: str
    """Where and why, in words (e.g. "doorway on the route, 3 cells ahead at [4, 7]")."""


class DetectionRequest(BaseModel):
    """A fake detection (the dissertation's fake-detection publisher)."""

    model_config = ConfigDict(extra="forbid")

    cause: str = Field(max_length=NAME_CHARS)
    cells: list[CellModel] | None = Field(None, max_length=MAX_REQUEST_CELLS)
    """Cells the detection points at; the robot's cell when omitted."""


class DetectionAccepted(BaseModel):
    cause: str
    cells: list[CellModel]
    sim_time: float


class FmeaSolution(BaseModel):
    kind: Literal["bt", "manual"]
    tree: str | None = None
    message: str | None = None


class FmeaSeverity(BaseModel):
    kind: Literal["transient", "permanent"]
    level: Literal["info", "warning", "error"]


class FmeaRow(BaseModel):
    """One row of fmea.json, as the pipeline loaded it."""

    abnormal_skill: str
    affected_subsystem: str
    cause: str
    solution: FmeaSolution
    severity: FmeaSeverity | None = None


class RecoveryTreeInfo(BaseModel):
    """A behaviour tree an FMEA row's solution may name."""

    name: str
    responder: bool
    """Whether a responder plans its instructions; a row naming a tree without one asks a
    person instead ("No responder for solution ...")."""


class EventMessage(BaseModel):
    """One pipeline event on the websocket (`type` is the event kind, e.g. "detection")."""

    type: str
    run_id: str | None
    sim_time: float
    wall_time: float
    data: dict[str, Any]


class EvaluationInfo(BaseModel):
    """An evaluation (`python -m app eval`) found in the data folder."""

    name: str
    modified: float
    """Unix time its results were last written."""
    runs: int
    succeeded: int
    maps: list[str]
    detections: list[str]
    has_tables: bool
    has_summary: bool


class EvaluationDetail(BaseModel):
    """An evaluation's rows, as its results.json holds them."""

    name: str
    rows: list[dict[str, Any]]


class RowRunRequest(BaseModel):
    """How fast to run an evaluation's row again (the server's default when omitted)."""

    model_config = ConfigDict(extra="forbid")

    speed: SpeedValue | None = None
