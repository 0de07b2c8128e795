"""Fixtures of the API tests: a real uvicorn server on free ports, started in a thread.

`serve(settings)` starts `create_app(settings)` with uvicorn on a free port, waits until
/api/health answers, yields the base URL and shuts the server down (the lifespan stops the run
owner and viser). The test map is a small text grid with two rooms joined by a doorway.

`fail_run_tick` and `fail_physics` make the next run's owner thread fail, for the tests of what
the server does then. They patch the classes for one test only; the server has no fault hook a
request could reach.
"""

from __future__ import annotations

import contextlib
import socket
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
import uvicorn

from app.api.app import create_app
from app.config import Settings
from app.runtime import Run
from app.sim.simulator import Simulator

TEST_MAP = Path(__file__).parent / "two_rooms.txt"
_HISTORIES = tempfile.TemporaryDirectory(prefix="vacuum-test-history-")
"""Every test server gets a run history of its own in here (removed when the tests end)."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def serve_app(settings: Settings, *, service=None) -> Iterator[str]:
    """Run the app under uvicorn in a thread; yields "http://127.0.0.1:PORT"."""
    port = free_port()
    config = uvicorn.Config(
        create_app(settings, service=service),
        host="127.0.0.1",
        port=port,
        log_level="warning",
        timeout_graceful_shutdown=1,
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name="uvicorn-test", daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while True:
        if not thread.is_alive():
            raise RuntimeError("uvicorn exited during start-up")
        try:
            if httpx.get(f"{base}/api/health", timeout=1).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            raise RuntimeError("server did not answer /api/health within 30 s")
        time.sleep(0.05)
    try:
        yield base
    finally:
        server.should_exit = True
        thread.join(timeout=10)


def server_settings(**overrides) -> Settings:
    """Settings for a test server: the small map, max speed, no viewer, free ports, an empty
    run history."""
    values = {
        "map": str(TEST_MAP),
        "speed": "max",
        "viewer": False,
        "port": 0,
        "viser_port": free_port(),
        "snapshot_hz": 10.0,
        "data_dir": Path(tempfile.mkdtemp(dir=_HISTORIES.name)),
    }
    values.update(overrides)
    return Settings(**values)


@pytest.fixture(scope="module")
def server() -> Iterator[str]:
    """One server for a test module (starting MuJoCo runs is the slow part, not the server)."""
    with serve_app(server_settings()) as base:
        yield base


@pytest.fixture(autouse=True)
def _stop_the_run_after_each_test(request: pytest.FixtureRequest) -> Iterator[None]:
    """End the shared server's current run when a test ends: a run left going would keep
    ticking into the next test, and tests/conftest.py clears py_trees' process-wide blackboard
    after every test, under the running tree's feet."""
    yield
    if "server" in request.fixturenames:
        base = request.getfixturevalue("server")
        httpx.post(f"{base}/api/runs/current/stop", timeout=30)  # 409 when none is active


@pytest.fixture
def serve():
    """`serve(settings)`: a context manager running another server (see `serve_app`)."""
    return serve_app


@pytest.fixture
def settings_for_tests():
    """`settings_for_tests(**overrides)`: Settings for a test server (see `server_settings`)."""
    return server_settings


@pytest.fixture
def client(server: str) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=server, timeout=30) as c:
        yield c


@pytest.fixture
def fail_run_tick(monkeypatch):
    """`fail_run_tick(after, error)`: the next run to tick raises `error` from its tick once it
    has ticked `after` times (a responder's bug, say); runs after it tick as usual."""

    def arm(after: int, error: Exception) -> None:
        original = Run.tick
        victim: list[Run] = []

        def tick(run: Run) -> None:
            if not victim:
                victim.append(run)
            if run is victim[0] and run.ticks >= after:
                raise error
            original(run)

        monkeypatch.setattr(Run, "tick", tick)

    return arm


@pytest.fixture
def fail_physics(monkeypatch):
    """`fail_physics(after)`: the next simulator to step turns its velocities to NaN on its
    `after`-th step call (one per control tick), as MuJoCo's state does when it blows up; later
    simulators step as usual."""

    def arm(after: int) -> None:
        original = Simulator.step
        victim: list[tuple[Simulator, list[int]]] = []

        def step(sim: Simulator, n: int = 1) -> None:
            if not victim:
                victim.append((sim, [0]))
            original(sim, n)
            if sim is victim[0][0]:
                victim[0][1][0] += 1
                if victim[0][1][0] >= after:
                    sim.data.qvel[:] = np.nan

        monkeypatch.setattr(Simulator, "step", step)

    return arm
