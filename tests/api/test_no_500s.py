"""Hostile and careless clients get a 4xx in the documented shape, never a 500.

Each case here answered 500 (or echoed its input back whole) before: a negative seed, four
acknowledgements racing for one intervention, inputs of many kilobytes in every string, and
Starlette's own refusals (unknown path, wrong method) that lacked the `field` key.
"""

from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from app.api.service import RunService

LONG = 20_000
"""Characters of the long inputs: far more than any answer may repeat."""


def assert_shape(answer: httpx.Response, status: int, field: str | None = None) -> dict:
    assert answer.status_code == status, answer.text
    body = answer.json()
    assert set(body) >= {"detail", "field"} and isinstance(body["detail"], str), body
    assert body["field"] == field, body
    assert len(answer.content) < 2000, answer.content[:300]
    return body


@pytest.mark.parametrize("seed", [-1, 2**32, 10**30, "x", 1.5])
def test_a_seed_out_of_range_is_refused_with_422(client, seed):
    assert_shape(client.post("/api/runs", json={"seed": seed}), 422, "seed")


def test_the_largest_seed_starts_a_run(client):
    run = client.post("/api/runs", json={"seed": 2**32 - 1, "speed": 1})
    assert run.status_code == 201 and run.json()["seed"] == 2**32 - 1


def test_starlette_refusals_answer_the_error_shape(client):
    assert_shape(client.get("/api/no-such-route"), 404)
    assert_shape(client.get("/js/no-such-module.js"), 404)
    wrong = client.delete("/api/runs")
    assert_shape(wrong, 405)
    assert "GET" in wrong.headers["allow"]


def test_long_inputs_are_never_echoed_whole(client):
    assert client.post("/api/runs", json={"speed": 20}).status_code == 201
    x = "x" * LONG
    cases = [
        ("POST", "/api/runs", {"map": x}, "map"),
        ("POST", "/api/runs", {"planner": x}, "planner"),
        ("POST", "/api/runs", {x: 1}, "x" * 64),
        ("POST", "/api/runs/current/anomalies", {"type": x}, "type"),
        ("POST", "/api/runs/current/detections", {"cause": x}, "cause"),
        ("POST", "/api/runs/current/detections", {"cause": "cable", "cells": [[1, 1]] * 100},
         "cells"),
    ]  # fmt: skip
    for method, path, body, field in cases:
        answer = client.request(method, path, json=body)
        assert_shape(answer, 422, field)
        assert x[:100] not in answer.text
    # Inputs within the limits are quoted by a prefix, with their length.
    unknown = client.post("/api/runs/current/detections", json={"cause": "y" * 64})
    assert "(64 characters)" in assert_shape(unknown, 422, "cause")["detail"]
    for path in (f"/api/runs/{x}", f"/api/interventions/{x}/ack"):
        answer = client.request("GET" if "runs" in path else "POST", path)
        field = "run_id" if "runs" in path else "intervention_id"
        assert f"({LONG} characters)" in assert_shape(answer, 404, field)["detail"]


def test_a_flood_of_bad_cells_lists_only_the_first_errors(client):
    answer = client.post(
        "/api/runs/current/detections", json={"cause": "cable", "cells": ["a"] * 60}
    )
    body = assert_shape(answer, 422, "cells.0")
    assert len(body["errors"]) <= 20


def test_racing_acknowledgements_of_one_intervention_one_wins_the_rest_409(
    serve, settings_for_tests
):
    service = RunService(settings_for_tests())
    # Four requests all pass the handler's snapshot check (the intervention is pending) before
    # any of them reaches the owner thread: the race the check alone cannot settle.
    checked = threading.Barrier(4, timeout=20)
    command = service._command

    def command_after_all_checked(record, name, *args):
        if name == "ack":
            checked.wait()
        return command(record, name, *args)

    service._command = command_after_all_checked
    with (
        serve(settings_for_tests(), service=service) as base,
        httpx.Client(base_url=base, timeout=30) as client,
    ):
        client.post("/api/runs", json={"speed": "max"})
        deadline = time.monotonic() + 20
        while client.get("/api/runs/current").json()["cleaned_cells"] < 3:
            assert time.monotonic() < deadline
        assert client.post("/api/runs/current/anomalies", json={"type": "flip"}).status_code == 201
        while not (pending := client.get("/api/runs/current").json()["pending_interventions"]):
            assert time.monotonic() < deadline + 20, "no intervention raised"
            time.sleep(0.02)
        url = f"{base}/api/interventions/{pending[0]['id']}/ack"
        with ThreadPoolExecutor(4) as pool:
            answers = list(pool.map(lambda _: httpx.post(url, timeout=30), range(4)))
    assert sorted(a.status_code for a in answers) == [200, 409, 409, 409], [
        (a.status_code, a.text) for a in answers
    ]
    for lost in (a for a in answers if a.status_code == 409):
        assert "already acknowledged" in assert_shape(lost, 409)["detail"]


class _Collect(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.texts: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.texts.append(logging.Formatter().format(record))


@pytest.fixture
def server_log():
    """Every record the server logs while the test runs (uvicorn's loggers do not propagate)."""
    collect = _Collect()
    loggers = [logging.getLogger(), logging.getLogger("uvicorn")]
    for logger in loggers:
        logger.addHandler(collect)
    yield collect.texts
    for logger in loggers:
        logger.removeHandler(collect)


def test_huge_inputs_reach_neither_the_answer_nor_the_log(client, server_log):
    for size in (20 * 2**20, 60_000):
        body = {"map": "m" * size}
        answer = client.post("/api/runs", json=body)
        assert answer.status_code in (413, 422) and len(answer.content) < 1000, answer.text[:200]
        answer = client.post("/api/runs", json={"map": "m" * 1000 + ".txt"})
        assert answer.status_code == 422 and len(answer.content) < 1000, answer.text[:200]
    assert all(len(text) < 5000 for text in server_log), [t[:200] for t in server_log]
    assert not any("m" * 200 in text for text in server_log)


def test_openapi_lists_every_4xx_of_every_operation_in_the_error_shape(client):
    spec = client.get("/openapi.json").json()
    assert "HTTPValidationError" not in spec["components"]["schemas"]
    for path, operations in spec["paths"].items():
        for method, operation in operations.items():
            codes = {int(c) for c in operation["responses"] if c.startswith("4")}
            wanted = {400} | ({401} if path != "/api/health" else set())
            if method in ("post", "put", "patch", "delete"):
                wanted |= {403, 413, 415}
            assert wanted <= codes, (method, path, sorted(codes))
            for code in codes:
                body = operation["responses"][str(code)]["content"]["application/json"]
                ref = body["schema"]["$ref"].rsplit("/", 1)[1]
                assert ref == ("ValidationErrorBody" if code == 422 else "ErrorBody"), (path, code)
