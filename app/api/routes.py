"""REST routes: each validates its input, calls one method of the run service, returns a schema.

Handlers are plain `def` functions: FastAPI runs them in its thread pool, where blocking on the
run owner's answer (a future) or on the history's file does not stall the event loop that
serves the websockets. The few that only read the current snapshot, taking no lock, are
`async def` and answer on the loop, without the hop to a thread and back. Each route lists in
OpenAPI every 4xx it can answer, the request guards' (app.api.security) too.
"""

from __future__ import annotations

import importlib.metadata
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Query, Request, Response
from fastapi.responses import FileResponse

from app.api import schemas as s
from app.api.deps import ServiceDep, SettingsDep
from app.api.security import is_loopback
from app.eval.catalog import MEDIA_TYPES

router = APIRouter(prefix="/api")

_ERRORS = {
    400: "The Host header is not a name this server serves",
    401: "Missing or wrong API token (only when the server has one: VACUUM_API_TOKEN)",
    403: "Cross-site request: its Origin is not this server's",
    404: "Unknown id",
    409: "Not possible in the run's current state",
    413: "Request body larger than VACUUM_MAX_BODY_BYTES",
    415: "Request body that is not application/json",
    422: "Invalid input; `field` names the culprit",
}
"""Every 4xx the API answers; the bodies all have the ErrorBody shape."""

MAX_RUNS_PAGE = 1000
"""Runs per page of GET /api/runs at most, and when no limit is given."""
MAX_EVENTS_PAGE = 5000
MAX_POSITION = 2**62
"""Largest offset or seq a client may page from (SQLite's integers are 64-bit)."""
_TOTAL_COUNT = {"description": "How many runs the history holds", "schema": {"type": "integer"}}


def _version() -> str:
    try:
        return importlib.metadata.version("vacuum-recovery")
    except importlib.metadata.PackageNotFoundError:
        return "0+unknown"


def _errors(*codes: int, write: bool = False, public: bool = False) -> dict:
    """OpenAPI `responses` for a route: `codes`, the Host check's 400, the token's 401 (unless
    `public`), and for a `write` (a mutating method) the Origin, size and JSON checks'."""
    every = {400, *codes}
    if not public:
        every.add(401)
    if write:
        every |= {403, 413, 415}
    return {
        code: {
            "model": s.ValidationErrorBody if code == 422 else s.ErrorBody,
            "description": _ERRORS[code],
        }
        for code in sorted(every)
    }


@router.get("/health", response_model=s.Health, tags=["meta"], responses=_errors(public=True))
async def health(request: Request, service: ServiceDep, settings: SettingsDep) -> s.Health:
    view = getattr(request.app.state, "view", None)
    run_id, state = service.current_state()
    return s.Health(
        version=_version(),
        map=service.default_map_name,
        viser_port=view.port if view is not None else None,
        viser_loopback=is_loopback(settings.viser_host),
        auth=settings.api_token is not None,
        run_id=run_id,
        state=state,
    )


@router.get("/maps", response_model=list[s.MapInfo], tags=["maps"], responses=_errors())
def maps(service: ServiceDep) -> list[s.MapInfo]:
    return service.maps()


@router.get("/fmea", response_model=list[s.FmeaRow], tags=["meta"], responses=_errors())
async def fmea(service: ServiceDep) -> list[s.FmeaRow]:
    return service.fmea_edits.rows()


# The FMEA bodies are checked by the FMEA parser, not pydantic, so that every error names the
# row (index and cause) and the field; the schemas below only document them.
_TABLE_BODY = {"type": "array", "items": {"$ref": "#/components/schemas/FmeaRow"}}
_ROW_BODY = {
    **s.FmeaRow.model_json_schema(ref_template="#/components/schemas/{model}"),
    "title": "FmeaRowPatch",
    "description": "Fields of the row to change; each given replaces the row's (a solution or "
    "a severity whole). `cause`, if given, must be the row's own: renaming is a PUT.",
    "additionalProperties": False,
}
_ROW_BODY.pop("required")  # any of the fields
_ROW_BODY.pop("$defs", None)  # FmeaSolution and FmeaSeverity are components already (FmeaRow)


def _json_body(schema: dict) -> dict:
    return {"requestBody": {"required": True, "content": {"application/json": {"schema": schema}}}}


