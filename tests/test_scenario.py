"""Scenario parsing: the contract's keys, and one clear message naming the bad field."""

from __future__ import annotations

import json

import pytest

from app.maps import GridMap
from app.scenario import Scenario, ScenarioError, check_against_map, load_scenario

TWO_ROOMS = GridMap.from_text(
    "############\n#....#.....#\n#....#.....#\n#..........#\n#..........#\n"
    "#....#.....#\n#.D..#.....#\n############"
)


def test_full_scenario_round_trips():
    data = {
        "map": "small_house",
        "seed": 3,
        "pipeline": False,
        "replan": False,
        "planner": "dissertation",
        "detection": "oracle",
        "auto_ack_s": 30,
        "max_sim_s": 600,
        "pose_noise_m": 0.05,
        "heading_noise_rad": 0.02,
        "anomalies": [
            {"type": "doorway", "cell": [3, 5], "height_m": 0.022},
            {"type": "cable", "cells": [[1, 8], [2, 8]], "at_s": 10},
            {"type": "flip", "at_s": 120},
        ],
    }
    scenario = Scenario.from_dict(data)
    assert scenario.seed == 3 and not scenario.pipeline and scenario.anomalies[2].at_s == 120
    assert scenario.anomalies[0].cells == ((3, 5),)
    assert (scenario.pose_noise_m, scenario.heading_noise_rad) == (0.05, 0.02)
    again = Scenario.from_dict(scenario.to_dict())
    assert again == scenario


def test_defaults():
    scenario = Scenario.from_dict({"map": "custom_house"})
    assert (scenario.seed, scenario.pipeline, scenario.replan, scenario.auto_ack_s) == (
        0,
        True,
        True,
        30.0,
    )
    assert scenario.anomalies == () and scenario.max_sim_s is None
    assert (scenario.pose_noise_m, scenario.heading_noise_rad) == (0.0, 0.0)
    # A noise-free scenario writes no noise keys: its dict is what it was before they existed.
    assert "pose_noise_m" not in scenario.to_dict()
    assert "heading_noise_rad" not in scenario.to_dict()


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({}, "'map'"),
        ({"map": "x", "seed": "1"}, "'seed'"),
        ({"map": "x", "colour": 1}, "'colour'"),
        ({"map": "x", "pipeline": 1}, "'pipeline'"),
        ({"map": "x", "detection": "psychic"}, "'detection'"),
        ({"map": "x", "max_sim_s": 0}, "'max_sim_s'"),
        ({"map": "x", "anomalies": [{"type": "ghost"}]}, "'anomalies[0].type'"),
        ({"map": "x", "anomalies": [{"type": "doorway"}]}, "'anomalies[0].cell'"),
        (
            {"map": "x", "anomalies": [{"type": "cable", "cells": [[1, "a"]]}]},
            "anomalies[0].cells[0]",
        ),
        ({"map": "x", "anomalies": [{"type": "flip", "at_s": -1}]}, "'anomalies[0].at_s'"),
        ({"map": "x", "pose_noise_m": -0.01}, "'pose_noise_m'"),
        ({"map": "x", "pose_noise_m": "0.05"}, "'pose_noise_m'"),
        ({"map": "x", "pose_noise_m": None}, "'pose_noise_m'"),
        ({"map": "x", "heading_noise_rad": -1}, "'heading_noise_rad'"),
        ({"map": "x", "heading_noise_rad": True}, "'heading_noise_rad'"),
    ],
)
def test_bad_fields_are_named(data, field):
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
        Scenario.from_dict(data)


def test_cells_are_checked_against_the_map():
    ok = Scenario.from_dict({"map": "x", "anomalies": [{"type": "doorway", "cell": [3, 5]}]})
    check_against_map(ok, TWO_ROOMS)
    bad_door = Scenario.from_dict({"map": "x", "anomalies": [{"type": "doorway", "cell": [1, 1]}]})
    with pytest.raises(ScenarioError, match=r"anomalies\[0\]\.cell: .*not in a doorway"):
        check_against_map(bad_door, TWO_ROOMS)
    gap = {"type": "cable", "cells": [[1, 6], [1, 8]]}
    with pytest.raises(ScenarioError, match=r"anomalies\[0\]\.cells: .*contiguous"):
        check_against_map(Scenario.from_dict({"map": "x", "anomalies": [gap]}), TWO_ROOMS)


def test_load_scenario_file(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"map": "custom_house", "seed": 2}))
    assert load_scenario(path).seed == 2
    path.write_text("{not json")
    with pytest.raises(ScenarioError, match="not valid JSON"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.json")


def test_pose_noise_reaches_the_simulator():
    """The run builds its simulator with the scenario's pose noise: what the pipeline reads as
    its pose then differs from the truth, and without noise it is the truth."""
    from app.runtime import Run

    noisy = Run(Scenario.from_dict({"map": "custom_house", "pose_noise_m": 0.05}))
    true, read = noisy.sim.true_pose(), noisy.sim.pose()
    assert 0 < abs(read.x - true.x) + abs(read.y - true.y) < 0.5 and read.yaw == true.yaw
    turned = Run(Scenario.from_dict({"map": "custom_house", "heading_noise_rad": 0.02}))
    assert turned.sim.pose().yaw != turned.sim.true_pose().yaw
    plain = Run(Scenario.from_dict({"map": "custom_house"}))
    assert plain.sim.pose() == plain.sim.true_pose()
