"""The experiment matrix and its scenario files (no simulator)."""

from __future__ import annotations

from collections import Counter

from app.eval.matrix import Case, build_matrix, case_anomalies, map_label, scenario_for
from app.eval.placement import AnomalyPlacement, MapPlacements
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
