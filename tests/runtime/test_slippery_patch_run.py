"""A slippery patch where the route meets a wall square on, in MuJoCo runs on the two-room
test map: without the pipeline the robot slides into the wall and its wheels spin for good;
with it the wheel-slippage detector fires, a person sets the robot down off the patch, the
cell is blocked and the run docks with every cleanable cell cleaned."""

from __future__ import annotations

from pathlib import Path

from app.anomalies import KindContext
from app.anomalies.slippery_patch import SLIPPERY_PATCH
from app.maps import find_doorways, load_map
from app.pipeline.planning.coverage import plan_coverage
from app.runtime import Run
from app.scenario import Scenario

MAP = str(Path(__file__).parents[1] / "api" / "two_rooms.txt")
PATCH = [2, 8]
"""Where the first route meets the far room's east wall and turns (the kind's own choice)."""


def run(**kwargs) -> dict:
    anomaly = {"type": "slippery_patch", "cell": PATCH}
    scenario = Scenario.from_dict({"map": MAP, "anomalies": [anomaly], "auto_ack_s": 2.0, **kwargs})
    return Run(scenario).run_to_end().to_dict()


def test_the_patch_goes_where_the_route_turns_at_a_wall():
    grid = load_map(MAP)
    route = plan_coverage(grid, grid.dock).cells
    placement = SLIPPERY_PATCH.place_on_route(KindContext(grid, tuple(find_doorways(grid))), route)
    assert list(placement.cells[0]) == PATCH


def test_without_the_pipeline_the_wheels_spin_on_the_patch():
    result = run(pipeline=False)
    assert not result["success"]
    assert result["failure_reason"] == "stuck_slipping"


def test_with_detectors_the_slip_is_sensed_and_a_person_sets_it_down_off_the_patch():
    result = run(pipeline=True, detection="detectors")
    assert result["success"], result["failure_reason"]
    assert result["cleanable_coverage"] == 1.0 and result["missed_cells"] == []
    assert result["blocked_cells"] == [PATCH]
    first = result["detections"][0]
    assert first["cause"] == "wheel_slippage" and first["cells"] == [PATCH]
    assert first["evidence"]["no_grip"] is True
    assert first["evidence"]["max_wheel_torque_nm"] < 0.1
    assert [d["cause"] for d in result["detections"]].count("wheel_slippage") == 1
    (help_,) = result["interventions"]
    assert help_["cause"] == "wheel_slippage" and "cannot grip" in help_["message"]


def test_with_the_oracle_it_turns_away_before_the_patch():
    result = run(pipeline=True, detection="oracle")
    assert result["success"], result["failure_reason"]
    assert result["interventions"] == []
    assert result["blocked_cells"] == [PATCH] and result["cleanable_coverage"] == 1.0
    first = result["recoveries"][0]
    assert first["cause"] == "wheel_slippage" and first["outcome"] == "succeeded"
    assert first["tree"] == "retreat_and_navigate_around"
