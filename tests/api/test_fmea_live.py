"""The FMEA table edited live: PUT /api/fmea, PATCH /api/fmea/{cause}, DELETE /api/fmea.

An edit answers the live run's next detection, is an `fmea_changed` event of that run, and is
kept in the run history (fmea.json is never written); errors name the row and the field; a
row of a cause of the operator's own is answered when the injector fires it.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

ROOT_FMEA = Path(__file__).resolve().parents[2] / "fmea.json"
MESSAGE = "Mind the step: carry the robot down"


@pytest.fixture(autouse=True)
def _bundled_table_again(server: str) -> Iterator[None]:
    """Every test starts from the bundled table and leaves it so."""
    httpx.delete(f"{server}/api/fmea", timeout=30).raise_for_status()
    yield
    httpx.delete(f"{server}/api/fmea", timeout=30).raise_for_status()


def wait_for(what: Callable[[], Any], message: str, timeout: float = 20) -> Any:
    deadline = time.monotonic() + timeout
    while not (found := what()):
        assert time.monotonic() < deadline, message
        time.sleep(0.02)
    return found


def stored_events(client: httpx.Client, run_id: str, kind: str) -> list[dict]:
    events = client.get(f"/api/runs/{run_id}/events").json()
    return [e for e in events if e["type"] == kind]


def pending(client: httpx.Client) -> list[dict]:
    return client.get("/api/runs/current").json()["pending_interventions"]


def test_a_patched_solution_answers_the_next_detection_and_is_an_event(client):
    run_id = client.post("/api/runs", json={"speed": 20}).json()["id"]
    before = {r["cause"]: r for r in client.get("/api/fmea").json()}["shear_cliff"]
    assert before["solution"]["tree"] == "retreat_and_navigate_around"

    patched = client.patch(
        "/api/fmea/shear_cliff", json={"solution": {"kind": "manual", "message": MESSAGE}}
    )
    assert patched.status_code == 200, patched.text
    assert patched.json() == {**before, "solution": {"kind": "manual", "message": MESSAGE,
                                                      "tree": None}}  # fmt: skip
    listed = {r["cause"]: r for r in client.get("/api/fmea").json()}
    assert listed["shear_cliff"] == patched.json()

    injected = client.post("/api/runs/current/detections", json={"cause": "shear_cliff"})
    assert injected.status_code == 202, injected.text
    (asked,) = wait_for(lambda: pending(client), "no intervention raised")
    assert asked["message"] == MESSAGE and asked["cause"] == "shear_cliff"

    (changed,) = wait_for(lambda: stored_events(client, run_id, "fmea_changed"), "no event")
    assert changed["data"] == {
        "cause": "shear_cliff",
        "change": "changed",
        "fields": ["solution"],
        "old_solution": {"kind": "bt", "tree": "retreat_and_navigate_around"},
        "new_solution": {"kind": "manual", "message": MESSAGE},
    }
    (detected,) = wait_for(lambda: stored_events(client, run_id, "detection"), "no detection")
    assert detected["seq"] > changed["seq"]
    assert detected["data"]["fmea_row"] == {
        "cause": "shear_cliff",
        "solution": {"kind": "manual", "message": MESSAGE},
    }
    # The same PATCH again changes nothing and says nothing.
    again = client.patch(
        "/api/fmea/shear_cliff", json={"solution": {"kind": "manual", "message": MESSAGE}}
    )
    assert again.status_code == 200 and again.json() == patched.json()
    client.post("/api/runs/current/pause").raise_for_status()  # an event committed after it
    wait_for(lambda: stored_events(client, run_id, "state_changed")[-1]["data"]["state"]
             == "paused", "pause not stored")  # fmt: skip
    assert len(stored_events(client, run_id, "fmea_changed")) == 1


def test_errors_name_the_row_and_the_field_and_change_nothing(client):
    rows = client.get("/api/fmea").json()

    def put(edit) -> httpx.Response:
        body = json.loads(json.dumps(rows))
        edit(body)
        return client.put("/api/fmea", json=body)

    cases = [
        (lambda b: b[1]["solution"].update(tree="wiggle_free"), "1.solution.tree",
         r"row 1 (cable)", "unknown tree 'wiggle_free'"),
        (lambda b: b[2].update(cause=""), "2.cause", "row 2 ()", "non-empty"),
        (lambda b: b.append(dict(b[0])), f"{len(rows)}.cause",
         f"row {len(rows)} (doorway_boundary)", "already answered by row 0"),
        (lambda b: b[3].update(cause="Not A Name"), "3.cause", "row 3 (Not A Name)",
         "not a cause name"),
        (lambda b: b[4]["severity"].update(level="fatal"), "4.severity.level",
         "row 4 (small_surface_change)", "'fatal'"),
        (lambda b: b[5].pop("solution"), "5.solution", "row 5 (wheel_slippage)", "missing"),
    ]  # fmt: skip
    for edit, field, row, reason in cases:
        answer = put(edit)
        assert answer.status_code == 422, answer.text
        body = answer.json()
        assert body["field"] == field, body
        assert row in body["detail"] and reason in body["detail"], body
    not_a_list = client.put("/api/fmea", json={"rows": rows})
    assert not_a_list.status_code == 422 and not_a_list.json()["field"] == "body"

    bad_tree = client.patch("/api/fmea/cable", json={"solution": {"kind": "bt", "tree": "nope"}})
    assert bad_tree.status_code == 422
    assert bad_tree.json()["field"] == "solution.tree"
    assert "row 1 (cable)" in bad_tree.json()["detail"]
    renamed = client.patch("/api/fmea/cable", json={"cause": "rope"})
    assert renamed.status_code == 422 and renamed.json()["field"] == "cause"
    extra = client.patch("/api/fmea/cable", json={"colour": "red"})
    assert extra.status_code == 422 and extra.json()["field"] == "colour"
    missing = client.patch("/api/fmea/lava", json={"solution": {"kind": "manual", "message": "x"}})
    assert missing.status_code == 404 and missing.json()["field"] == "cause"

    # A client's long strings are not echoed whole.
    for edit in (lambda b: b[0].update(cause="x" * 20_000),
                 lambda b: b[0].update({"k" * 20_000: 1}),
                 lambda b: b[1]["solution"].update(tree="t" * 20_000)):  # fmt: skip
        answer = put(edit)
        assert answer.status_code == 422 and len(answer.content) < 1500, answer.text[:300]
        assert len(answer.json()["field"]) <= 64

    assert client.get("/api/fmea").json() == rows


def test_a_custom_cause_is_answered_when_the_injector_fires_it(client):
    rows = client.get("/api/fmea").json()
    sock = {
        "abnormal_skill": "navigate",
        "affected_subsystem": "environment issue",
        "cause": "sock_under_sofa",
        "solution": {"kind": "manual", "message": "Fish the sock out"},
        "severity": {"kind": "permanent", "level": "warning"},
    }
    client.post("/api/runs", json={"speed": 20}).raise_for_status()
    unknown = client.post("/api/runs/current/detections", json={"cause": "sock_under_sofa"})
    assert unknown.status_code == 422 and unknown.json()["field"] == "cause"

    answer = client.put("/api/fmea", json=[*rows, sock])
    assert answer.status_code == 200, answer.text
    assert answer.json()[-1] == {**sock, "solution": {**sock["solution"], "tree": None}}
    fired = client.post("/api/runs/current/detections", json={"cause": "sock_under_sofa"})
    assert fired.status_code == 202, fired.text
    (asked,) = wait_for(lambda: pending(client), "no intervention raised")
    assert (asked["cause"], asked["message"]) == ("sock_under_sofa", "Fish the sock out")

    # Removed again, the cause is unknown to the injector once more.
    assert client.put("/api/fmea", json=rows).status_code == 200
    gone = client.post("/api/runs/current/detections", json={"cause": "sock_under_sofa"})
    assert gone.status_code == 422


def test_the_trees_a_row_may_name(client):
    trees = {t["name"]: t["responder"] for t in client.get("/api/recovery-trees").json()}
    assert trees["move_cable"] is True and trees["perpendicular_alignment_to_doorway"] is True
    assert trees["retreat_and_navigate_around"] is True
    assert trees["perpendicular_alignment_and_speed"] is True
    assert trees["vacuum_coverage"] is False  # a tree no FMEA row is answered with
    rows = client.get("/api/fmea").json()
    assert {r["solution"]["tree"] for r in rows if r["solution"]["kind"] == "bt"} <= set(trees)


def test_edits_are_kept_in_the_run_history_not_in_fmea_json(serve, settings_for_tests):
    bundled = ROOT_FMEA.read_bytes()
    settings = settings_for_tests()
    change = {"solution": {"kind": "manual", "message": MESSAGE}}
    with serve(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        assert client.patch("/api/fmea/shear_cliff", json=change).status_code == 200
    assert ROOT_FMEA.read_bytes() == bundled
    with serve(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        row = next(r for r in client.get("/api/fmea").json() if r["cause"] == "shear_cliff")
        assert row["solution"]["message"] == MESSAGE
        # DELETE forgets the edits: the file's table again, after a restart too.
        reset = client.delete("/api/fmea")
        assert reset.status_code == 200
        assert [r["solution"] for r in reset.json()] == [
            {"tree": None, "message": None, **r["solution"]} for r in json.loads(bundled)["rows"]
        ]
    with serve(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        row = next(r for r in client.get("/api/fmea").json() if r["cause"] == "shear_cliff")
        assert row["solution"]["kind"] == "bt"
        # A table of no rows is an edit too (every detection is then no_fmea_row).
        assert client.put("/api/fmea", json=[]).json() == []
    with serve(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        assert client.get("/api/fmea").json() == []
