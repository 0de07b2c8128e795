"""Settings of the live server: one pydantic-settings class, read from VACUUM_* variables.

Every knob of `python -m app serve` lives here, so the CLI, the app factory and the tests all
build the same `Settings` object (tests pass their own instance to `create_app`; nothing reads a
global). Environment variables use the prefix ``VACUUM_``, e.g. ``VACUUM_PORT=9000``.
"""

from __future__ import annotations

import ipaddress
import json
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

REPO_ROOT = Path(__file__).resolve().parent.parent

Speed = float | Literal["max"]
"""A run's pace: a multiple of real time (1..50), or "max" to go flat out."""

MIN_SPEED = 1.0
MAX_SPEED = 50.0


class Settings(BaseSettings):
    """Configuration of the server, the viewer and the default run."""

    model_config = SettingsConfigDict(env_prefix="VACUUM_", extra="ignore")

    host: str = "127.0.0.1"
    """Interface the REST API binds to; loopback by default. Any other address needs
    `api_token` (see app.api.security)."""
    port: int = Field(8000, ge=0, le=65535)
    """REST API port (0 = any free port)."""
    api_token: SecretStr | None = None
    """When set, every request but the dashboard's page, its assets and /api/health needs
    `Authorization: Bearer <token>` (the websocket: `?token=`). At least 16 characters."""
    allowed_hosts: Annotated[list[str], NoDecode] = []
    """Host names clients may reach the server by, beyond the loopback names and the bind
    address (comma-separated in VACUUM_ALLOWED_HOSTS); needed when binding 0.0.0.0."""
    max_body_bytes: int = Field(64 * 1024, ge=1024)
    """Largest request body accepted (413 beyond)."""
    viser_host: str = "127.0.0.1"
    """Interface viser binds to. Viser has no authentication: loopback unless the operator
    wants the 3D view visible to the network."""
    viser_port: int = Field(8080, ge=0, le=65535)
    """Port asked of viser; it silently takes the next free one when busy, so the server reads
    the real port back and reports it in /api/health."""
    viewer: bool = True
    """Start the viser 3D view (off in API tests that do not need it)."""

    map: str = "custom_house"
    """Map loaded at start-up and used by runs that do not name one: a bundled name or a path
    (the operator's paths are trusted; a client's never are)."""
    maps_dir: Path | None = None
    """Folder whose map files clients may name by relative path; None: bundled maps only."""
    speed: Speed = 1.0
    """Pace of runs that do not give one."""
    seed: int = 0

    scene_hz: float = Field(30.0, gt=0, le=60)
    """Upper bound of viser scene updates per wall second."""
    snapshot_hz: float = Field(8.0, ge=1, le=30)
    """Snapshots pushed to each websocket client per wall second."""
    lidar_rays: bool = False
    """Draw the lidar rays in the 3D view."""

    static_dir: Path = REPO_ROOT / "static"
    fmea_path: Path = REPO_ROOT / "fmea.json"
    command_timeout_s: float = Field(10.0, gt=0)
    """How long a REST handler waits for the run owner to carry out a command."""

    data_dir: Path = Path("data")
    """Folder of the run history (runs.sqlite3), relative to the working directory; created on
    first use. One server at a time may use it."""
    store_queue: int = Field(10_000, ge=1)
    """Events waiting for the history's writer before new ones are dropped (and counted)."""

    run_process: bool = True
    """Step each run in a process of its own (`app.runtime.process`), so the simulation and
    the web side do not share one interpreter's lock. False steps it on a thread of the
    server's process (tests that patch the run's code in their own process need that)."""

    max_anomalies: int = Field(20, ge=1, le=1000)
    """Most anomalies a run holds in the world at once (placing one more answers 409)."""
    max_ws_clients: int = Field(50, ge=1, le=10_000)
    """Most websocket clients at once; one more is closed with code 1013 (try again later)."""
    ws_queue_bytes: int = Field(1024 * 1024, ge=64 * 1024)
    """Bytes of messages queued for one websocket client before its oldest are dropped."""

    @field_validator("api_token", mode="before")
    @classmethod
    def _empty_token_is_none(cls, value: object) -> object:
        return None if value == "" else value

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _split_hosts(cls, value: object) -> object:
        if isinstance(value, str):
            # Comma-separated, or a JSON list as pydantic-settings reads other list settings.
            text = value.strip()
            value = json.loads(text) if text.startswith("[") else text.split(",")
        if not isinstance(value, list):
            return value
        return [_host_name(str(item)) for item in value if str(item).strip()]


def _host_name(text: str) -> str:
    """A Host header's name for an allowed host: lower case, an IPv6 address in brackets."""
    name = text.strip().lower()
    try:
        ipaddress.IPv6Address(name)
        return f"[{name}]"
    except ValueError:
        pass
    if ":" in name.strip("[]") and not name.startswith("["):
        raise ValueError(f"{name!r}: give host names without a port")
    if "*" in name and name != "*" and not (name.startswith("*.") and "*" not in name[1:]):
        raise ValueError(f"{name!r}: a wildcard is only '*' or '*.domain'")
    return name
