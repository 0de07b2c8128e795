"""A person asked for help about a sensed cable takes away the cable they find there.

A sensed detection names no anomaly (the pipeline never knows the sim's ids), so the person's
side of the run looks where they were sent: the detection's cells and the robot's.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.pipeline.behaviour.recovery_trees import known_tree_names
from app.pipeline.recovery.fmea import FmeaTable
from app.runtime import Run
from app.scenario import Scenario

ROOT = Path(__file__).resolve().parents[2]
MAP = str(ROOT / "tests" / "api" / "two_rooms.txt")
CABLE = [[1, 10], [2, 10], [3, 10]]


def cable_asks_a_person() -> FmeaTable:
    data = json.loads((ROOT / "fmea.json").read_text())
    for row in data["rows"]:
        if row["cause"] == "cable":
            row["solution"] = {"kind": "manual", "message": "Move the cable, then acknowledge"}
    return FmeaTable.from_dict(data, known_trees=known_tree_names())


def acknowledged_run(sent_to: list[list[int]]) -> Run:
    scenario = Scenario.from_dict(
        {
            "map": MAP,
            "pipeline": True,
            "detection": "detectors",
            "auto_ack_s": 1,
            "anomalies": [{"type": "cable", "cells": CABLE}],
        }
    )
    run = Run(scenario, fmea=cable_asks_a_person())
    for _ in range(5):
        run.tick()
    run.submit("inject_detection", "cable", sent_to)
    for _ in range(200):
        run.tick()
        if any(i["acked_at"] is not None for i in run.interventions):
            break
    assert [i["acked_by"] for i in run.interventions] == ["auto"]
    return run


@pytest.mark.parametrize(("sent_to", "taken"), [([[2, 10]], True), ([[4, 2]], False)])
def test_the_person_takes_the_cable_only_where_they_were_sent(sent_to, taken):
    run = acknowledged_run(sent_to)
    cables = [a for a in run.sim.anomalies() if a.kind == "cable"]
    assert (not cables) is taken
    removed = [e for e in run.bus.history("anomaly_changed") if e.action == "removed"]
    assert bool(removed) is taken