@router.put(
    "/fmea",
    response_model=list[s.FmeaRow],
    tags=["meta"],
    responses=_errors(409, 422, write=True),
    openapi_extra=_json_body(_TABLE_BODY),
)
def replace_fmea(rows: Annotated[list[Any], Body()], service: ServiceDep) -> list[s.FmeaRow]:
    """Replace the FMEA table (its rows, as GET lists them). It is kept in the run history
    and answers the live run's detections from its next tick on; each row that changed is an
    `fmea_changed` event of the live run."""
    return service.fmea_edits.replace(rows)


@router.delete(
    "/fmea", response_model=list[s.FmeaRow], tags=["meta"], responses=_errors(409, write=True)
)
def reset_fmea(service: ServiceDep) -> list[s.FmeaRow]:
    """Forget the edits: the server's FMEA file (VACUUM_FMEA_PATH) is the table again."""
    return service.fmea_edits.reset()


@router.patch(
    "/fmea/{cause}",
    response_model=s.FmeaRow,
    tags=["meta"],
    responses=_errors(404, 409, 422, write=True),
    openapi_extra=_json_body(_ROW_BODY),
)
def patch_fmea(
    cause: str, patch: Annotated[dict[str, Any], Body()], service: ServiceDep
) -> s.FmeaRow:
    """Change fields of one row (its solution, say); applied and kept as PUT is."""
    return service.fmea_edits.patch(cause, patch)


@router.get(
    "/recovery-trees", response_model=list[s.RecoveryTreeInfo], tags=["meta"], responses=_errors()
)
def recovery_trees(service: ServiceDep) -> list[s.RecoveryTreeInfo]:
    """The behaviour trees an FMEA row's solution may name."""
    return service.fmea_edits.trees()


@router.get(
    "/anomaly-kinds",
    response_model=list[s.AnomalyKindInfo],
    tags=["meta"],
    responses=_errors(),
)
def anomaly_kinds(service: ServiceDep) -> list[s.AnomalyKindInfo]:
    """Every anomaly kind the server knows, and how each is placed."""
    return service.anomaly_kinds()


# -- runs ------------------------------------------------------------------------------------
@router.post(
    "/runs",
    response_model=s.RunSummary,
    status_code=201,
    tags=["runs"],
    responses=_errors(422, write=True),
)
def start_run(body: s.RunRequest, service: ServiceDep) -> s.RunSummary:
    """Start a run; a run still active is stopped first (and listed as stopped)."""
    return service.start_run(body)


@router.get(
    "/runs",
    response_model=list[s.RunSummary],
    tags=["runs"],
    responses={200: {"headers": {"X-Total-Count": _TOTAL_COUNT}}, **_errors(422)},
)
def list_runs(
    response: Response,
    service: ServiceDep,
    limit: Annotated[int, Query(ge=1, le=MAX_RUNS_PAGE)] = MAX_RUNS_PAGE,
    offset: Annotated[int, Query(ge=0, le=MAX_POSITION)] = 0,
    order: Literal["oldest", "newest"] = "oldest",
) -> list[s.RunSummary]:
    """The run history, across restarts: one page, oldest first unless `order=newest`; the
    `X-Total-Count` header says how many runs there are in all."""
    runs, total = service.list_runs(limit=limit, offset=offset, newest_first=order == "newest")
    response.headers["X-Total-Count"] = str(total)
    return runs


# Declared before /runs/{run_id} so "current" is never taken for an id.
@router.get(
    "/runs/current", response_model=s.RunSnapshot, tags=["current run"], responses=_errors(409)
)
async def current_run(service: ServiceDep) -> s.RunSnapshot:
    return service.snapshot()


@router.get(
    "/runs/{run_id}", response_model=s.RunDetail, tags=["runs"], responses=_errors(404, 422)
)
def get_run(run_id: str, service: ServiceDep) -> s.RunDetail:
    """One run of the history: its summary, scenario, result and how many events it has."""
    return service.get_run(run_id)


@router.get(
    "/runs/{run_id}/events",
    response_model=list[s.StoredEvent],
    tags=["runs"],
    responses=_errors(404, 422),
)
def run_events(
    run_id: str,
    service: ServiceDep,
    after_seq: Annotated[int, Query(ge=0, le=MAX_POSITION)] = 0,
    limit: Annotated[int, Query(ge=1, le=MAX_EVENTS_PAGE)] = 500,
) -> list[s.StoredEvent]:
    """A run's events with seq above `after_seq`, oldest first: page on with the last seq."""
    return service.run_events(run_id, after_seq=after_seq, limit=limit)


@router.post(
    "/runs/current/pause",
    response_model=s.RunSnapshot,
    tags=["current run"],
    responses=_errors(409, write=True),
)
def pause(service: ServiceDep) -> s.RunSnapshot:
    return service.pause()


