"""Run history over the API: paging runs and events, restarts, and a server killed mid-run.

The first tests run servers in this process (tests/api/conftest.py); the last ones start the
real command line, `python -m app serve`, kill it with SIGKILL in the middle of a run and start
it again on the same data folder.
"""

from __future__ import annotations

import gc
import json
import os
import signal
import subprocess
import sys
import time
import weakref
from pathlib import Path

import httpx
from websockets.sync.client import connect

from app.api.service import RunService

ROOT = Path(__file__).resolve().parents[2]
TEST_MAP = Path(__file__).parent / "two_rooms.txt"
EVENT_KEYS = ("type", "run_id", "sim_time", "wall_time", "data")


def wait_until(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout} s")
        time.sleep(0.05)


def all_events(c: httpx.Client, run_id: str, page: int) -> list[dict]:
    """Every stored event of a run, read `page` at a time."""
    events: list[dict] = []
    while True:
        after = events[-1]["seq"] if events else 0
        got = c.get(f"/api/runs/{run_id}/events", params={"after_seq": after, "limit": page})
        assert got.status_code == 200, got.text
        events += got.json()
        if len(got.json()) < page:
            return events


def test_runs_and_their_events_are_paged_and_match_the_websocket(serve, settings_for_tests):
    with (
        serve(settings_for_tests()) as base,
        httpx.Client(base_url=base, timeout=30) as c,
        connect(base.replace("http://", "ws://") + "/api/events") as ws,
    ):
        ws.recv(timeout=5)  # hello
        first = c.post("/api/runs", json={"speed": "max"}).json()
        sent: list[dict] = []
        while not sent or sent[-1]["type"] != "run_finished":
            message = json.loads(ws.recv(timeout=30))
            if message["type"] not in ("hello", "snapshot", "dropped"):
                sent.append(message)
        second = c.post("/api/runs", json={"speed": 5}).json()
        third = c.post("/api/runs", json={"speed": 5}).json()  # stops the second

        listed = c.get("/api/runs")
        assert listed.headers["X-Total-Count"] == "3"
        states = [(r["id"], r["state"]) for r in listed.json()]
        assert states[:2] == [(first["id"], "docked"), (second["id"], "stopped")]
        assert states[2][0] == third["id"] and states[2][1] in ("idle", "cleaning")  # live
        page = c.get("/api/runs", params={"limit": 1, "offset": 1})
        assert [r["id"] for r in page.json()] == [second["id"]]
        assert page.headers["X-Total-Count"] == "3"
        newest = c.get("/api/runs", params={"order": "newest", "limit": 2}).json()
        assert [r["id"] for r in newest] == [third["id"], second["id"]]

        run = c.get(f"/api/runs/{first['id']}").json()
        assert run["state"] == "docked" and run["coverage"] == 1.0 and run["ended_at"]
        assert run["result"]["success"] is True and run["result"]["state"] == "docked"
        assert run["scenario"]["map"] == str(TEST_MAP)
        assert run["events"] == len(sent) and run["events_dropped"] == 0
        assert c.get(f"/api/runs/{third['id']}").json()["result"] is None  # still going

        # What the history kept is what the websocket sent, paged in any size.
        stored = all_events(c, first["id"], page=3)
        assert [e["seq"] for e in stored] == list(range(1, len(sent) + 1))
        assert [{k: e[k] for k in EVENT_KEYS} for e in stored] == sent
        assert all_events(c, first["id"], page=500) == stored

        for path, field in [
            ("/api/runs/run-99", "run_id"),
            ("/api/runs/run-99/events", "run_id"),
        ]:
            answer = c.get(path)
            assert answer.status_code == 404 and answer.json()["field"] == field
        for params, field in [
            ({"limit": 0}, "limit"), ({"limit": 1001}, "limit"), ({"offset": -1}, "offset"),
            ({"order": "sideways"}, "order"),
        ]:  # fmt: skip
            answer = c.get("/api/runs", params=params)
            assert answer.status_code == 422 and answer.json()["field"] == field
        for params, field in [({"after_seq": -1}, "after_seq"), ({"limit": 0}, "limit")]:
            answer = c.get(f"/api/runs/{first['id']}/events", params=params)
            assert answer.status_code == 422 and answer.json()["field"] == field


def test_the_live_runs_detail_counts_its_committed_events(serve, settings_for_tests):
    # Read from memory while the run goes (no query behind the history's commits): the same
    # count a page of its stored events gives.
    with serve(settings_for_tests()) as base, httpx.Client(base_url=base, timeout=30) as c:
        run = c.post("/api/runs", json={"speed": 5}).json()
        c.post("/api/runs/current/anomalies", json={"type": "flip"})
        c.post("/api/runs/current/pause")
        deadline = time.monotonic() + 10
        while True:
            detail = c.get(f"/api/runs/{run['id']}").json()
            stored = all_events(c, run["id"], page=500)
            if detail["events"] == len(stored) and detail["events"] > 0:
                break
            assert time.monotonic() < deadline, (detail["events"], len(stored))
            time.sleep(0.2)
        assert detail["result"] is None and detail["events_dropped"] == 0
        assert detail["state"] == "paused"


