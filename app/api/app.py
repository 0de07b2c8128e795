"""The FastAPI app factory and its lifespan: run service, viser view, websocket hub, dashboard.

`create_app(settings)` builds the whole server; the lifespan starts the run service (its owner
thread, with the default map loaded and idle), the viser view and the websocket fan-out, and
stops them in reverse order. The request guards of `app.api.security` stand in front of every
route. Tests pass their own `Settings` (free ports, a small map, no viewer) and may pass a
ready service.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

from app.api import routes, websocket
from app.api.errors import install_error_handlers
from app.api.security import HostGuard, RequestGuard, exposure_problem, is_loopback, served_hosts
from app.api.service import RunService
from app.api.websocket import EventHub
from app.config import Settings

log = logging.getLogger(__name__)


def create_app(settings: Settings | None = None, *, service: RunService | None = None) -> FastAPI:
    """Build the server. `service` defaults to a `RunService(settings)`; the app owns it.
    Raises ValueError for settings that would expose the API (see `exposure_problem`)."""
    settings = settings or Settings()
    problem = exposure_problem(settings)
    if problem is not None:
        raise ValueError(problem)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        run_service = service if service is not None else RunService(settings)
        run_service.start()
        app.state.service = run_service
        view = None
        if settings.viewer:
            from app.view import SceneView

            if not is_loopback(settings.viser_host):
                log.warning(
                    "the 3D view (viser) listens on %s without authentication: anyone who "
                    "reaches it sees the runs",
                    settings.viser_host,
                )

            view = SceneView(
                run_service.scene_frame,
                host=settings.viser_host,
                port=settings.viser_port,
                scene_hz=settings.scene_hz,
                lidar=settings.lidar_rays,
            )
            view.start()
        app.state.view = view
        hub = EventHub(
            run_service,
            snapshot_hz=settings.snapshot_hz,
            max_clients=settings.max_ws_clients,
            queue_bytes=settings.ws_queue_bytes,
        )
        await hub.start()
        app.state.hub = hub
        try:
            yield
        finally:
            await hub.stop()
            if view is not None:
                view.close()
            run_service.close()

    app = FastAPI(
        title="vacuum-recovery",
        summary="Watch a simulated robot vacuum clean, inject anomalies, acknowledge requests.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    install_error_handlers(app)
    token = settings.api_token.get_secret_value() if settings.api_token is not None else None
    # Added last is outermost: the Host check runs first.
    app.add_middleware(RequestGuard, token=token, max_body_bytes=settings.max_body_bytes)
    app.add_middleware(HostGuard, allowed_hosts=served_hosts(settings))
    app.include_router(routes.router)
    app.include_router(websocket.router)
    if settings.static_dir.is_dir():
        # Mounted last so /api and /docs win; html=True serves index.html at "/".
        app.mount("/", StaticFiles(directory=settings.static_dir, html=True), name="dashboard")
    else:
        log.warning("dashboard folder %s is missing; serving the API only", settings.static_dir)
    return app
