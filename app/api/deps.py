"""Typed FastAPI dependencies: the run service and the settings of the app serving a request."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.api.service import RunService
from app.config import Settings


def get_service(request: Request) -> RunService:
    return request.app.state.service


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


ServiceDep = Annotated[RunService, Depends(get_service)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