def test_history_survives_a_restart_and_ids_go_on(serve, settings_for_tests, tmp_path):
    with serve(settings_for_tests(data_dir=tmp_path)) as base:
        assert httpx.post(f"{base}/api/runs", json={"speed": 5}).json()["id"] == "run-1"
        assert httpx.post(f"{base}/api/runs", json={"speed": 5}).json()["id"] == "run-2"
    # The shutdown stopped run-2; a new server on the same folder sees both.
    with serve(settings_for_tests(data_dir=tmp_path)) as base, httpx.Client(base_url=base) as c:
        assert c.get("/api/health").json()["run_id"] is None
        runs = c.get("/api/runs").json()
        assert [(r["id"], r["state"]) for r in runs] == [("run-1", "stopped"), ("run-2", "stopped")]
        assert all(r["ended_at"] for r in runs)
        assert c.post("/api/runs", json={"speed": 5}).json()["id"] == "run-3"
        assert c.get("/api/runs").headers["X-Total-Count"] == "3"


def test_a_finished_run_leaves_memory(serve, settings_for_tests):
    settings = settings_for_tests()
    service = RunService(settings)
    with serve(settings, service=service) as base, httpx.Client(base_url=base, timeout=30) as c:
        first = c.post("/api/runs", json={"speed": 5}).json()
        gone = weakref.ref(service._current.run)  # type: ignore[union-attr]
        c.post("/api/runs", json={"speed": 5})
        c.post("/api/runs/current/stop")
        gc.collect()
        assert gone() is None
        assert c.get(f"/api/runs/{first['id']}").json()["state"] == "stopped"  # from the file


# -- the real command line, killed ---------------------------------------------------------------
def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(data_dir: Path, log: Path) -> tuple[subprocess.Popen, str]:
    port = free_port()
    env = {**os.environ, "VACUUM_DATA_DIR": str(data_dir), "VACUUM_VIEWER": "false"}
    command = [
        sys.executable, "-m", "app", "serve", "--port", str(port),
        "--viser-port", str(free_port()), "--map", str(TEST_MAP),
    ]  # fmt: skip
    with log.open("w") as err:
        proc = subprocess.Popen(command, cwd=ROOT, env=env, stdout=err, stderr=err)
    return proc, f"http://127.0.0.1:{port}"


def wait_for_health(proc: subprocess.Popen, base: str) -> None:
    def up() -> bool:
        assert proc.poll() is None, f"server exited with {proc.returncode}"
        try:
            return httpx.get(f"{base}/api/health", timeout=1).status_code == 200
        except httpx.HTTPError:
            return False

    wait_until(up, 60, "server answering /api/health")


def serve_fails(data_dir: Path) -> tuple[int, list[str]]:
    """Exit status and stderr lines of a server that should refuse to start."""
    env = {**os.environ, "VACUUM_DATA_DIR": str(data_dir), "VACUUM_VIEWER": "false"}
    command = [
        sys.executable, "-m", "app", "serve", "--port", str(free_port()),
        "--viser-port", str(free_port()), "--map", str(TEST_MAP),
    ]  # fmt: skip
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    return done.returncode, done.stderr.strip().splitlines()


def test_kill_9_mid_run_keeps_finished_runs_and_marks_the_cut_run_interrupted(tmp_path):
    data = tmp_path / "data"
    proc, base = start_server(data, tmp_path / "first.log")
    try:
        wait_for_health(proc, base)
        with httpx.Client(base_url=base, timeout=30) as c:
            done = c.post("/api/runs", json={"speed": "max"}).json()
            wait_until(lambda: c.get("/api/runs/current").json()["state"] == "docked", 30, "docked")
            cut = c.post("/api/runs", json={"speed": 1}).json()
            events_url = f"/api/runs/{cut['id']}/events"
            wait_until(lambda: len(c.get(events_url).json()) >= 3, 10, "slow run's events")
            # Long enough for a commit of its progress, not for the run to end.
            time.sleep(1.5)
            seen = c.get(events_url).json()
            sim_time_seen = c.get("/api/runs/current").json()["sim_time"]
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()

    proc, base = start_server(data, tmp_path / "second.log")
    try:
        wait_for_health(proc, base)
        with httpx.Client(base_url=base, timeout=30) as c:
            runs = {r["id"]: r for r in c.get("/api/runs").json()}
            assert list(runs) == [done["id"], cut["id"]]
            assert runs[done["id"]]["state"] == "docked" and runs[done["id"]]["coverage"] == 1.0
            assert c.get(f"/api/runs/{done['id']}").json()["result"]["success"] is True
            interrupted = c.get(f"/api/runs/{cut['id']}").json()
            assert interrupted["state"] == "interrupted", interrupted
            assert "cleaning" in interrupted["detail"] and interrupted["ended_at"]
            assert interrupted["result"] is None
            assert 0 < interrupted["sim_time"] <= sim_time_seen + 2.0
            stored = all_events(c, cut["id"], page=100)
            assert stored[: len(seen)] == seen  # every event committed before the kill
            assert c.post("/api/runs", json={"speed": 5}).json()["id"] == "run-3"

        # A second server on the same folder is refused while this one holds it.
        status, lines = serve_fails(data)
        assert status == 2 and len(lines) == 1, lines
        assert "locked by another process" in lines[0]
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=15) == 0
    finally:
        if proc.poll() is None:
            proc.kill()


def test_a_corrupt_history_stops_the_server_with_one_line(tmp_path):
    history = tmp_path / "runs.sqlite3"
    history.write_bytes(b"\x00garbage, not a database\n" * 500)
    before = history.read_bytes()
    status, lines = serve_fails(tmp_path)
    assert status == 2 and len(lines) == 1, lines
    assert "not a readable database" in lines[0] and str(history) in lines[0]
    assert history.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs.sqlite3"]
