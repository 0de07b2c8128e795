"""Bounded load: anomalies per run and on each cell, websocket clients and their queues.

A client could otherwise pile a thousand cables onto one cell, stack thresholds in a doorway,
open websockets until the server runs out of memory, or read one so slowly that its queue
grows without end.
"""

from __future__ import annotations

import asyncio
import json
import time

import httpx
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from app.api.websocket import _Client
from app.config import Settings

DOOR = [[3, 7], [4, 7]]


def wait_for(client: httpx.Client, predicate, timeout: float = 20.0) -> dict:
    deadline = time.monotonic() + timeout
    while not predicate(snap := client.get("/api/runs/current").json()):
        assert time.monotonic() < deadline, snap
        time.sleep(0.02)
    return snap


def start_paused(client: httpx.Client) -> dict:
    assert client.post("/api/runs", json={"speed": 20}).status_code == 201
    wait_for(client, lambda s: s["state"] == "cleaning" and s["cleaned_cells"] >= 2)
    assert client.post("/api/runs/current/pause").status_code == 200
    return client.get("/api/runs/current").json()


def place(client: httpx.Client, **body) -> httpx.Response:
    return client.post("/api/runs/current/anomalies", json=body)


def assert_refused(answer: httpx.Response, status: int, field: str | None, *words: str) -> None:
    assert answer.status_code == status, answer.text
    body = answer.json()
    assert body["field"] == field, body
    for word in words:
        assert word in body["detail"], body


# -- anomalies -------------------------------------------------------------------------------
def test_a_threshold_on_an_occupied_doorway_is_refused_naming_the_cell(client):
    start_paused(client)
    assert place(client, type="doorway", cell=[4, 7]).status_code == 201
    assert_refused(place(client, type="doorway", cell=[3, 7]), 422, "cell", "[3, 7]", "stack")
    assert_refused(place(client, type="doorway", cell=[4, 7]), 422, "cell", "already holds")
    # A cable across the doorway would lie on the threshold's cells too.
    across = place(client, type="cable", start=[4, 5], end=[4, 9])
    assert_refused(across, 422, "start", "[4, 7]")
    snap = client.get("/api/runs/current").json()
    assert [a["type"] for a in snap["anomalies"]] == ["doorway"]


def test_a_cable_over_another_cable_is_refused_naming_the_cell(client):
    start_paused(client)
    assert place(client, type="cable", start=[1, 9], end=[1, 11]).status_code == 201
    assert_refused(place(client, type="cable", start=[1, 10], end=[2, 10]), 422, "start", "[1, 10]")
    assert_refused(place(client, type="cable", start=[2, 11], end=[1, 11]), 422, "end", "[1, 11]")
    # Touching end to end is not overlapping.
    assert place(client, type="cable", start=[2, 9], end=[2, 11]).status_code == 201


def test_placing_on_the_route_never_stacks(client):
    start_paused(client)
    first = place(client, type="doorway")
    assert first.status_code == 201 and first.json()["cells"] == DOOR
    # Two rooms, one doorway: the second threshold has nowhere to go.
    assert_refused(place(client, type="doorway"), 422, "type", "already holds")
    cells: list[tuple[int, int]] = [tuple(c) for c in DOOR]
    placed = 0
    while (cable := place(client, type="cable")).status_code == 201:
        new = [tuple(c) for c in cable.json()["cells"]]
        assert not set(new) & set(cells), (new, cells)  # skipped what was taken
        cells += new
        placed += 1
        assert placed < 10, "the route ahead cannot hold this many cables"
    assert placed >= 2, "the route ahead had room for more than one cable"
    assert_refused(cable, 422, "type", "already holds")


def test_at_most_max_anomalies_live_in_a_run(serve, settings_for_tests):
    assert Settings().max_anomalies == 20
    with serve(settings_for_tests(max_anomalies=3)) as base, httpx.Client(base_url=base) as c:
        start_paused(c)
        assert place(c, type="cable", start=[1, 9], end=[1, 10]).status_code == 201
        assert place(c, type="cable", start=[5, 9], end=[5, 10]).status_code == 201
        assert place(c, type="doorway", cell=[3, 7]).status_code == 201
        for body in ({"type": "flip"}, {"type": "cable"}, {"type": "cable", "start": [1, 2],
                                                             "end": [1, 3]}):  # fmt: skip
            assert_refused(place(c, **body), 409, None, "3 anomalies", "most")
        assert len(c.get("/api/runs/current").json()["anomalies"]) == 3
        # A new run starts empty.
        start_paused(c)
        assert place(c, type="flip").status_code == 201


# -- websocket clients -----------------------------------------------------------------------
def test_websocket_clients_beyond_the_limit_are_closed_with_1013(serve, settings_for_tests):
    assert Settings().max_ws_clients == 50
    with serve(settings_for_tests(max_ws_clients=2)) as base:
        url = base.replace("http://", "ws://") + "/api/events"
        with connect(url) as one, connect(url) as two:
            for ws in (one, two):
                assert json.loads(ws.recv(timeout=5))["type"] == "hello"
            with connect(url) as three, pytest.raises(ConnectionClosed) as closed:
                three.recv(timeout=5)
            assert closed.value.rcvd is not None and closed.value.rcvd.code == 1013
        # Once the others left, there is room again.
        with connect(url) as again:
            assert json.loads(again.recv(timeout=5))["type"] == "hello"


def test_a_slow_clients_queue_is_bounded_in_bytes_not_messages():
    client = _Client(max_bytes=100_000)
    big = "x" * 30_000
    for _ in range(50):
        client.offer(big)
    assert client.queued_bytes <= 100_000 and client.queue.qsize() == 3
    assert client.dropped == 47
    for _ in range(1000):
        client.offer("y")  # many small ones fit where the big ones were
    assert client.queued_bytes <= 100_000
    # A single message larger than the whole budget is still delivered, alone.
    client.offer("z" * 200_000)
    assert client.queue.qsize() == 1 and client.queued_bytes == 200_000


def test_the_hub_counts_what_a_client_takes_off_its_queue():
    async def go() -> None:
        client = _Client(max_bytes=10_000)
        client.offer("a" * 4000)
        client.offer("b" * 4000)
        assert client.queued_bytes == 8000
        assert await client.take() == "a" * 4000
        assert client.queued_bytes == 4000

    asyncio.run(go())
