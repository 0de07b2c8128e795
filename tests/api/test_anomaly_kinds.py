"""The anomaly-kind registry: one object per kind, and a kind added from a test alone.

The test-only kind `test_cord` (a short cord across two cells, built with the cable's physics)
is registered by this file only; it then goes through scenario parsing, map validation, a
headless run, the API's kind list, placement by cell and on the route, and the snapshot,
without any other module knowing it exists.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import httpx
import pytest

from app.anomalies import (
    ANOMALY_KINDS,
    AnomalyEntry,
    AnomalyKind,
    Drawing,
    KindContext,
    Placement,
    PlacementError,
    PlacementRequest,
)
from app.anomalies.base import check_request_cell
from app.anomalies.cable import Cable, validate_cable
from app.maps import Cell, GridMap
from app.pipeline.detection.base import Cause
from app.runtime import Run
from app.runtime.referee import FailureReason
from app.scenario import Scenario, ScenarioError, check_against_map

ROOT = Path(__file__).resolve().parents[2]
ROOT_FMEA = json.loads((ROOT / "fmea.json").read_text())
MAP = str(Path(__file__).parent / "two_rooms.txt")


class TestCord(AnomalyKind):
    """A cord across a cell and its right-hand neighbour."""

    name: ClassVar[str] = "test_cord"
    label: ClassVar[str] = "Test cord"
    description: ClassVar[str] = "A two-cell cord, registered by a test"
    placement: ClassVar = "cell"
    cells_from: ClassVar = "reachable"
    max_cells: ClassVar[int] = 1
    auto_place: ClassVar[bool] = True
    cause: ClassVar[str] = "cable"
    failure_label: ClassVar[str] = "stuck_on_cable"
    colour: ClassVar[str] = "#7c3aed"
    cells_key: ClassVar[str | None] = "cell"

    def sim_spec(self, entry: AnomalyEntry, *, validate_on: GridMap | None = None) -> Cable:
        (r, c) = entry.cells[0]
        spec = Cable(cells=((r, c), (r, c + 1)))
        if validate_on is not None:
            validate_cable(validate_on, spec)
        return spec

    def covered_cells(self, ctx: KindContext, entry: AnomalyEntry) -> tuple[Cell, ...]:
        (r, c) = entry.cells[0]
        return ((r, c), (r, c + 1))

    def place(self, ctx: KindContext, request: PlacementRequest) -> Placement:
        assert request.cell is not None
        cell = check_request_cell(ctx.grid, request.cell, "cell")
        check_request_cell(ctx.grid, (cell[0], cell[1] + 1), "cell")
        entry = AnomalyEntry.make(self.name, (cell,))
        return Placement(entry, self.covered_cells(ctx, entry), f"cord at {list(cell)}")

    def place_on_route(
        self, ctx: KindContext, route: Sequence[Cell], *, at_s: float | None = None
    ) -> Placement:
        for i, (r, c) in enumerate(route[3:], start=3):
            if ctx.grid.is_reachable((r, c + 1)) and (r, c + 1) != ctx.grid.dock:
                entry = AnomalyEntry.make(self.name, ((r, c),), at_s=at_s)
                return Placement(entry, self.covered_cells(ctx, entry), f"{i} cells ahead")
        raise PlacementError("type: nowhere on the route", field="type")

    def drawing(self, active: Any) -> Drawing:
        vertices = getattr(active, "vertices", None)
        if vertices is None:
            return Drawing()
        return Drawing(polylines=(tuple(tuple(float(v) for v in p) for p in vertices),))


@pytest.fixture
def cord(monkeypatch):
    kind = TestCord()
    monkeypatch.setitem(ANOMALY_KINDS, kind.name, kind)
    return kind


def test_each_kind_is_registered_under_its_one_name():
    assert list(ANOMALY_KINDS) == [
        "doorway",
        "cable",
        "flip",
        "box",
        "cliff",
        "slippery_patch",
        "object",
        "rug",
    ]
    fmea_causes = {row["cause"] for row in ROOT_FMEA["rows"]}
    for name, kind in ANOMALY_KINDS.items():
        assert kind.name == name
        assert kind.cause in fmea_causes and Cause(kind.cause)
        assert FailureReason(kind.failure_label)
        described = kind.describe()
        assert described["name"] == name and described["placement"] in (
            "cell", "straight_run", "none",
        )  # fmt: skip


def test_a_test_kind_parses_validates_and_round_trips_in_a_scenario(cord):
    data = {"map": MAP, "anomalies": [{"type": "test_cord", "cell": [1, 3], "at_s": 2.0}]}
    scenario = Scenario.from_dict(data)
    (entry,) = scenario.anomalies
    assert entry == AnomalyEntry.make("test_cord", ((1, 3),), at_s=2.0)
    assert Scenario.from_dict(scenario.to_dict()) == scenario
    with pytest.raises(ScenarioError, match="unknown field 'anomalies\\[0\\].cells'"):
        Scenario.from_dict({"map": MAP, "anomalies": [{"type": "test_cord", "cells": []}]})
    walled = Scenario.from_dict({"map": MAP, "anomalies": [{"type": "test_cord",
                                                                  "cell": [1, 6]}]})  # fmt: skip
    with pytest.raises(ScenarioError, match=r"anomalies\[0\].cell: cable: cell \(1, 7\)"):
        check_against_map(walled, GridMap.from_text(Path(MAP).read_text()))


def test_a_test_kind_enters_a_headless_run_and_its_snapshot(cord):
    scenario = Scenario.from_dict(
        {"map": MAP, "pipeline": False,
         "anomalies": [{"type": "test_cord", "cell": [1, 3], "at_s": 0.5}]}
    )  # fmt: skip
    run = Run(scenario)
    run.tick()
    assert run.snapshot.anomalies == ()
    while run.sim.sim_time < 0.6:
        run.tick()
    (state,) = run.snapshot.anomalies
    assert state.type == "test_cord" and state.cells == ((1, 3), (1, 4))
    (line,) = state.drawing.polylines
    assert len(line) > 2  # the real cable of the sim, drawn from its live vertices
    assert [a.kind for a in run.sim.anomalies()] == ["cable"]


def test_a_test_kind_is_offered_and_placed_through_the_api(cord, serve, settings_for_tests):
    with (
        serve(settings_for_tests(run_process=False)) as base,
        httpx.Client(base_url=base, timeout=30) as client,
    ):
        kinds = client.get("/api/anomaly-kinds").json()
        names = [k["name"] for k in kinds]
        assert names == [
            "doorway",
            "cable",
            "flip",
            "box",
            "cliff",
            "slippery_patch",
            "object",
            "rug",
            "test_cord",
        ]
        assert kinds[-1] == cord.describe()
        assert client.post("/api/runs", json={"speed": 20, "pipeline": False}).status_code == 201
        deadline = time.monotonic() + 20
        while client.get("/api/runs/current").json()["cleaned_cells"] < 2:
            assert time.monotonic() < deadline
        assert client.post("/api/runs/current/pause").status_code == 200
        placed = client.post(
            "/api/runs/current/anomalies", json={"type": "test_cord", "cell": [5, 3]}
        )
        assert placed.status_code == 201, placed.text
        assert placed.json()["cells"] == [[5, 3], [5, 4]] and not placed.json()["auto_placed"]
        auto = client.post("/api/runs/current/anomalies", json={"type": "test_cord"})
        assert auto.status_code == 201, auto.text
        assert auto.json()["auto_placed"] and "cells ahead" in auto.json()["reason"]
        wrong = client.post(
            "/api/runs/current/anomalies", json={"type": "test_cord", "start": [5, 3]}
        )
        assert wrong.status_code == 422 and wrong.json()["field"] == "start"
        snap = client.get("/api/runs/current").json()
        assert [a["type"] for a in snap["anomalies"]] == ["test_cord", "test_cord"]
        assert snap["anomalies"][0]["cells"] == [[5, 3], [5, 4]]
