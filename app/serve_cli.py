"""`python -m app serve`: the live server (FastAPI + viser) on the bundled default map.

Binds 127.0.0.1 by default. Before anything listens, the settings, the default map and the
FMEA table are checked: a problem stops the command with one line on stderr and exit status 2
(a server that started without its FMEA table would answer every run with an error). Ctrl-C
stops the run owner, viser and uvicorn within about two seconds and exits with status 0.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import logging
import sys

from pydantic import ValidationError

from app.api.security import exposure_problem
from app.config import MAX_SPEED, MIN_SPEED, Settings, Speed
from app.maps import MapError, bundled_map_names, load_map
from app.pipeline.recovery.fmea import FmeaError
from app.runtime.build import load_run_fmea
from app.store import FILE_NAME, RunStore, StoreError

LOG_LINE_CHARS = 300
"""Longest log line written: a log repeats at most this much of anything a client sent."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve",
        help="run the live server: REST API, dashboard and 3D view",
        description="Serve the dashboard (http://HOST:PORT/), the REST API (/api, docs at /docs) "
        "and the viser 3D view. Settings may also come from VACUUM_* environment variables.",
    )
    try:
        defaults: Settings | None = Settings()
    except ValidationError:
        # A bad VACUUM_* variable is reported by `run`, in one line, not while parsing: with no
        # defaults here, `run` leaves every setting to the environment it fails on.
        defaults = None

    def default(name: str) -> object:
        return getattr(defaults, name) if defaults is not None else None

    p.add_argument(
        "--map",
        default=default("map"),
        metavar="NAME",
        help=f"map loaded at start: {', '.join(bundled_map_names())} or a path",
    )
    p.add_argument("--host", default=default("host"))
    p.add_argument("--port", type=int, default=default("port"))
    p.add_argument(
        "--viser-host",
        default=default("viser_host"),
        help="interface of the 3D view; viser has no authentication, so keep loopback unless "
        "the network may watch",
    )
    p.add_argument("--viser-port", type=int, default=default("viser_port"))
    p.add_argument(
        "--speed",
        type=_speed,
        default=default("speed"),
        metavar="X",
        help=f"pace of runs: {MIN_SPEED:g}..{MAX_SPEED:g} x real time, or max",
    )
    p.set_defaults(func=run)


def _speed(text: str) -> Speed:
    if text == "max":
        return "max"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'max', got {text!r}") from None
    if not MIN_SPEED <= value <= MAX_SPEED:
        raise argparse.ArgumentTypeError(f"speed must be {MIN_SPEED:g}..{MAX_SPEED:g} or max")
    return value


def preflight(settings: Settings) -> str | None:
    """Why the server cannot start with `settings`, in one sentence, or None."""
    try:
        load_map(settings.map)
    except (MapError, OSError, ValueError) as exc:
        return f"--map: {exc}"
    exposure = exposure_problem(settings)
    if exposure is not None:
        return exposure
    if settings.maps_dir is not None and not settings.maps_dir.is_dir():
        return f"VACUUM_MAPS_DIR: {settings.maps_dir} is not a folder"
    try:
        load_run_fmea(settings.fmea_path)
    except (FmeaError, OSError, ValueError) as exc:
        return f"FMEA table (VACUUM_FMEA_PATH): {exc}"
    return None


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _settings_problem(exc: ValidationError) -> str:
    first = exc.errors()[0]
    name = ".".join(str(p) for p in first.get("loc", ())) or "settings"
    return f"setting {name} (VACUUM_{name.upper()}): {first.get('msg', 'invalid value')}"


class BoundedFormatter(logging.Formatter):
    """Cuts every line of a record (a traceback's too) to `LOG_LINE_CHARS` characters."""

    def format(self, record: logging.LogRecord) -> str:
        lines = super().format(record).splitlines()
        return "\n".join(
            ln if len(ln) <= LOG_LINE_CHARS else f"{ln[:LOG_LINE_CHARS]}... ({len(ln)} chars)"
            for ln in lines
        )


def configure_logging() -> None:
    """One handler on the root logger, bounded lines; uvicorn's loggers propagate to it."""
    handler = logging.StreamHandler()
    handler.setFormatter(BoundedFormatter("%(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(logging.INFO)


def run(args: argparse.Namespace) -> int:
    given = {
        "map": args.map,
        "host": args.host,
        "port": args.port,
        "viser_host": args.viser_host,
        "viser_port": args.viser_port,
        "speed": args.speed,
    }
    try:
        settings = Settings(**{k: v for k, v in given.items() if v is not None})
    except ValidationError as exc:
        print(f"error: {_one_line(_settings_problem(exc))}", file=sys.stderr)
        return 2
    problem = preflight(settings)
    if problem is not None:
        print(f"error: {_one_line(problem)}", file=sys.stderr)
        return 2
    try:
        # A locked or corrupt history is refused here in one line, not in a lifespan traceback.
        RunStore(settings.data_dir / FILE_NAME).close()
    except StoreError as exc:
        print(f"error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    import uvicorn

    from app.api.app import create_app

    configure_logging()
    server = create_app(settings)
    if settings.viewer:
        importlib.import_module("app.view")  # now, so that the freeze below covers viser too
    # Everything made so far lives as long as the server. A full collection walked it all and
    # held the interpreter's lock for 120-170 ms, ~9 times in 40 s under load: every request
    # in flight waited (bench/load.py). Frozen, a full collection walks only what came later.
    gc.collect()
    gc.freeze()
    # Handlers hand over between the event loop and the thread pool; a thread waiting for the
    # interpreter's lock gets it within 1 ms rather than the default 5 ms.
    sys.setswitchinterval(0.001)
    print(f"dashboard: http://{settings.host}:{settings.port}/  (API docs at /docs)")
    # A short graceful timeout: open websockets must not hold Ctrl-C past ~2 s. No log config
    # of uvicorn's own: its records go through the bounded root handler.
    uvicorn.run(
        server,
        host=settings.host,
        port=settings.port,
        log_level="warning",
        log_config=None,
        timeout_graceful_shutdown=1,
        # Compression is per connection: each viewer's copy of every snapshot was deflated
        # again, 13 % of the server's samples with 20 viewers (bench/load.py), for bytes that
        # mostly cross loopback.
        ws_per_message_deflate=False,
    )
    return 0
