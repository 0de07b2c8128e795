"""A box the map does not show, in MuJoCo runs on a small text map: without the pipeline the
robot stalls against it; with it the progress checker fires, the generic recovery blocks the
cell, and the run docks with every other cell cleaned and the box's cell reported."""

from __future__ import annotations

import pytest

from app.runtime import Run
from app.scenario import Scenario

ROOM = """
##########
#........#
#........#
#........#
#.D......#
##########
"""
BOX = {"type": "box", "cell": [4, 6]}
"""On the first lane east from the dock."""


@pytest.fixture(scope="module")
def map_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("maps") / "room.txt"
    path.write_text(ROOM)
    return str(path)


def run(map_path: str, **kwargs) -> dict:
    scenario = Scenario.from_dict(
        {"map": map_path, "anomalies": [BOX], "auto_ack_s": 2.0, **kwargs}
    )
    return Run(scenario).run_to_end().to_dict()


def test_without_the_pipeline_the_robot_stalls_against_the_box(map_path):
    result = run(map_path, pipeline=False)
    assert not result["success"]
    assert result["failure_reason"] == "stuck_on_object"
    assert result["blocked_cells"] == [] and result["not_cleanable_cells"] == []


@pytest.mark.parametrize("detection", ["oracle", "detectors"])
def test_with_the_pipeline_it_routes_around_and_reports_the_cell(map_path, detection):
    result = run(map_path, pipeline=True, detection=detection)
    assert result["success"], result
    assert result["blocked_cells"] == [[4, 6]]
    assert result["not_cleanable_cells"] == [[4, 6]]
    assert result["cleanable_coverage"] == 1.0
    assert result["coverage"] == pytest.approx(1 - 1 / result["reachable_cells"])
    assert result["missed_cells"] == []
    (recovery,) = result["recoveries"]
    assert recovery["cause"] == "no_progress"
    assert recovery["tree"] == "retreat_and_navigate_around"
    assert recovery["outcome"] == "succeeded"
    assert recovery["details"]["blocked_cells"] == [[4, 6]]
    # Only the progress checker saw it: no ridge sensed on the box's face.
    assert {d["cause"] for d in result["detections"]} == {"no_progress"}
