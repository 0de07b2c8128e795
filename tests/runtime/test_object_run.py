"""An object too low for the lidar, in MuJoCo runs on a small text map: without the pipeline the
robot stalls against it; with it the robot asks a person to remove it, naming its cell, and
once they have (the acknowledgement takes it away) the run docks with every cell cleaned."""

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
OBJECT = {"type": "object", "cell": [4, 6]}
"""On the first lane east from the dock."""


@pytest.fixture(scope="module")
def map_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("maps") / "room.txt"
    path.write_text(ROOM)
    return str(path)


def run(map_path: str, **kwargs) -> tuple[Run, dict]:
    scenario = Scenario.from_dict(
        {"map": map_path, "anomalies": [OBJECT], "auto_ack_s": 2.0, **kwargs}
    )
    run = Run(scenario)
    return run, run.run_to_end().to_dict()


def test_without_the_pipeline_the_robot_stalls_against_the_object(map_path):
    _, result = run(map_path, pipeline=False)
    assert not result["success"]
    assert result["failure_reason"] == "stuck_on_object"


@pytest.mark.parametrize("detection", ["oracle", "detectors"])
def test_with_the_pipeline_a_person_removes_it_and_the_run_cleans_everything(map_path, detection):
    sim_run, result = run(map_path, pipeline=True, detection=detection)
    assert result["success"], result
    assert result["coverage"] == 1.0 and result["blocked_cells"] == []
    first = result["recoveries"][0]
    assert first["cause"] == "semi_static_object"
    assert first["tree"] == "await_manual_intervention"
    assert first["outcome"] == "succeeded"
    (request,) = result["interventions"]
    assert request["message"] == "Remove object at [4, 6]"
    assert request["acked_by"] == "auto"
    assert sim_run.sim.anomalies() == []  # the person took it away
    causes = [d["cause"] for d in result["detections"]]
    # The array reads the object's face at a ridge's height while it is far: it must not be
    # taken for a cable or a threshold.
    assert "cable" not in causes and "doorway_boundary" not in causes
    if detection == "detectors":
        sensed = next(d for d in result["detections"] if d["cause"] == "semi_static_object")
        assert sensed["evidence"]["rule"] == "low_object"
        assert sensed["evidence"]["bumper"] is True
        assert sensed["cells"] == [[4, 6]]
