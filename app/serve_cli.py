"""`python -m app serve`: the live server (FastAPI + viser) on the bundled default map.

Binds 127.0.0.1 by default. Ctrl-C stops the run owner, viser and uvicorn within about two
seconds and exits with status 0.
"""

from __future__ import annotations

import argparse
import logging
import sys

from app.config import MAX_SPEED, MIN_SPEED, Settings, Speed
from app.maps import MapError, bundled_map_names, load_map
from app.store import FILE_NAME, RunStore, StoreError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve",
        help="run the live server: REST API, dashboard and 3D view",
        description="Serve the dashboard (http://HOST:PORT/), the REST API (/api, docs at /docs) "
        "and the viser 3D view. Settings may also come from VACUUM_* environment variables.",
    )
    defaults = Settings()
    p.add_argument(
        "--map",
        default=defaults.map,
        metavar="NAME",
        help=f"map loaded at start: {', '.join(bundled_map_names())} or a path",
    )
    p.add_argument("--host", default=defaults.host)
    p.add_argument("--port", type=int, default=defaults.port)
    p.add_argument("--viser-port", type=int, default=defaults.viser_port)
    p.add_argument(
        "--speed",
        type=_speed,
        default=defaults.speed,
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


def run(args: argparse.Namespace) -> int:
    try:
        load_map(args.map)  # fail here with a clear message rather than inside the lifespan
    except MapError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    settings = Settings(
        map=args.map,
        host=args.host,
        port=args.port,
        viser_port=args.viser_port,
        speed=args.speed,
    )
    try:
        # A locked or corrupt history is refused here in one line, not in a lifespan traceback.
        RunStore(settings.data_dir / FILE_NAME).close()
    except StoreError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    import uvicorn

    from app.api.app import create_app

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    print(f"dashboard: http://{settings.host}:{settings.port}/  (API docs at /docs)")
    # A short graceful timeout: open websockets must not hold Ctrl-C past ~2 s.
    uvicorn.run(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_level="warning",
        timeout_graceful_shutdown=1,
    )
    return 0
