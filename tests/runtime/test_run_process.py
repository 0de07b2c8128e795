"""A run in a process of its own (`RunProcess`): the same run as on a thread, its commands and
their errors across the pipe, its log records in this process, and a child that dies."""

from __future__ import annotations

import logging
import os
import signal
import time
from pathlib import Path

import pytest

from app.anomalies import AnomalyEntry, PlacementError
from app.maps import find_doorways, load_map
from app.pipeline.events import EventBus
from app.runtime import CellTaken, InterventionNotFound, Run, RunEnded, RunState
from app.runtime.process import LogForwarder, RunProcess, log_in_parent
from app.runtime.referee import FailureReason
from app.scenario import Scenario, ScenarioError

ROOT = Path(__file__).resolve().parents[2]
MAP = str(ROOT / "tests" / "api" / "two_rooms.txt")


def scenario(**fields) -> Scenario:
    return Scenario.from_dict({"map": MAP, "seed": 3, **fields})


def start(sc: Scenario, bus: EventBus | None = None) -> RunProcess:
    grid = load_map(sc.map)
    return RunProcess(
        sc, grid=grid, doorways=tuple(find_doorways(grid)), bus=bus or EventBus(history=0),
        fmea=None, max_anomalies=5,
    )  # fmt: skip


def wait_until(predicate, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def test_the_run_in_its_process_is_the_run_on_a_thread():
    sc = scenario(anomalies=[{"type": "flip", "at_s": 15.0}], auto_ack_s=3.0)
    events: list[str] = []
    bus = EventBus(history=0)
    bus.subscribe(lambda e: events.append(e.kind))
    remote = start(sc, bus)
    remote.start(None)
    assert remote.join(120)
    remote.shutdown()
    here = Run(sc).run_to_end()
    there = remote.result()
    assert there.success and here.success
    assert (there.sim_time_s, there.coverage, len(there.recoveries)) == (
        here.sim_time_s, here.coverage, len(here.recoveries),
    )  # fmt: skip
    assert remote.snapshot.state is RunState.DOCKED
    assert remote.snapshot.sim_time == pytest.approx(here.sim_time_s)
    # The events came over the pipe onto this process's bus, the end last.
    assert {"state_changed", "detection", "intervention_raised", "recovery_finished"} <= set(events)
    assert events[-1] == "run_finished"
    assert remote._process.exitcode == 0  # it left by itself once the run ended
    refused = remote.submit("pause")
    with pytest.raises(RunEnded):
        refused.result(5)


def test_commands_answer_across_the_pipe_and_their_errors_keep_their_fields():
    remote = start(scenario())
    try:
        remote.start(5.0)
        assert remote.submit("pause").result(10) is RunState.PAUSED
        # The snapshot showing the command's effect came before the answer.
        assert remote.snapshot.state is RunState.PAUSED
        sim_id = remote.submit("add_anomaly", AnomalyEntry.make("doorway", ((3, 7),))).result(10)
        assert [a.id for a in remote.snapshot.anomalies] == [sim_id]
        with pytest.raises(CellTaken) as taken:
            remote.submit("add_anomaly", AnomalyEntry.make("doorway", ((3, 7),))).result(10)
        assert tuple(taken.value.cell) in ((3, 7), (4, 7))
        with pytest.raises(PlacementError) as placement:
            remote.submit("place_on_route", "flip").result(10)
        assert placement.value.field == "type"
        with pytest.raises(InterventionNotFound):
            remote.submit("ack", 99).result(10)
        with pytest.raises(KeyError):
            remote.submit("no_such_command").result(10)
        assert remote.submit("resume").result(10) is RunState.CLEANING
    finally:
        remote.submit("stop").result(10)
        remote.shutdown()
    assert remote.snapshot.state is RunState.ERROR  # stopped by a person
    assert remote._process.exitcode == 0


def test_a_run_that_cannot_be_built_raises_here():
    with pytest.raises(ScenarioError, match="doorway"):
        start(scenario(anomalies=[{"type": "doorway", "cells": [[0, 0]]}]))


def test_a_child_that_dies_ends_its_run_in_error():
    finished = []
    bus = EventBus(history=0)
    bus.subscribe(lambda e: finished.append(e) if e.kind == "run_finished" else None)
    remote = start(scenario(), bus)
    remote.start(2.0)
    wait_until(lambda: remote.snapshot.sim_time > 1.0)
    os.kill(remote.pid, signal.SIGKILL)
    assert remote.join(10)
    snap = remote.snapshot
    assert snap.state is RunState.ERROR
    assert snap.failure_reason is FailureReason.INTERNAL_ERROR
    assert (
        snap.detail == "internal error: the simulation process ended (killed by signal 9 (SIGKILL))"
    )
    assert [e.state for e in finished] == ["error"] and not finished[0].success
    assert remote.result().failure_reason is FailureReason.INTERNAL_ERROR
    with pytest.raises(RunEnded):
        remote.submit("pause").result(5)
    remote.shutdown()  # nothing left to stop: returns at once


def test_a_record_logged_in_the_child_is_logged_here_with_its_traceback(caplog):
    class Link:
        sent: list = []

        def send(self, message):
            self.sent.append(message)

    link = Link()
    child_logger = logging.getLogger("app.runtime.run")
    handler = LogForwarder(link)
    try:
        raise ZeroDivisionError("a responder divided by zero")
    except ZeroDivisionError as exc:
        record = child_logger.makeRecord(
            child_logger.name, logging.ERROR, __file__, 1, "run on %s failed", ("x",), (
                type(exc), exc, exc.__traceback__,
            ),
        )  # fmt: skip
    handler.emit(record)
    ((kind, fields),) = link.sent
    assert kind == "log"
    import pickle

    with caplog.at_level(logging.ERROR, logger="app.runtime"):
        log_in_parent(pickle.loads(pickle.dumps(fields)))
    (got,) = [r for r in caplog.records if r.name == "app.runtime.run"]
    assert got.getMessage() == "run on x failed"
    assert (
        "Traceback" in got.exc_text
        and "ZeroDivisionError: a responder divided by zero" in got.exc_text
    )
