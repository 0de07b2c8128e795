"""RunStore alone: write and read back, paging, reopening, crash marking, bad and locked files.

A crash is a real one: a child process opens the store, writes, and kills itself with SIGKILL,
so nothing of the store's own shutdown runs.
"""

from __future__ import annotations

import logging
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from app.store import INTERRUPTED, RunStore, StoreError

ROOT = Path(__file__).resolve().parents[2]

ROW = {
    "map": "two_rooms", "map_name": "two_rooms", "seed": 0, "pipeline": True, "replan": True,
    "planner": "default", "speed": 5.0, "state": "idle", "detail": None, "started_at": 1000.0,
    "scenario": {"map": "two_rooms", "seed": 0},
}  # fmt: skip


def begin(store: RunStore, number: int, **fields) -> str:
    run_id = f"run-{number}"
    store.begin_run(run_id, number, **{**ROW, **fields})
    return run_id


def wait_for(predicate, timeout: float = 3.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.01)


@pytest.fixture
def path(tmp_path: Path) -> Path:
    return tmp_path / "data" / "runs.sqlite3"


def test_a_run_its_events_and_its_result_read_back(path):
    store = RunStore(path)
    assert path.exists() and store.last_number() == 0  # the folder is made on first use
    run_id = begin(store, 1)
    seqs = [store.add_event(run_id, "tick", float(i), 2000.0 + i, {"i": i}) for i in range(5)]
    store.add_event(run_id, "odd", 5.0, 2005.0, {"nan": float("nan"), "cells": [(1, 2)]})
    store.finish_run(
        run_id, state="docked", detail="route done", ended_at=2010.0, sim_time=5.0,
        coverage=1.0, result={"success": True},
    )  # fmt: skip
    assert store.flush()
    assert seqs == [1, 2, 3, 4, 5]
    run = store.get_run(run_id)
    assert run is not None
    assert (run["state"], run["ended_at"], run["coverage"], run["events"]) == (
        "docked", 2010.0, 1.0, 6,
    )  # fmt: skip
    assert run["scenario"] == ROW["scenario"] and run["result"] == {"success": True}
    assert run["pipeline"] is True and run["speed"] == 5.0 and run["events_dropped"] == 0
    events = store.events(run_id)
    assert [e["seq"] for e in events] == [1, 2, 3, 4, 5, 6]
    assert events[0] == {
        "seq": 1, "type": "tick", "run_id": run_id, "sim_time": 0.0, "wall_time": 2000.0,
        "data": {"i": 0},
    }  # fmt: skip
    assert events[-1]["data"] == {"nan": None, "cells": [[1, 2]]}  # strict JSON
    # A finished run takes no more events; nor does a run never begun.
    assert store.add_event(run_id, "late", 6.0, 2011.0, {}) is None
    assert store.add_event("run-9", "stray", 0.0, 0.0, {}) is None
    assert store.get_run("run-9") is None and store.events("run-9") == []
    store.close()


def test_a_live_runs_event_count_follows_each_commit(path):
    store = RunStore(path)
    first, second = begin(store, 1), begin(store, 2)
    for i in range(3):
        store.add_event(first, "tick", float(i), 2000.0 + i, {})
    assert store.flush()
    assert store.get_run(first)["events"] == 3  # counted once, then kept up
    for i in range(4):
        store.add_event(first, "tick", 3.0 + i, 2003.0 + i, {})
        store.add_event(second, "tick", float(i), 2000.0 + i, {})
    assert store.flush()
    assert (store.get_run(first)["events"], store.get_run(second)["events"]) == (7, 4)
    store.close()
    reopened = RunStore(path)
    assert reopened.get_run(first)["events"] == 7
    reopened.close()


