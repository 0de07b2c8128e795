"""A rug (1 cm, more grip) in MuJoCo runs on a small text map: without the pipeline nothing goes
wrong (the physics climbs it); with it the robot meets it square on and crosses it slowly, and
the run docks with every cell cleaned."""

from __future__ import annotations

import pytest

from app.pipeline.recovery.responders.surface import CROSSING_SPEED_M_S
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
RUG = {"type": "rug", "cell": [4, 6]}
"""On the first lane east from the dock."""


@pytest.fixture(scope="module")
def map_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("maps") / "room.txt"
    path.write_text(ROOM)
    return str(path)


def run(map_path: str, **kwargs) -> dict:
    scenario = Scenario.from_dict({"map": map_path, "anomalies": [RUG], **kwargs})
    return Run(scenario).run_to_end().to_dict()


def test_without_the_pipeline_the_robot_just_climbs_it(map_path):
    result = run(map_path, pipeline=False)
    assert result["success"] and result["coverage"] == 1.0, result


@pytest.mark.parametrize("detection", ["oracle", "detectors"])
def test_with_the_pipeline_it_is_crossed_square_on_and_slowly(map_path, detection):
    result = run(map_path, pipeline=True, detection=detection)
    assert result["success"] and result["coverage"] == 1.0, result
    assert result["blocked_cells"] == [] and result["interventions"] == []
    rug = [r for r in result["recoveries"] if r["cause"] == "small_surface_change"]
    assert rug and all(r["outcome"] == "succeeded" for r in rug)
    first = rug[0]
    assert first["tree"] == "perpendicular_alignment_and_speed"
    assert [4, 6] in first["details"]["crossed_cells"]
    assert first["details"]["speed_m_s"] == CROSSING_SPEED_M_S
    causes = {d["cause"] for d in result["detections"]}
    assert "cable" not in causes and "doorway_boundary" not in causes
