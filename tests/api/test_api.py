"""The REST API against a real uvicorn server driving real MuJoCo runs on a small two-room map.

Runs that the tests poke at are paused first, so each check sees one fixed state; commands
(anomalies, speed) are still carried out by the paused run's owner thread between ticks.
"""

from __future__ import annotations

import time
from pathlib import Path

import httpx
import pytest

DOOR_CELLS = [[3, 7], [4, 7]]


def wait_for(client: httpx.Client, predicate, timeout: float = 20.0) -> dict:
    """Poll /api/runs/current until predicate(snapshot) holds; returns that snapshot."""
    deadline = time.monotonic() + timeout
    while True:
        snap = client.get("/api/runs/current").json()
        if predicate(snap):
            return snap
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout} s; last snapshot {snap}")
        time.sleep(0.02)


def start_paused(client: httpx.Client, **fields) -> dict:
    """Start a run (a few cells in, so it has a route ahead) and pause it."""
    body = {"speed": 20, **fields}
    run = client.post("/api/runs", json=body)
    assert run.status_code == 201, run.text
    wait_for(client, lambda s: s["state"] == "cleaning" and s["cleaned_cells"] >= 2)
    paused = client.post("/api/runs/current/pause")
    assert paused.status_code == 200 and paused.json()["state"] == "paused"
    return run.json()


def assert_error(response: httpx.Response, status: int, field: str | None, *words: str) -> None:
    assert response.status_code == status, response.text
    body = response.json()
    assert body["field"] == field, body
    for word in words:
        assert word in body["detail"], body


# -- before any run --------------------------------------------------------------------------
def test_before_any_run_every_current_run_route_answers_409(serve, settings_for_tests):
    with serve(settings_for_tests()) as base, httpx.Client(base_url=base, timeout=10) as c:
        health = c.get("/api/health").json()
        assert health["status"] == "ok" and health["state"] == "idle" and health["run_id"] is None
        assert c.get("/api/runs").json() == []
        for method, path, body in [
            ("GET", "/api/runs/current", None),
            ("POST", "/api/runs/current/pause", None),
            ("POST", "/api/runs/current/resume", None),
            ("POST", "/api/runs/current/stop", None),
            ("PUT", "/api/runs/current/speed", {"speed": 2}),
            ("POST", "/api/runs/current/anomalies", {"type": "flip"}),
            ("POST", "/api/runs/current/detections", {"cause": "cable"}),
            ("GET", "/api/runs/current/interventions", None),
            ("GET", "/api/runs/current/tree", None),
            ("POST", "/api/interventions/1/ack", None),
        ]:
            answer = c.request(method, path, json=body)
            assert_error(answer, 409, None, "no active run")


# -- maps, FMEA, docs, dashboard -------------------------------------------------------------
def test_maps_list_the_bundled_maps_and_the_served_one(client):
    maps = {m["name"]: m for m in client.get("/api/maps").json()}
    assert {"custom_house", "small_house", "bookstore"} <= set(maps)
    rooms = maps["two_rooms"]
    assert (rooms["rows"], rooms["cols"], rooms["reachable_cells"]) == (7, 14, 57)
    assert rooms["cell_size"] == pytest.approx(0.35)
    assert rooms["doorway_cells"] == DOOR_CELLS and rooms["dock"] == [3, 1]
    assert rooms["grid"][0] == "#" * 14 and len(rooms["grid"]) == 7
    assert len(maps["custom_house"]["doorways"]) == 5
    # Maps go by their listed name (the dashboard's picker); the source says where it came from.
    assert rooms["source"].endswith("two_rooms.txt") and maps["bookstore"]["source"] == "bookstore"
    assert client.get("/api/health").json()["map"] == "two_rooms"


def test_fmea_lists_the_seven_causes_of_the_dissertation_high_centred_and_no_progress(client):
    rows = client.get("/api/fmea").json()
    assert {r["cause"] for r in rows} == {
        "doorway_boundary",
        "cable",
        "wheels_off_ground",
        "high_centred",
        "shear_cliff",
        "small_surface_change",
        "wheel_slippage",
        "semi_static_object",
        "no_progress",
    }
    flip = next(r for r in rows if r["cause"] == "wheels_off_ground")
    assert flip["solution"]["kind"] == "manual" and "upright" in flip["solution"]["message"]


