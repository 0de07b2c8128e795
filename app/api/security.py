"""Who may drive the server: served Host names, same-origin JSON writes, bounded bodies, a token.

A page on another site can make a browser send requests to a server on 127.0.0.1 (a form
post, a fetch in no-cors mode, a websocket, or a DNS name rebound to the loopback address).
Two ASGI middlewares stand in front of every route, the websocket included:

- `HostGuard` wraps Starlette's TrustedHostMiddleware: the Host header must be a name this
  server serves (the loopback names by default, the bind address otherwise, plus
  `VACUUM_ALLOWED_HOSTS`), which defeats DNS rebinding. Its refusals answer the API's error
  shape.
- `RequestGuard`: a mutating request (POST, PUT, PATCH, DELETE) and a websocket handshake that
  carry an Origin must carry the server's own; a mutating request with a body must send it as
  `application/json` (a cross-site form can only send form or text bodies) and at most
  `VACUUM_MAX_BODY_BYTES`; with `VACUUM_API_TOKEN` set, every request but the dashboard's page,
  its static assets and /api/health needs `Authorization: Bearer <token>` (the websocket may
  give it as `?token=`, since a browser cannot set headers on one), compared in constant time.

`exposure_problem` is the start-up rule: an address other than loopback is only served with a
token, and a wildcard address only with the names clients use.
"""

from __future__ import annotations

import dataclasses
import hmac
import ipaddress
from collections.abc import Awaitable, Callable
from typing import Any
from urllib.parse import parse_qs, urlsplit

from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.errors import error_body
from app.config import Settings
from app.quoting import quote

LOOPBACK_NAMES = ("localhost", "127.0.0.1", "[::1]")
WILDCARD_HOSTS = ("0.0.0.0", "::", "")
MUTATING = frozenset({"POST", "PUT", "PATCH", "DELETE"})
MIN_TOKEN_CHARS = 16
PUBLIC_API_PATHS = frozenset({"/api/health"})
"""API paths that need no token: the dashboard asks /api/health whether it needs one."""
API_PATHS = ("/api", "/docs", "/redoc", "/openapi.json")
"""Paths (and their subpaths) that are the API; every other path is the dashboard's files."""
_HOST_PASSED = "vacuum.host_checked"


def is_loopback(host: str) -> bool:
    name = host.strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def _as_host_header(host: str) -> str:
    name = host.lower()
    return f"[{name}]" if ":" in name and not name.startswith("[") else name


def served_hosts(settings: Settings) -> list[str]:
    """The Host names the server answers to."""
    host = settings.host
    names: list[str] = []
    if is_loopback(host) or host in WILDCARD_HOSTS:
        names += LOOPBACK_NAMES
    if host not in WILDCARD_HOSTS:
        names.append(_as_host_header(host))
    names += settings.allowed_hosts
    return list(dict.fromkeys(names))


def exposure_problem(settings: Settings) -> str | None:
    """Why the server must not start with these settings, in one sentence, or None."""
    token = settings.api_token
    if token is not None and len(token.get_secret_value()) < MIN_TOKEN_CHARS:
        return f"VACUUM_API_TOKEN must be at least {MIN_TOKEN_CHARS} characters"
    host = settings.host
    if not is_loopback(host):
        if token is None:
            return (
                f"--host {host or '(all interfaces)'} is not a loopback address: set "
                "VACUUM_API_TOKEN (every API request then needs it) or bind 127.0.0.1"
            )
        if host in WILDCARD_HOSTS and not settings.allowed_hosts:
            return (
                f"--host {host or '(empty)'} serves every interface: list the names clients "
                "use for this machine in VACUUM_ALLOWED_HOSTS (e.g. lab.local,192.168.1.20)"
            )
    return None


def needs_token(path: str) -> bool:
    """Whether a request for `path` must carry the token (when one is set)."""
    if path in PUBLIC_API_PATHS:
        return False
    return any(path == p or path.startswith(p + "/") for p in API_PATHS)


class BodyTooLarge(HTTPException):
    """A body that grew past the limit while it was read (no Content-Length to refuse first)."""

    field = "body"

    def __init__(self, limit: int) -> None:
        super().__init__(413, f"request body larger than {limit} bytes")


@dataclasses.dataclass(frozen=True)
class Refusal:
    status: int
    detail: str
    field: str | None = None
    headers: dict[str, str] = dataclasses.field(default_factory=dict)

    def response(self) -> JSONResponse:
        return JSONResponse(
            error_body(self.detail, self.field), status_code=self.status, headers=self.headers
        )


