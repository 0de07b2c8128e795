"""Headless runs in MuJoCo on a small text map: success, the three failures, determinism.

Whole bundled-map runs live in bench/run.py; these use an 8x12-cell map so the suite stays fast.
"""

from __future__ import annotations

import argparse
import json

import pytest

from app import run_cli
from app.anomalies import AnomalyEntry
from app.runtime import Run, RunState
from app.runtime.referee import FailureReason
from app.scenario import Scenario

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


@pytest.fixture(scope="module")
def map_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("maps") / "two_rooms.txt"
    path.write_text(TWO_ROOMS)
    return str(path)


def run(map_path, anomalies=(), **kwargs):
    scenario = Scenario.from_dict(
        {"map": map_path, "pipeline": False, "anomalies": list(anomalies), **kwargs}
    )
    r = Run(scenario)
    return r, r.run_to_end()


@pytest.fixture(scope="module")
def clean_run(map_path):
    return run(map_path)


def test_no_anomaly_cleans_everything_and_docks(clean_run):
    r, result = clean_run
    assert result.success and result.state is RunState.DOCKED
    assert result.failure_reason is FailureReason.NONE
    assert result.coverage == 1.0 and result.cleaned_cells == result.reachable_cells == 56
    assert r.grid.world_to_cell(r.sim.true_pose().x, r.sim.true_pose().y) == r.grid.dock
    states = [e.state for e in r.bus.history("state_changed")]
    assert states == ["cleaning", "returning", "docked"]


def test_same_scenario_and_seed_give_the_same_result(map_path, clean_run):
    _, first = clean_run
    _, second = run(map_path)
    a, b = first.to_dict(), second.to_dict()
    a.pop("wall_time_s")
    b.pop("wall_time_s")
    assert a == b


def test_flip_is_wheels_off_ground(map_path):
    _, result = run(map_path, [{"type": "flip", "at_s": 15}])
    assert not result.success and result.state is RunState.ERROR
    assert result.failure_reason is FailureReason.WHEELS_OFF_GROUND
    assert 15 < result.sim_time_s < 17


def test_threshold_across_the_doorway_strands_the_robot(map_path):
    # The route moves along the cells of the two-cell opening: it meets the strip shallowly.
    _, result = run(map_path, [{"type": "doorway", "cell": [3, 5]}])
    assert result.failure_reason is FailureReason.STUCK_ON_DOORWAY
    assert result.coverage < 1.0


def test_cable_across_open_floor_entangles_the_robot(map_path):
    cable = {"type": "cable", "cells": [[1, 8], [2, 8], [3, 8], [4, 8], [5, 8], [6, 8]]}
    _, result = run(map_path, [cable])
    assert result.failure_reason is FailureReason.STUCK_ON_CABLE


def test_commands_pause_and_resume_between_ticks(map_path):
    r = Run(Scenario.from_dict({"map": map_path, "pipeline": False}))
    for _ in range(100):
        r.tick()
    paused = r.submit("pause")
    r.tick()
    assert paused.result(timeout=1) is RunState.PAUSED
    pose = r.sim.true_pose()
    for _ in range(40):
        r.tick()
    moved = r.sim.true_pose()
    assert abs(moved.x - pose.x) + abs(moved.y - pose.y) < 0.02
    assert r.snapshot.state is RunState.PAUSED
    r.submit("resume")
    r.tick()
    assert r.state is RunState.CLEANING
    assert r.submit("no_such").exception(timeout=1) is not None


def test_run_cli_json_and_bad_scenario(map_path, tmp_path, capsys):
    parser = argparse.ArgumentParser()
    run_cli.register(parser.add_subparsers())
    args = parser.parse_args(
        [
            "run",
            "--map",
            map_path,
            "--anomaly",
            '{"type": "flip", "at_s": 5}',
            "--no-pipeline",
            "--json",
        ]
    )
    assert args.func(args) == 1
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(out) == {
        "success",
        "state",
        "failure_reason",
        "sim_time_s",
        "wall_time_s",
        "coverage",
        "cleaned_cells",
        "reachable_cells",
        "recoveries",
        "interventions",
        "detections",
        "missed_cells",
        "blocked_cells",
        "not_cleanable_cells",
        "cleanable_coverage",
    }
    assert out["failure_reason"] == "wheels_off_ground"
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps({"map": map_path, "anomalies": [{"type": "doorway", "cell": [1, 1]}]})
    )
    args = parser.parse_args(["run", "--scenario", str(bad)])
    assert args.func(args) == 2
    err = capsys.readouterr().err
    assert "anomalies[0].cell" in err and err.count("\n") == 1


def test_an_added_anomaly_is_in_the_next_snapshot(map_path):
    scenario = Scenario.from_dict({"map": map_path, "pipeline": False})
    r = Run(scenario)
    r.tick()
    assert r.snapshot.anomalies == ()
    sim_id = r.add_anomaly(AnomalyEntry.make("cable", ((3, 8), (4, 8))))
    r.tick()
    assert [a.id for a in r.snapshot.anomalies] == [sim_id]
    assert r.snapshot.anomalies[0].cells == ((3, 8), (4, 8))
    (line,) = r.snapshot.anomalies[0].drawing.polylines  # the live cable shape
    assert len(line) > 2
    timed = Run(Scenario.from_dict({"map": map_path, "pipeline": False, "anomalies": [
        {"type": "cable", "cells": [[3, 8], [4, 8]]}]}))  # fmt: skip
    timed.tick()
    assert [a.type for a in timed.snapshot.anomalies] == ["cable"]


def test_a_command_answered_is_already_in_the_snapshot(map_path):
    # A reader that waits for a command's answer and then reads the snapshot (the API) must see
    # the command's effect, not the snapshot of the tick before it.
    r = Run(Scenario.from_dict({"map": map_path, "pipeline": False}))
    r.start(speed=1.0)
    try:
        for _ in range(20):
            sim_id = r.submit("add_anomaly", AnomalyEntry.make("cable", ((3, 8), (4, 8))))
            sim_id = sim_id.result(timeout=10)
            assert sim_id in [a.id for a in r.snapshot.anomalies]
            r.submit("remove_anomaly", sim_id).result(timeout=10)
            assert sim_id not in [a.id for a in r.snapshot.anomalies]
        r.submit("pause").result(timeout=10)
        assert r.snapshot.state is RunState.PAUSED
    finally:
        r.shutdown()
