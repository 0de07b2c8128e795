"""A run whose owner thread fails ends in error; the server and the next run go on.

The faults are injected by the `fail_run_tick` and `fail_physics` fixtures (tests/api/conftest.py),
which patch the run for one test: a tick that raises (a bug in a responder) and a physics state
turned to NaN (MuJoCo blowing up). The patches live in this process, so those servers step
their runs on a thread (`run_process=False`); a run in its own process is killed instead.
"""

from __future__ import annotations

import logging
import os
import signal
import time

import httpx
import pytest

from app.api.service import RunService


@pytest.fixture
def run_log():
    """Formatted records of the runtime's logger (it propagates to the root logger)."""
    texts: list[str] = []

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            texts.append(logging.Formatter().format(record))

    handler = Collect(logging.DEBUG)
    logger = logging.getLogger("app.runtime")
    logger.addHandler(handler)
    yield texts
    logger.removeHandler(handler)


def wait_for(client: httpx.Client, predicate, timeout: float = 30.0) -> dict:
    deadline = time.monotonic() + timeout
    while not predicate(snap := client.get("/api/runs/current").json()):
        assert time.monotonic() < deadline, snap
        time.sleep(0.02)
    return snap


def assert_server_goes_on(client: httpx.Client, failed: dict) -> None:
    """The failed run refuses commands at once; a new run starts and docks."""
    assert client.get("/api/health").status_code == 200
    t0 = time.monotonic()
    for path in ("pause", "stop"):
        refused = client.post(f"/api/runs/current/{path}")
        assert refused.status_code == 409 and "has ended" in refused.json()["detail"]
    flip = client.post("/api/runs/current/anomalies", json={"type": "flip"})
    assert flip.status_code == 409
    assert time.monotonic() - t0 < 2.0  # refused, not waited out
    assert client.get(f"/api/runs/{failed['id']}").json()["state"] == "error"
    again = client.post("/api/runs", json={"speed": "max"})
    assert again.status_code == 201, again.text
    done = wait_for(client, lambda s: s["state"] in ("docked", "error"), timeout=60)
    assert done["state"] == "docked", done["detail"]


def test_an_exception_in_a_tick_ends_that_run_in_error(
    serve, settings_for_tests, fail_run_tick, run_log
):
    fail_run_tick(after=20, error=ZeroDivisionError("a responder divided by zero"))
    with (
        serve(settings_for_tests(run_process=False)) as base,
        httpx.Client(base_url=base, timeout=30) as c,
    ):
        run = c.post("/api/runs", json={"speed": "max"}).json()
        failed = wait_for(c, lambda s: s["state"] == "error")
        assert failed["id"] == run["id"]
        assert failed["detail"] == "internal error: ZeroDivisionError: a responder divided by zero"
        logged = "\n".join(run_log)
        assert "Traceback" in logged and "ZeroDivisionError: a responder divided by zero" in logged
        assert_server_goes_on(c, failed)


def test_a_physics_state_gone_nan_ends_that_run_in_error(
    serve, settings_for_tests, fail_physics, run_log
):
    fail_physics(after=30)
    with (
        serve(settings_for_tests(run_process=False)) as base,
        httpx.Client(base_url=base, timeout=30) as c,
    ):
        c.post("/api/runs", json={"speed": "max"})
        failed = wait_for(c, lambda s: s["state"] == "error")
        assert failed["detail"].startswith("internal error: FloatingPointError")
        assert "not finite" in failed["detail"]
        # The last good snapshot stays: the pose is a number, not NaN (which JSON cannot carry).
        assert all(isinstance(failed["pose"][k], float) for k in ("x", "y", "yaw"))
        assert any("FloatingPointError" in text for text in run_log)
        assert_server_goes_on(c, failed)


def test_a_run_process_that_dies_ends_that_run_in_error(serve, settings_for_tests, run_log):
    # MuJoCo taking its process down, or the operating system killing it: the server goes on.
    settings = settings_for_tests()
    service = RunService(settings)
    with serve(settings, service=service) as base, httpx.Client(base_url=base, timeout=30) as c:
        c.post("/api/runs", json={"speed": 2})
        wait_for(c, lambda s: s["sim_time"] > 1.0)
        os.kill(service._current.run.pid, signal.SIGKILL)  # type: ignore[union-attr]
        failed = wait_for(c, lambda s: s["state"] == "error")
        assert failed["detail"] == (
            "internal error: the simulation process ended (killed by signal 9 (SIGKILL))"
        )
        assert any("ended unexpectedly" in text for text in run_log)
        assert_server_goes_on(c, failed)