def test_paging_runs_and_events(path):
    store = RunStore(path)
    for n in range(1, 8):
        begin(store, n, started_at=1000.0 + n)
    run_id = "run-3"
    for i in range(10):
        store.add_event(run_id, "tick", float(i), 0.0, {})
    store.flush()
    page, total = store.list_runs(limit=3, offset=2)
    assert total == 7 and [r["id"] for r in page] == ["run-3", "run-4", "run-5"]
    page, _ = store.list_runs(limit=2, newest_first=True)
    assert [r["id"] for r in page] == ["run-7", "run-6"]
    assert store.list_runs(limit=5, offset=7) == ([], 7)
    assert [e["seq"] for e in store.events(run_id, after_seq=4, limit=3)] == [5, 6, 7]
    assert [e["seq"] for e in store.events(run_id, after_seq=8)] == [9, 10]
    assert store.events(run_id, after_seq=10) == []
    store.close()


def test_reopening_keeps_everything_and_numbers_go_on(path):
    store = RunStore(path)
    run_id = begin(store, 1)
    store.add_event(run_id, "tick", 1.0, 0.0, {})
    store.finish_run(run_id, state="stopped", ended_at=1500.0)
    begin(store, 2)
    store.finish_run("run-2", state="error", ended_at=1600.0, result={"success": False})
    store.close()

    again = RunStore(path)
    assert again.last_number() == 2
    page, total = again.list_runs()
    assert total == 2 and [(r["id"], r["state"]) for r in page] == [
        ("run-1", "stopped"), ("run-2", "error"),
    ]  # fmt: skip
    assert len(again.events("run-1")) == 1
    again.close()


