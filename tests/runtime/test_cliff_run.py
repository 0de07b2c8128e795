"""A hole in the floor, in MuJoCo runs on a small text map: without the pipeline the robot drives
over the edge and falls in; with it the cliff sensors (or the oracle) stop it first, the
retreat marks the cell no-go, and the run docks with every other cell cleaned and the hole's
cell reported."""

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
CLIFF = {"type": "cliff", "cell": [4, 6]}
"""On the first lane east from the dock."""


@pytest.fixture(scope="module")
def map_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("maps") / "room.txt"
    path.write_text(ROOM)
    return str(path)


def run(map_path: str, **kwargs) -> dict:
    scenario = Scenario.from_dict(
        {"map": map_path, "anomalies": [CLIFF], "auto_ack_s": 2.0, **kwargs}
    )
    return Run(scenario).run_to_end().to_dict()


def test_without_the_pipeline_the_robot_falls_in(map_path):
    result = run(map_path, pipeline=False)
    assert not result["success"]
    assert result["failure_reason"] == "fell_off_cliff"


@pytest.mark.parametrize("detection", ["oracle", "detectors"])
def test_with_the_pipeline_it_backs_away_and_reports_the_cell(map_path, detection):
    result = run(map_path, pipeline=True, detection=detection)
    assert result["success"], result
    assert result["blocked_cells"] == [[4, 6]]
    assert result["not_cleanable_cells"] == [[4, 6]]
    assert result["cleanable_coverage"] == 1.0
    assert result["missed_cells"] == []
    (recovery,) = result["recoveries"]
    assert recovery["cause"] == "shear_cliff"
    assert recovery["tree"] == "retreat_and_navigate_around"
    assert recovery["outcome"] == "succeeded"
    assert [d["cause"] for d in result["detections"]] == ["shear_cliff"]
    if detection == "detectors":
        (found,) = result["detections"]
        assert found["source"] == "detector" and found["cells"] == [[4, 6]]
