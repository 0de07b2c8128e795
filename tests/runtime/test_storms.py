"""Seeded anomaly storms: generation is deterministic and valid, 20 storms each end with a
reason (never a crash or a hang), and the watchdog stops what would hang.

The runs use an 8x12-cell map and a 25 s sim-time budget so the file stays fast; bench/storms.py
runs hundreds on a bundled map.
"""

from __future__ import annotations

import time

import pytest

from app.anomalies import AnomalyEntry
from app.maps import load_map
from app.runtime import Run
from app.runtime.referee import FailureReason
from app.runtime.storms import INGREDIENTS, Storm, StormCommand, make_storm, run_storm
from app.scenario import Scenario, check_against_map

TWO_ROOMS = """
############
#....#.....#
#....#.....#
#..........#
#..........#
#....#.....#
#.D..#.....#
############
"""

SEEDS = range(20)
HORIZON_S, BUDGET_S = 15.0, 25.0
LABELLED = {reason.value for reason in FailureReason} - {"none", "internal_error"}


@pytest.fixture(scope="module")
def map_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("maps") / "two_rooms.txt"
    path.write_text(TWO_ROOMS)
    return str(path)


@pytest.fixture(scope="module")
def grid(map_path):
    return load_map(map_path)


def storm(grid, map_path, seed):
    return make_storm(grid, seed, map_name=map_path, horizon_s=HORIZON_S, max_sim_s=BUDGET_S)


def test_same_seed_gives_the_same_storm(grid, map_path):
    first, again = storm(grid, map_path, 7), storm(grid, map_path, 7)
    assert first == again and first.to_dict() == again.to_dict()
    assert storm(grid, map_path, 8).to_dict() != first.to_dict()


def test_storms_are_valid_and_mix_every_ingredient(grid, map_path):
    storms = [storm(grid, map_path, seed) for seed in SEEDS]
    for s in storms:
        check_against_map(s.scenario, grid)  # raises on a cell the simulator would refuse
        assert s.scenario.auto_ack_s is not None and s.scenario.max_sim_s == BUDGET_S
        assert len(s.scenario.anomalies) >= 2
        assert all(0 < a.at_s <= HORIZON_S for a in s.scenario.anomalies)
        # Every pause is resumed, or a headless run would stand still for good.
        names = [c.command for c in s.commands]
        assert names.count("pause") == names.count("resume")
    assert {name for s in storms for name in s.ingredients} == set(INGREDIENTS)
    across = [s for s in storms if "cable_across_threshold" in s.ingredients]
    for s in across:
        doors = [a for a in s.scenario.anomalies if a.type == "doorway"]
        cables = [a for a in s.scenario.anomalies if a.type == "cable"]
        assert any(d.cells[0] in c.cells and d.at_s == c.at_s for d in doors for c in cables)
    paused = next(s for s in storms if "while_paused" in s.ingredients)
    during = [c.command for c in paused.commands if c.why == "while_paused"]
    assert during[0] == "pause" and during[-1] == "resume" and "hold" in during


@pytest.mark.parametrize("seed", SEEDS)
def test_storm_ends_with_a_reason(grid, map_path, seed):
    outcome = run_storm(storm(grid, map_path, seed), grid=grid, wall_limit_s=120)
    assert outcome.outcome not in ("crash", "hang"), outcome.error
    result = outcome.result
    assert result is not None
    if outcome.outcome == "docked":
        assert result.success and result.coverage == 1.0
    else:
        assert outcome.outcome in LABELLED and not result.success
        assert result.failure_reason.value == outcome.outcome and result.detail
    assert result.sim_time_s <= BUDGET_S + 0.05


def test_a_run_paused_for_good_is_stopped_by_the_tick_watchdog(map_path, grid):
    scenario = Scenario(map=map_path, max_sim_s=5.0)
    paused = Storm(0, scenario, (StormCommand(1.0, "pause"),), ())
    outcome = run_storm(paused, grid=grid)
    assert outcome.outcome == "hang"
    assert "tick watchdog" in outcome.error and "paused" in outcome.error


def test_a_tick_that_never_returns_is_stopped_by_the_wall_clock(map_path, grid, monkeypatch):
    def stuck(run):
        while True:
            time.sleep(0.01)

    monkeypatch.setattr(Run, "tick", stuck)
    t0 = time.perf_counter()
    outcome = run_storm(Storm(0, Scenario(map=map_path), (), ()), grid=grid, wall_limit_s=0.5)
    assert outcome.outcome == "hang" and "wall-clock" in outcome.error
    assert time.perf_counter() - t0 < 5


def test_a_command_failing_with_a_bug_is_a_crash(map_path, grid, monkeypatch):
    def broken(run, entry, auto_placed=False, reason=""):
        raise TypeError("a bug in a command handler")

    monkeypatch.setattr(Run, "add_anomaly", broken)
    flip = StormCommand(0.5, "add_anomaly", (AnomalyEntry.make("flip"),))
    outcome = run_storm(Storm(0, Scenario(map=map_path, max_sim_s=2.0), (flip,), ()), grid=grid)
    assert outcome.outcome == "crash" and "TypeError" in outcome.error
