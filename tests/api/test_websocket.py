"""WS /api/events: snapshots at 5-10 Hz, and the pipeline's events for an injected flip."""

from __future__ import annotations

import json
import time

import httpx
from websockets.sync.client import connect


def ws_url(base: str) -> str:
    return base.replace("http://", "ws://") + "/api/events"


def receive_until(ws, predicate, timeout: float) -> list[dict]:
    """Messages received until one satisfies predicate (inclusive)."""
    seen: list[dict] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            message = json.loads(ws.recv(timeout=max(0.01, deadline - time.monotonic())))
        except TimeoutError:
            break
        seen.append(message)
        if predicate(message):
            return seen
    raise AssertionError(
        f"no matching message in {timeout} s; got types {[m['type'] for m in seen]}"
    )


def test_hello_then_snapshots_at_5_to_10_hz(server):
    with httpx.Client(base_url=server, timeout=30) as c, connect(ws_url(server)) as ws:
        hello = json.loads(ws.recv(timeout=5))
        assert hello["type"] == "hello"
        run = c.post("/api/runs", json={"speed": 1}).json()
        t0 = time.monotonic()
        snaps = []
        while time.monotonic() - t0 < 2.0:
            message = json.loads(ws.recv(timeout=2))
            if message["type"] == "snapshot" and message["run_id"] == run["id"]:
                snaps.append(message)
        assert 8 <= len(snaps) <= 21, len(snaps)  # 10 Hz in these tests, over 2 s
        assert {"state", "coverage", "pose", "anomalies"} <= set(snaps[-1]["data"])
        c.post("/api/runs/current/stop")


def test_flip_delivers_detection_fmea_match_and_intervention_events(server):
    with httpx.Client(base_url=server, timeout=30) as c, connect(ws_url(server)) as ws:
        ws.recv(timeout=5)  # hello
        run = c.post("/api/runs", json={"speed": "max"}).json()
        receive_until(
            ws, lambda m: m["type"] == "state_changed" and m["data"]["state"] == "cleaning", 10
        )
        assert c.post("/api/runs/current/anomalies", json={"type": "flip"}).status_code == 201
        seen = receive_until(ws, lambda m: m["type"] == "intervention_raised", timeout=20)
        events = [m for m in seen if m["type"] not in ("snapshot", "hello")]
        kinds = [m["type"] for m in events]
        assert "detection" in kinds and "fmea_match" in kinds
        order = [kinds.index(k) for k in ("detection", "fmea_match", "intervention_raised")]
        assert order == sorted(order)
        detection = events[kinds.index("detection")]
        assert detection["data"]["cause"] == "wheels_off_ground"
        assert detection["run_id"] == run["id"] and detection["sim_time"] > 0
        c.post("/api/runs/current/stop")