def test_openapi_documents_every_route(client):
    assert client.get("/docs").status_code == 200
    paths = set(client.get("/openapi.json").json()["paths"])
    assert {
        "/api/health",
        "/api/maps",
        "/api/runs",
        "/api/runs/{run_id}",
        "/api/runs/current",
        "/api/runs/current/pause",
        "/api/runs/current/resume",
        "/api/runs/current/stop",
        "/api/runs/current/speed",
        "/api/runs/current/anomalies",
        "/api/runs/current/detections",
        "/api/runs/current/interventions",
        "/api/runs/current/tree",
        "/api/interventions/{intervention_id}/ack",
        "/api/fmea",
        "/api/anomaly-kinds",
    } <= paths


def test_dashboard_is_served_without_outside_assets(client):
    page = client.get("/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    for asset in ("/js/main.js", "/style.css"):
        assert client.get(asset).status_code == 200
        assert f'"{asset}"' in page.text
    assert "//cdn" not in page.text and "https://" not in page.text
    # Every ES module the page imports is served by the app too, and imports nothing from outside.
    static = Path(__file__).resolve().parents[2] / "static" / "js"
    modules = sorted(p.name for p in static.glob("*.js"))
    assert "main.js" in modules
    for name in modules:
        served = client.get(f"/js/{name}")
        assert served.status_code == 200 and "javascript" in served.headers["content-type"]
        assert "https://" not in served.text and "//cdn" not in served.text


# -- run lifecycle ---------------------------------------------------------------------------
def test_run_lifecycle_pause_resume_speed_stop_and_replace(client):
    first = start_paused(client, seed=3, pipeline=True, replan=False)
    assert (
        first["seed"] == 3 and first["replan"] is False and first["map"].endswith("two_rooms.txt")
    )
    assert first["map_name"] == "two_rooms"
    paused = client.get("/api/runs/current").json()
    time.sleep(0.2)
    assert client.get("/api/runs/current").json()["sim_time"] == paused["sim_time"]
    assert_error(client.post("/api/runs/current/pause"), 409, None, "already paused")

    resumed = client.post("/api/runs/current/resume")
    assert resumed.status_code == 200
    wait_for(client, lambda s: s["sim_time"] > paused["sim_time"])
    assert_error(client.post("/api/runs/current/resume"), 409, None, "not paused")

    assert client.put("/api/runs/current/speed", json={"speed": 5}).json()["speed"] == 5
    assert client.put("/api/runs/current/speed", json={"speed": "max"}).json()["speed"] == "max"
    for bad in (0, 51, "fast", None):
        assert_error(client.put("/api/runs/current/speed", json={"speed": bad}), 422, "speed")

    snap = client.get("/api/runs/current").json()
    for key in ("state", "detail", "sim_time", "coverage", "pose", "active_tree", "anomalies",
                "pending_interventions", "recoveries"):  # fmt: skip
        assert key in snap
    assert snap["pose"]["cell"] == [int(v) for v in snap["pose"]["cell"]]

    # A new run while one is active stops the old one, which is listed as stopped.
    second = client.post("/api/runs", json={"speed": 20})
    assert second.status_code == 201
    second_id = second.json()["id"]
    listed = {r["id"]: r for r in client.get("/api/runs").json()}
    assert listed[first["id"]]["state"] == "stopped" and listed[first["id"]]["ended_at"]
    assert client.get(f"/api/runs/{first['id']}").json()["state"] == "stopped"
    assert client.get("/api/runs/current").json()["id"] == second_id

    stopped = client.post("/api/runs/current/stop")
    assert stopped.status_code == 200 and stopped.json()["state"] == "stopped"
    for path in ("pause", "resume", "stop"):
        assert_error(client.post(f"/api/runs/current/{path}"), 409, None, "has ended")
    assert_error(client.get("/api/runs/no-such-run"), 404, "run_id", "no-such-run")


def test_run_request_errors_name_the_field(client):
    assert_error(client.post("/api/runs", json={"map": "atlantis"}), 422, "map", "atlantis")
    assert_error(client.post("/api/runs", json={"planner": "psychic"}), 422, "planner")
    assert_error(client.post("/api/runs", json={"speed": 0.5}), 422, "speed")
    assert_error(client.post("/api/runs", json={"seed": "x"}), 422, "seed")
    assert_error(client.post("/api/runs", json={"colour": "red"}), 422, "colour")
    assert_error(client.post("/api/runs", json={"detection": "psychic"}), 422, "detection")


def test_a_run_is_started_with_the_detection_mode_asked_for(client):
    sensed = client.post("/api/runs", json={"map": "two_rooms", "detection": "detectors"})
    assert sensed.status_code == 201, sensed.text
    plain = client.post("/api/runs", json={"map": "two_rooms"})
    assert plain.status_code == 201, plain.text
    for run, mode in ((sensed, "detectors"), (plain, "oracle")):
        detail = client.get(f"/api/runs/{run.json()['id']}").json()
        assert detail["scenario"]["detection"] == mode


def test_run_at_max_speed_docks_and_records_coverage(client):
    run = client.post("/api/runs", json={"speed": "max", "map": "two_rooms"}).json()
    assert run["map_name"] == "two_rooms" and run["map"].endswith("two_rooms.txt")
    done = wait_for(client, lambda s: s["state"] in ("docked", "error"), timeout=30)
    assert done["state"] == "docked", done["detail"]
    assert done["coverage"] == 1.0 and done["cleaned_cells"] == len(done["cleaned"])
    summary = client.get(f"/api/runs/{run['id']}").json()
    assert summary["state"] == "docked" and summary["coverage"] == pytest.approx(done["coverage"])
    assert_error(client.post("/api/runs/current/anomalies", json={"type": "flip"}), 409, None)


# -- anomalies ---------------------------------------------------------------------------------
def test_bad_anomaly_requests_are_422_and_leave_the_run_unchanged(client):
    start_paused(client)
    before = client.get("/api/runs/current").json()
    post = lambda body: client.post("/api/runs/current/anomalies", json=body)  # noqa: E731
    assert_error(post({"type": "doorway", "cell": [40, 2]}), 422, "cell", "outside the map")
    assert_error(post({"type": "doorway", "cell": [0, 0]}), 422, "cell", "inside a wall")
    assert_error(post({"type": "doorway", "cell": [2, 3]}), 422, "cell", "not a doorway")
    assert_error(post({"type": "doorway", "cell": [3, 1]}), 422, "cell", "dock")
    assert_error(post({"type": "lava"}), 422, "type")
    assert_error(post({"type": "cable", "start": [1, 2], "end": [2, 3]}), 422, "end", "diagonal")
    assert_error(post({"type": "cable", "start": [1, 2]}), 422, "end", "both")
    assert_error(post({"type": "cable", "start": [1, 5], "end": [1, 9]}), 422, "end", "wall")
    assert_error(post({"type": "cable", "start": [-1, 5], "end": [1, 5]}), 422, "start")
    assert_error(post({"type": "flip", "cell": [1, 1]}), 422, "cell")
    after = client.get("/api/runs/current").json()
    assert after["anomalies"] == before["anomalies"] == []
    assert after["state"] == "paused" and after["sim_time"] == before["sim_time"]


def test_anomalies_placed_by_cell_and_automatically(client):
    start_paused(client)
    door = client.post("/api/runs/current/anomalies", json={"type": "doorway", "cell": [4, 7]})
    assert door.status_code == 201, door.text
    assert door.json()["cells"] == DOOR_CELLS and door.json()["auto_placed"] is False
    snap = client.get("/api/runs/current").json()
    cable = client.post("/api/runs/current/anomalies", json={"type": "cable"})
    assert cable.status_code == 201, cable.text
    placed = cable.json()
    assert placed["auto_placed"] is True and "ahead" in placed["reason"]
    # Across the route: the cable crosses the route ahead, and lies along one row or column.
    assert set(map(tuple, placed["cells"])) & set(map(tuple, snap["route_ahead"][3:]))
    assert len({c[0] for c in placed["cells"]}) == 1 or len({c[1] for c in placed["cells"]}) == 1
    anomalies = {a["id"]: a for a in client.get("/api/runs/current").json()["anomalies"]}
    assert anomalies[door.json()["id"]]["cells"] == DOOR_CELLS
    assert anomalies[placed["id"]]["auto_placed"] is True
    # A cable by hand, in the other room (clear of the one placed on the route).
    again = client.post("/api/runs/current/anomalies", json={"type": "cable", "start": [1, 9],
                                                             "end": [1, 10]})  # fmt: skip
    assert again.status_code == 201 and again.json()["cells"] == [[1, 9], [1, 10]]


# -- detections, interventions, tree ---------------------------------------------------------
def test_detection_injection(client):
    start_paused(client)
    assert_error(
        client.post("/api/runs/current/detections", json={"cause": "gremlins"}),
        422,
        "cause",
        "gremlins",
    )
    assert_error(
        client.post("/api/runs/current/detections", json={"cause": "cable", "cells": [[0, 0]]}),
        422,
        "cells",
        "wall",
    )
    accepted = client.post("/api/runs/current/detections", json={"cause": "cable"})
    assert accepted.status_code == 202, accepted.text
    assert accepted.json()["cause"] == "cable" and len(accepted.json()["cells"]) == 1


def test_two_open_requests_are_listed_most_severe_first_and_acknowledged_one_by_one(client):
    client.post("/api/runs", json={"speed": "max"})
    wait_for(client, lambda s: s["cleaned_cells"] >= 3)
    # A manual row asks for help (permanent warning); a flip then asks too (permanent error).
    detection = {"cause": "semi_static_object", "cells": [[3, 3]]}
    assert client.post("/api/runs/current/detections", json=detection).status_code == 202
    wait_for(client, lambda s: s["pending_interventions"])
    client.post("/api/runs/current/detections", json={"cause": "wheels_off_ground"})
    snap = wait_for(client, lambda s: len(s["pending_interventions"]) == 2)
    pending = snap["pending_interventions"]
    assert [i["cause"] for i in pending] == ["wheels_off_ground", "semi_static_object"]
    assert pending[0]["severity"] == {"kind": "permanent", "level": "error"}
    listed = client.get("/api/runs/current/interventions").json()
    assert [i["id"] for i in listed] == [i["id"] for i in pending]
    assert client.post(f"/api/interventions/{pending[0]['id']}/ack").status_code == 200
    snap = client.get("/api/runs/current").json()
    assert [i["id"] for i in snap["pending_interventions"]] == [pending[1]["id"]]
    assert snap["detail"] == "awaiting_intervention"
    listed = client.get("/api/runs/current/interventions").json()
    assert [(i["id"], i["acknowledged"]) for i in listed] == [
        (pending[1]["id"], False),
        (pending[0]["id"], True),
    ]
    assert client.post(f"/api/interventions/{pending[1]['id']}/ack").status_code == 200
    wait_for(client, lambda s: s["state"] == "cleaning" and not s["pending_interventions"])


def test_tree_lists_every_node_with_its_parent(client):
    client.post("/api/runs", json={"speed": 2})
    wait_for(client, lambda s: s["state"] == "cleaning" and s["active_tree"])
    tree = client.get("/api/runs/current/tree").json()
    assert tree["tree"] == "vacuum_coverage"
    nodes = tree["nodes"]
    ids = {n["id"] for n in nodes}
    assert nodes[0]["parent"] is None and nodes[0]["name"] == "vacuum_coverage"
    assert all(n["parent"] in ids for n in nodes[1:])
    assert {n["status"] for n in nodes} <= {"INVALID", "RUNNING", "SUCCESS", "FAILURE"}
    assert "RUNNING" in {n["status"] for n in nodes}
    assert {"plan_route", "check_if_finished"} <= {n["name"] for n in nodes}


def test_flip_raises_an_intervention_that_is_acknowledged_once(client):
    client.post("/api/runs", json={"speed": "max"})
    wait_for(client, lambda s: s["cleaned_cells"] >= 3)
    assert client.post("/api/runs/current/anomalies", json={"type": "flip"}).status_code == 201
    snap = wait_for(client, lambda s: s["pending_interventions"], timeout=20)
    assert snap["detail"] == "awaiting_intervention"
    pending = snap["pending_interventions"][0]
    assert pending["cause"] == "wheels_off_ground" and "upright" in pending["message"].lower()
    listed = client.get("/api/runs/current/interventions").json()
    assert [i["id"] for i in listed if not i["acknowledged"]] == [pending["id"]]
    assert_error(client.post("/api/interventions/999/ack"), 404, "intervention_id", "999")
    ack = client.post(f"/api/interventions/{pending['id']}/ack")
    assert ack.status_code == 200 and ack.json()["acknowledged"] is True
    assert_error(client.post(f"/api/interventions/{pending['id']}/ack"), 409, None, "already")
    back = wait_for(client, lambda s: s["state"] == "cleaning" and not s["pending_interventions"])
    assert back["pose"]["tilt"] < 0.3
    # Righting the robot ended the flip: it is no longer listed as an anomaly in the world.
    assert not [a for a in back["anomalies"] if a["type"] == "flip"]
