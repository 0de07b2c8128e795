"""API errors: one exception per HTTP status the contract names, and their JSON handlers.

The service raises these; the app turns them into `{"detail": "...", "field": "..."}` answers.
Request bodies that pydantic rejects get the same shape (422), with `field` naming the first bad
field, so a client always finds a sentence in `detail` and the culprit in `field`.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse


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
    kept = [str(parts[0])]
    kept += [str(p) for p in parts[1:] if isinstance(p, int)]
    return ".".join(kept)


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(_: Request, exc: ApiError) -> JSONResponse:
        return JSONResponse({"detail": exc.detail, "field": exc.field}, status_code=exc.status)

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = exc.errors()
        if not errors:
            return JSONResponse({"detail": "invalid request", "field": None}, status_code=422)
        field = _field_of(tuple(errors[0].get("loc", ())))
        # A union (1..50 or "max") fails once per member: say all of them, joined by "or".
        same = [e for e in errors if _field_of(tuple(e.get("loc", ()))) == field]
        reasons = list(dict.fromkeys(str(e.get("msg", "invalid value")) for e in same))
        message = f"{field}: {' or '.join(reasons)}"
        others = len(errors) - len(same)
        if others:
            message += f" (and {others} more errors)"
        # Keep pydantic's list too: it is what OpenAPI clients expect under 422.
        listed = [
            {"loc": list(e.get("loc", ())), "msg": e.get("msg"), "type": e.get("type")}
            for e in errors
        ]
        return JSONResponse({"detail": message, "field": field, "errors": listed}, status_code=422)
