"""The experiment matrix and its scenario files (no simulator)."""

from __future__ import annotations

from collections import Counter

import pytest

from app.eval.matrix import (
    Case,
    build_matrix,
    case_anomalies,
    extra_cases,
    map_label,
    scenario_for,
)
from app.eval.placement import AnomalyPlacement, MapPlacements, place_all
from app.maps import load_map
from app.pipeline.planning.coverage import plan_coverage
from app.scenario import Scenario


def test_thirteen_runs_per_map_and_detection_mode_placement_runs_first():
    cases = build_matrix(["a", "b"], ["oracle", "detectors"])
    assert len(cases) == 2 * 2 * 13
    per_mode = Counter(
        (c.mode, c.anomaly) for c in cases if (c.map, c.detection) == ("a", "oracle")
    )
    assert sum(per_mode.values()) == 13
    assert {a for m, a in per_mode if m == "replan"} == {"none", "doorway", "cable"}
    assert {a for m, a in per_mode if m == "off"} == {"none", "flip", "doorway", "cable", "mixture"}
    assert cases[0].is_placement_run and cases[0].map == "a"
    assert len({c.file_stem() for c in cases}) == len(cases)


def test_repeats_take_consecutive_seeds():
    cases = build_matrix(["a"], ["oracle"], repeat=3, seed=10)
    assert sorted({c.seed for c in cases}) == [10, 11, 12]
    assert Counter(c.repeat for c in cases) == {0: 13, 1: 13, 2: 13}


def test_each_mode_writes_a_scenario_the_parser_accepts():
    placed = MapPlacements(
        AnomalyPlacement({"type": "doorway", "cell": [3, 7]}, "door"),
        AnomalyPlacement({"type": "cable", "cells": [[1, c] for c in range(1, 7)]}, "cable"),
        AnomalyPlacement({"type": "flip", "at_s": 30.0}, "flip"),
    )
    for mode, pipeline, replan in (
        ("off", False, False),
        ("on", True, False),
        ("replan", True, True),
    ):
        case = Case("custom_house", mode, "oracle", "mixture", seed=4)
        anomalies, why = case_anomalies(case, placed)
        scenario = Scenario.from_dict(scenario_for(case, anomalies, why))
        assert (scenario.pipeline, scenario.replan, scenario.seed) == (pipeline, replan, 4)
        assert [a.type for a in scenario.anomalies] == ["flip", "doorway", "cable"]
        assert why == "flip; door; cable"


def test_a_case_without_its_placement_is_refused_with_the_reason():
    placed = MapPlacements(
        None,
        None,
        AnomalyPlacement({"type": "flip", "at_s": 30}, "f"),
        missing=("doorway: the route crosses no doorway",),
    )
    anomalies, why = case_anomalies(Case("m", "on", "oracle", "doorway"), placed)
    assert anomalies is None and "crosses no doorway" in why
    assert case_anomalies(Case("m", "on", "oracle", "none"), None) == ([], "")


def test_map_labels():
    assert map_label("custom_house") == "custom_house"
    assert map_label("/x/aws-robomaker-bookstore-world/map.yaml") == "aws-robomaker-bookstore-world"
    assert map_label("/x/two_rooms.txt") == "two_rooms"


def test_extra_cases_add_an_off_and_an_on_run_each():
    cases = build_matrix(["a"], ["detectors"], extras=["cliff", "box"])
    extra = sorted((c.mode, c.anomaly) for c in cases if c.anomaly in ("cliff", "box"))
    assert extra == [("off", "box"), ("off", "cliff"), ("on", "box"), ("on", "cliff")]
    assert len(cases) == 13 + 4
    assert "box" in extra_cases() and "cliff" in extra_cases() and "cable" not in extra_cases()
    with pytest.raises(ValueError, match="unknown extra case 'cable'"):
        build_matrix(["a"], ["oracle"], extras=["cable"])


def test_an_extra_case_is_placed_on_the_route_away_from_the_dock():
    grid = load_map("custom_house")
    route = plan_coverage(grid, grid.dock).cells
    path = [grid.cell_to_world(c) for c in route]
    placed = place_all(grid, path, extras=("cliff",))
    (anomaly,) = placed.for_anomaly("cliff")
    cell = tuple(anomaly["cell"])
    assert anomaly["type"] == "cliff" and cell in route[8:]
    assert max(abs(a - b) for a, b in zip(cell, grid.dock, strict=True)) > 1
    assert "cliff" in placed.reasons("cliff")
    # A case it could not place is refused with the reason, as the matrix's own are.
    missing = MapPlacements(None, None, placed.flip, extras={"cliff": None})
    anomalies, why = case_anomalies(Case("m", "on", "oracle", "cliff"), missing)
    assert anomalies is None