CRASH = """
import os, signal, sys
from app.store import RunStore
store = RunStore(sys.argv[1], commit_interval_s=60)
store.begin_run("run-1", 1, **{ROW!r})
store.finish_run("run-1", state="docked", ended_at=1100.0, result={{"success": True}})
store.begin_run("run-2", 2, **{ROW!r})
store.update_run("run-2", state="cleaning", coverage=0.25)
for i in range(20):
    store.add_event("run-2", "tick", 10.0 + i, 1200.0 + i, {{"i": i}})
store.flush()
# Queued after the last commit, with the next one a minute away: lost with the process.
store.add_event("run-2", "tick", 99.0, 1300.0, {{"i": 99}})
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_run_cut_off_by_a_crash_is_marked_interrupted_with_its_committed_events(path):
    code = CRASH.format(ROW=ROW)
    proc = subprocess.run([sys.executable, "-c", code, str(path)], cwd=ROOT, capture_output=True)
    assert proc.returncode == -9, proc.stderr

    store = RunStore(path)
    done, cut = store.get_run("run-1"), store.get_run("run-2")
    assert done is not None and cut is not None
    assert done["state"] == "docked"  # it had ended: left alone
    assert cut["state"] == INTERRUPTED and "cleaning" in cut["detail"]
    assert cut["ended_at"] is not None and cut["coverage"] == 0.25
    assert cut["sim_time"] == 29.0  # its last committed event
    assert [e["data"]["i"] for e in store.events("run-2")] == list(range(20))
    assert store.last_number() == 2
    store.close()
    # Marked once: reopening again changes nothing.
    store = RunStore(path)
    assert store.get_run("run-2") == cut
    store.close()


def test_commits_within_the_interval_and_at_once_when_urgent(path):
    store = RunStore(path, commit_interval_s=0.5)
    run_id = begin(store, 1)
    store.flush()
    store.add_event(run_id, "tick", 1.0, 0.0, {})
    time.sleep(0.2)
    assert store.get_run(run_id)["events"] == 0  # waits for the interval...
    wait_for(lambda: store.get_run(run_id)["events"] == 1, timeout=1.0)  # ...not longer
    store.close()

    store = RunStore(path, commit_interval_s=30)
    run_id = begin(store, 2)
    store.flush()
    store.add_event(run_id, "state_changed", 1.0, 0.0, {"state": "cleaning"}, urgent=True)
    wait_for(lambda: store.get_run(run_id)["events"] == 1, timeout=1.0)
    store.update_run(run_id, state="paused")
    wait_for(lambda: store.get_run(run_id)["state"] == "paused", timeout=1.0)
    store.close()


def test_progress_of_a_watched_run_is_saved_with_each_commit(path):
    store = RunStore(path, commit_interval_s=0.1)
    run_id = begin(store, 1)
    store.flush()
    progress = {"sim_time": 0.0, "coverage": 0.0}
    store.watch(run_id, lambda: dict(progress))
    progress.update(sim_time=12.5, coverage=0.4)
    wait_for(lambda: store.get_run(run_id)["sim_time"] == 12.5)
    store.finish_run(run_id, state="docked", ended_at=2000.0, sim_time=20.0, coverage=1.0)
    progress.update(sim_time=99.0)  # no longer asked once the run has finished
    store.flush()
    time.sleep(0.3)
    assert (store.get_run(run_id)["sim_time"], store.get_run(run_id)["coverage"]) == (20.0, 1.0)
    store.close()


def test_a_full_queue_drops_and_counts_events_and_never_blocks(path, caplog):
    store = RunStore(path, queue_size=10)
    run_id = begin(store, 1)
    store.flush()
    # Hold the store's database lock, as a long commit would: the writer stalls in its next
    # commit and the queue fills behind it.
    with store._db_lock:
        store.add_event(run_id, "first", 0.0, 0.0, {}, urgent=True)
        time.sleep(0.2)
        t0 = time.perf_counter()
        with caplog.at_level(logging.WARNING, logger="app.store"):
            for i in range(1000):
                store.add_event(run_id, "tick", float(i), 0.0, {})
        elapsed = time.perf_counter() - t0
    assert elapsed < 0.5, elapsed  # a thousand puts on a full queue: no waiting
    assert store.dropped >= 1000 - 10
    assert "dropped" in caplog.text
    store.flush()
    run = store.get_run(run_id)
    assert run["events_dropped"] == store.dropped
    assert run["events"] + run["events_dropped"] == 1001  # the gaps in seq are the drops
    store.close()


def test_a_corrupt_file_is_refused_and_left_as_it_is(path):
    path.parent.mkdir(parents=True)
    path.write_bytes(b"these are not the pages you are looking for\n" * 200)
    before = path.read_bytes()
    with pytest.raises(StoreError, match="not a readable database") as info:
        RunStore(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    assert path.read_bytes() == before

    # A real history with pages overwritten in its middle.
    path.unlink()
    store = RunStore(path)
    run_id = begin(store, 1)
    for i in range(2000):
        store.add_event(run_id, "tick", float(i), 0.0, {"padding": "x" * 100})
    store.close()
    data = bytearray(path.read_bytes())
    assert len(data) > 16 * 4096
    data[4 * 4096 : 12 * 4096] = b"\xa5" * (8 * 4096)
    path.write_bytes(bytes(data))
    with pytest.raises(StoreError, match="corrupt|not a readable"):
        RunStore(path)
    assert path.read_bytes() == bytes(data)


def test_a_database_of_something_else_is_refused(path):
    path.parent.mkdir(parents=True)
    other = sqlite3.connect(path)
    other.execute("CREATE TABLE recipes (name TEXT)")
    other.commit()
    other.close()
    with pytest.raises(StoreError, match="something else"):
        RunStore(path)


def test_a_locked_file_is_refused_until_its_owner_lets_go(path):
    first = RunStore(path)
    t0 = time.monotonic()
    with pytest.raises(StoreError, match="locked by another process"):
        RunStore(path, lock_timeout_s=0.2)
    assert time.monotonic() - t0 < 3
    first.close()
    RunStore(path).close()

    # Locked by any other SQLite user, not just another store.
    other = sqlite3.connect(path, isolation_level=None)
    other.execute("BEGIN EXCLUSIVE")
    with pytest.raises(StoreError, match="locked"):
        RunStore(path, lock_timeout_s=0.2)
    other.execute("ROLLBACK")
    other.close()
    RunStore(path).close()


def test_an_unusable_folder_is_one_sentence(tmp_path):
    blocker = tmp_path / "data"
    blocker.write_text("a file where the folder should be")
    with pytest.raises(StoreError, match="cannot create the folder"):
        RunStore(blocker / "runs.sqlite3")