@router.post(
    "/runs/current/resume",
    response_model=s.RunSnapshot,
    tags=["current run"],
    responses=_errors(409, write=True),
)
def resume(service: ServiceDep) -> s.RunSnapshot:
    return service.resume()


@router.post(
    "/runs/current/stop",
    response_model=s.RunSnapshot,
    tags=["current run"],
    responses=_errors(409, write=True),
)
def stop(service: ServiceDep) -> s.RunSnapshot:
    return service.stop()


@router.put(
    "/runs/current/speed",
    response_model=s.RunSnapshot,
    tags=["current run"],
    responses=_errors(409, 422, write=True),
)
def set_speed(body: s.SpeedRequest, service: ServiceDep) -> s.RunSnapshot:
    return service.set_speed(body.speed)


@router.post(
    "/runs/current/anomalies",
    response_model=s.AnomalyPlaced,
    status_code=201,
    tags=["current run"],
    responses=_errors(409, 422, write=True),
)
def add_anomaly(body: s.AnomalyRequest, service: ServiceDep) -> s.AnomalyPlaced:
    """Place an anomaly; with only its type it goes where the robot will meet it soon."""
    return service.add_anomaly(body)


@router.post(
    "/runs/current/detections",
    response_model=s.DetectionAccepted,
    status_code=202,
    tags=["current run"],
    responses=_errors(409, 422, write=True),
)
def inject_detection(body: s.DetectionRequest, service: ServiceDep) -> s.DetectionAccepted:
    """Inject a detection where a detector's output would enter (fake-detection publisher)."""
    return service.inject_detection(body)


@router.get(
    "/runs/current/interventions",
    response_model=list[s.InterventionInfo],
    tags=["current run"],
    responses=_errors(409),
)
async def interventions(service: ServiceDep) -> list[s.InterventionInfo]:
    return service.interventions()


@router.get(
    "/runs/current/tree", response_model=s.TreeInfo, tags=["current run"], responses=_errors(409)
)
async def tree(service: ServiceDep) -> s.TreeInfo:
    return service.tree()


@router.post(
    "/interventions/{intervention_id}/ack",
    response_model=s.InterventionInfo,
    tags=["current run"],
    responses=_errors(404, 409, 422, write=True),
)
def acknowledge(intervention_id: str, service: ServiceDep) -> s.InterventionInfo:
    """Acknowledge a manual-intervention request (the person has, e.g., set the robot upright)."""
    return service.acknowledge(intervention_id)


# -- evaluations (python -m app eval) --------------------------------------------------------
@router.get(
    "/evaluations", response_model=list[s.EvaluationInfo], tags=["evaluations"], responses=_errors()
)
def list_evaluations(service: ServiceDep) -> list[s.EvaluationInfo]:
    """The evaluations in the data folder (`VACUUM_DATA_DIR`), newest first."""
    return service.evaluations()


@router.get(
    "/evaluations/{name}",
    response_model=s.EvaluationDetail,
    tags=["evaluations"],
    responses=_errors(404, 409, 422),
)
def get_evaluation(name: str, service: ServiceDep) -> s.EvaluationDetail:
    """An evaluation's rows (its results.json)."""
    return service.evaluation(name)


@router.get(
    "/evaluations/{name}/files/{path:path}",
    tags=["evaluations"],
    response_class=FileResponse,
    responses={
        200: {
            "description": "The file",
            "content": {media.split(";")[0]: {} for media in MEDIA_TYPES.values()},
        },
        **_errors(404, 422),
    },
)
def evaluation_file(name: str, path: str, service: ServiceDep) -> FileResponse:
    """One of an evaluation's files: tables.md, results.json, results.csv, summary.png,
    runs/ROW.png or scenarios/ROW.json."""
    found = service.evaluation_file(name, path)
    return FileResponse(found, media_type=MEDIA_TYPES.get(found.suffix, "application/octet-stream"))


@router.post(
    "/evaluations/{name}/rows/{row}/run",
    response_model=s.RunSummary,
    status_code=201,
    tags=["evaluations"],
    responses=_errors(404, 422, write=True),
)
def rerun_evaluation_row(
    name: str, row: str, service: ServiceDep, body: s.RowRunRequest | None = None
) -> s.RunSummary:
    """Run an evaluation's row again, live (its scenario file, anomalies included); a run
    still active is stopped first."""
    return service.start_evaluation_row(name, row, body.speed if body is not None else None)