class HostGuard:
    """Starlette's TrustedHostMiddleware, its refusals answered in the API's error shape."""

    def __init__(self, app: ASGIApp, allowed_hosts: list[str]) -> None:
        self._app = app
        self._trusted = TrustedHostMiddleware(
            self._passed, allowed_hosts=allowed_hosts, www_redirect=False
        )

    async def _passed(self, scope: Scope, receive: Receive, send: Send) -> None:
        scope[_HOST_PASSED] = True
        await self._app(scope, receive, send)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self._app(scope, receive, send)
            return
        refused = False

        async def reshape(message: Message) -> None:
            nonlocal refused
            if scope.get(_HOST_PASSED):
                await send(message)
            elif not refused:
                # TrustedHostMiddleware's own plain-text answer: replace it with ours.
                refused = True
                host = Headers(scope=scope).get("host", "")
                detail = f"Host {quote(host)} is not a name this server serves"
                await Refusal(400, detail, "host").response()(scope, receive, send)

        await self._trusted(scope, receive, reshape)


class RequestGuard:
    """Origin, token, content type and body size checks (see the module docstring)."""

    def __init__(self, app: ASGIApp, *, token: str | None, max_body_bytes: int) -> None:
        self._app = app
        self._token = token.encode() if token is not None else None
        self._max_body = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self._app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        if scope["type"] == "websocket":
            refusal = self._origin(scope, headers) or self._auth(scope, headers, query=True)
            if refusal is not None:
                # Refused before the handshake completes: the client sees the HTTP status.
                await refusal.response()(scope, receive, send)
                return
            await self._app(scope, receive, send)
            return
        mutating = scope["method"] in MUTATING
        refusal = self._origin(scope, headers) if mutating else None
        refusal = refusal or self._auth(scope, headers, query=False)
        if refusal is None and mutating:
            refusal = self._body(headers)
        if refusal is not None:
            await refusal.response()(scope, receive, send)
            return
        await self._app(scope, self._bounded(receive) if mutating else receive, send)

    def _origin(self, scope: Scope, headers: Headers) -> Refusal | None:
        origin = headers.get("origin")
        if origin is None:
            return None  # not a browser, or a same-origin GET
        scheme = "https" if scope.get("scheme") in ("https", "wss") else "http"
        own = _origin_key(scheme, headers.get("host", ""))
        try:
            parts = urlsplit(origin)
            given = _origin_key(parts.scheme, parts.netloc)
        except ValueError:
            given = None
        if given == own:
            return None
        return Refusal(
            403,
            # The Host passed HostGuard, so it is one of the served names.
            f"cross-site request refused: Origin {quote(origin)} is not this server's "
            f"({scheme}://{headers.get('host', '')})",
            "origin",
        )

    def _auth(self, scope: Scope, headers: Headers, *, query: bool) -> Refusal | None:
        if self._token is None or not needs_token(scope["path"]):
            return None
        given: str | None = None
        kind, _, value = headers.get("authorization", "").partition(" ")
        if kind.lower() == "bearer":
            given = value.strip()
        elif query:
            values = parse_qs(scope.get("query_string", b"").decode("latin-1")).get("token")
            given = values[-1] if values else None
        if given is not None and hmac.compare_digest(given.encode(), self._token):
            return None
        return Refusal(
            401,
            "missing or wrong API token: send Authorization: Bearer <VACUUM_API_TOKEN>",
            "authorization",
            {"WWW-Authenticate": "Bearer"},
        )

    def _body(self, headers: Headers) -> Refusal | None:
        length = headers.get("content-length")
        chunked = "chunked" in headers.get("transfer-encoding", "").lower()
        content_type = headers.get("content-type")
        if content_type is not None or chunked or length not in (None, "0"):
            media = (content_type or "").split(";")[0].strip().lower()
            if media != "application/json":
                return Refusal(
                    415,
                    "request bodies must be JSON: send Content-Type: application/json",
                    "content-type",
                )
        if length is not None and length.isdigit() and int(length) > self._max_body:
            return Refusal(413, f"request body larger than {self._max_body} bytes", "body")
        return None

    def _bounded(self, receive: Receive) -> Callable[[], Awaitable[Message]]:
        """`receive`, refusing a body that grows past the limit (a chunked one)."""
        total = 0
        limit = self._max_body

        async def bounded() -> Message:
            nonlocal total
            message: dict[str, Any] = await receive()
            if message["type"] == "http.request":
                total += len(message.get("body", b""))
                if total > limit:
                    raise BodyTooLarge(limit)
            return message

        return bounded


def _origin_key(scheme: str, netloc: str) -> tuple[str, str] | None:
    """(scheme, host[:port]) with the scheme's default port left out, or None."""
    scheme, netloc = scheme.lower(), netloc.lower()
    if scheme not in ("http", "https") or not netloc:
        return None
    default = ":443" if scheme == "https" else ":80"
    return scheme, netloc.removesuffix(default)
