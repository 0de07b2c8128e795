"""API errors: one exception per HTTP status the contract names, and their JSON handlers.

The service raises these; the app turns them into `{"detail": "...", "field": "..."}` answers.
Request bodies that pydantic rejects get the same shape (422), with `field` naming the first bad
field, and so do Starlette's own refusals (404 for an unknown path, 405 for a wrong method) and
a server fault (500), so a client always finds a sentence in `detail` and the culprit in
`field`. No answer repeats more than a short prefix of what the client sent.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

MAX_LISTED = 20
"""Validation errors listed in one answer (a list of 10,000 bad cells makes 10,000)."""

FIELD_CHARS = 64
"""Longest field name an answer repeats (a client may send a 1 MB key)."""
MESSAGE_CHARS = 200
"""Longest validation message an answer repeats."""


class ApiError(Exception):
    """An error the client can act on; `status` is the HTTP status code."""

    status = 400

    def __init__(self, detail: str, *, field: str | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        self.field = field


class InvalidInput(ApiError):
    """The request is well-formed JSON but names something impossible (a cell in a wall)."""

    status = 422


class WrongState(ApiError):
    """The request does not fit the run's state (no active run, already acknowledged)."""

    status = 409


class NotFound(ApiError):
    """An unknown run or intervention id."""

    status = 404


def _field_of(loc: tuple[str | int, ...]) -> str:
    """The request field an error is about: loc is ("body", "cell", 0) or ("path", "run_id");
    pydantic adds union members ("constrained-float") after the field, which callers never
    wrote, so only the field itself (and list indices) are kept."""
    parts = list(loc[1:]) if loc and loc[0] in ("body", "path", "query") else list(loc)
    if not parts:
        return "body"
    kept = [str(parts[0])[:FIELD_CHARS]]
    kept += [str(p) for p in parts[1:] if isinstance(p, int)]
    return ".".join(kept)


def error_body(detail: str, field: str | None = None) -> dict[str, str | None]:
    """The one shape of every error answer."""
    return {"detail": detail, "field": field}


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(_: Request, exc: ApiError) -> JSONResponse:
        return JSONResponse(error_body(exc.detail, exc.field), status_code=exc.status)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else "request refused"
        return JSONResponse(
            error_body(detail, getattr(exc, "field", None)),
            status_code=exc.status_code,
            headers=exc.headers,
        )

    @app.exception_handler(Exception)
    async def _server_fault(_: Request, exc: Exception) -> JSONResponse:
        # Starlette re-raises after this answer, so the server logs the traceback once.
        return JSONResponse(
            error_body("internal server error; the server log has the details"),
            status_code=500,
        )

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = exc.errors()
        if not errors:
            return JSONResponse({"detail": "invalid request", "field": None}, status_code=422)
        field = _field_of(tuple(errors[0].get("loc", ())))
        # A union (1..50 or "max") fails once per member: say all of them, joined by "or".
        same = [e for e in errors if _field_of(tuple(e.get("loc", ()))) == field]
        reasons = list(
            dict.fromkeys(str(e.get("msg", "invalid value"))[:MESSAGE_CHARS] for e in same)
        )
        message = f"{field}: {' or '.join(reasons)}"
        others = len(errors) - len(same)
        if others:
            message += f" (and {others} more errors)"
        # Keep pydantic's list too: it is what OpenAPI clients expect under 422.
        listed = [
            {
                "loc": [
                    p if isinstance(p, int) else str(p)[:FIELD_CHARS] for p in e.get("loc", ())
                ],
                "msg": str(e.get("msg", ""))[:MESSAGE_CHARS],
                "type": str(e.get("type", "")),
            }
            for e in errors[:MAX_LISTED]
        ]
        return JSONResponse({"detail": message, "field": field, "errors": listed}, status_code=422)
