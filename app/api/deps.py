"""Typed FastAPI dependencies: the run service and the settings of the app serving a request."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.api.service import RunService
from app.config import Settings


# Async, so FastAPI resolves them on the event loop: a sync dependency costs each request a
# hop to the thread pool and back (and a wait for the interpreter's lock on each side).
async def get_service(request: Request) -> RunService:
    return request.app.state.service


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


ServiceDep = Annotated[RunService, Depends(get_service)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
