"""The recovery pipeline inside MuJoCo runs: flip, doorway threshold and cable recoveries on a
small text map, the run JSON's records, the ack and inject_detection commands, determinism.

Whole bundled-map runs live in bench/recovery.py; these use an 8x12-cell map so the suite stays
fast.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.pipeline.behaviour.recovery_trees import known_tree_names
from app.pipeline.recovery.fmea import FmeaTable
from app.runtime import InterventionAlreadyAcknowledged, InterventionNotFound, Run, RunState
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

CABLE = {"type": "cable", "cells": [[5, 7], [5, 8], [5, 9], [5, 10]]}
"""On the route in the right room, one cell off the bottom wall: pushed down against it, or up
onto the floor above when that is cleaned already (the fewest free cells, step B)."""


@pytest.fixture(scope="module")
def map_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("maps") / "two_rooms.txt"
    path.write_text(TWO_ROOMS)
    return str(path)


def make_run(map_path, anomalies, **kwargs) -> Run:
    return Run(
        Scenario.from_dict(
            {"map": map_path, "pipeline": True, "anomalies": list(anomalies), **kwargs}
        )
    )


TICK_S = 0.05


def run_watching(run: Run) -> tuple[dict, set[str]]:
    """Run to the end; return the result JSON (with `timeline`: per tick the sim time, the
    ground-truth tilt, the tree the snapshot shows and its node count) and every snapshot
    detail seen."""
    details: set[str] = set()
    timeline: list[tuple[float, float, str | None, int]] = []
    while not run.finished:
        run.tick()
        details.add(run.snapshot.detail)
        snap = run.snapshot
        timeline.append((snap.sim_time, run.sim.tilt(), snap.active_tree, len(snap.nodes)))
    result = run.result().to_dict()
    result["timeline"] = timeline
    return result, details


def response_delays(result: dict) -> list[float]:
    """For each recovery, the sim time from its detection to the first snapshot that shows its
    tree running: measured from what readers saw, so a queued or late response shows."""
    delays = []
    for record in result["recoveries"]:
        shown = next(
            (t for t, _, tree, _ in result["timeline"]
             if t >= record["detected_at"] and tree == record["tree"]),
            None,
        )  # fmt: skip
        assert shown is not None, f"{record['tree']} never showed in a snapshot"
        delays.append(shown - record["detected_at"])
    return delays


def anomaly_recoveries(result: dict) -> list[dict]:
    """The recoveries from the scenario's anomalies. The others may only be the progress
    checker's retreats from a wall of the map (the follower arcing into a wall near a goal on
    this tight map, no cell to blame): those block nothing."""
    stalls = [r for r in result["recoveries"] if r["cause"] == "no_progress"]
    assert all(not r["details"]["blocked"] for r in stalls), stalls
    assert result["blocked_cells"] == []
    return [r for r in result["recoveries"] if r["cause"] != "no_progress"]


def assert_recovered(result: dict) -> None:
    assert result["success"] and result["state"] == "docked"
    assert result["coverage"] == 1.0
    assert result["recoveries"], "no recovery ran"
    assert all(r["outcome"] == "succeeded" for r in result["recoveries"])
    assert all(d <= TICK_S + 1e-6 for d in response_delays(result)), response_delays(result)
    # Readers (the 3D view's tree panel, GET .../tree) see every node of whichever tree runs,
    # recovery trees included.
    assert all(nodes > 0 for _, _, tree, nodes in result["timeline"] if tree)


@pytest.fixture(scope="module")
def flip_run(map_path):
    run = make_run(map_path, [{"type": "flip", "at_s": 15}], auto_ack_s=20)
    result, details = run_watching(run)
    return run, result, details


def test_flip_is_acknowledged_automatically_and_coverage_resumes(flip_run):
    run, result, details = flip_run
    assert_recovered(result)
    (intervention,) = result["interventions"]
    assert intervention["message"] == "Place robot upright"
    assert intervention["acked_by"] == "auto"
    assert intervention["acked_at"] - intervention["raised_at"] == pytest.approx(20.0)
    assert intervention["resumed_at"] >= intervention["acked_at"]
    (detection,) = [d for d in result["detections"] if d["cause"] == "wheels_off_ground"]
    assert detection["handling"] == "responding"
    assert [r["cause"] for r in anomaly_recoveries(result)] == ["wheels_off_ground"]
    assert 15.0 < detection["sim_time"] < 15.5
    # Detected on the first tick the true tilt passed the 0.4 rad rule, not later.
    tipped = next(t for t, tilt, _, _ in result["timeline"] if tilt > 0.4)
    assert detection["sim_time"] - tipped <= 1e-6
    assert "awaiting_intervention" in details
    kinds = [e.kind for e in run.bus.history()]
    for kind in ("detection", "fmea_match", "intervention_raised", "intervention_acked"):
        assert kind in kinds
    assert run.sim.tilt() < 0.1


def test_same_scenario_and_seed_give_the_same_json(map_path, flip_run):
    _, first, _ = flip_run
    second = make_run(map_path, [{"type": "flip", "at_s": 15}], auto_ack_s=20).run_to_end()
    a, b = dict(first), second.to_dict()
    a.pop("wall_time_s"), a.pop("timeline")
    b.pop("wall_time_s")
    assert a == b


def test_threshold_met_shallowly_is_crossed_perpendicularly(map_path):
    # Without the pipeline this threshold strands the robot (tests/test_runtime.py).
    run = make_run(map_path, [{"type": "doorway", "cell": [3, 5]}])
    result, details = run_watching(run)
    assert_recovered(result)
    crossings = anomaly_recoveries(result)
    assert {r["tree"] for r in crossings} == {"perpendicular_alignment_to_doorway"}
    assert {r["details"]["lane"] for r in crossings} == {3, 4}
    assert len(crossings) == 2
    assert "recovering" in details
    kinds = [e.kind for e in run.bus.history()]
    started = kinds.count("recovery_started")
    assert started == kinds.count("recovery_finished") == len(result["recoveries"])


def without_doorway_row() -> FmeaTable:
    """The bundled table minus the doorway row: nothing heads a shallow meeting off, so the
    robot strands on the threshold as it does with the pipeline off."""
    data = json.loads((Path(__file__).resolve().parents[2] / "fmea.json").read_text())
    data["rows"] = [row for row in data["rows"] if row["cause"] != "doorway_boundary"]
    return FmeaTable.from_dict(data, known_trees=known_tree_names())


WIDE_DOOR_MAP = Path(__file__).resolve().parents[1] / "api" / "two_rooms.txt"
"""Two rooms joined by a two-cell door in a wall across the map: its threshold strands the robot
on its belly (both wheel drops on), where this module's map's door stops it some other way."""


def test_stranded_on_a_threshold_is_high_centred_not_a_flip():
    scenario = Scenario.from_dict(
        {"map": str(WIDE_DOOR_MAP), "anomalies": [{"type": "doorway", "cell": [3, 7]}]}
    )
    result = Run(scenario, fmea=without_doorway_row()).run_to_end().to_dict()
    assert result["success"] and result["coverage"] == 1.0
    causes = {d["cause"] for d in result["detections"]}
    assert "high_centred" in causes and "wheels_off_ground" not in causes
    stranded = [r for r in result["recoveries"] if r["cause"] == "high_centred"]
    assert stranded and all(r["tree"] == "back_off_and_cross_perpendicularly" for r in stranded)
    assert all(r["details"]["doorway"] for r in stranded)
    # The sim's robot does not get off the ridge by itself: the sensed check fails, and the
    # person is asked to help with a stranding, never to set the robot upright.
    assert all(r["outcome"] == "failed" for r in stranded)
    assert result["interventions"]
    for intervention in result["interventions"]:
        assert intervention["cause"] == "high_centred"
        assert "upright" not in intervention["message"]


def test_cable_on_the_route_is_really_pushed_away(map_path):
    run = make_run(map_path, [CABLE])
    run.tick()
    (cable,) = [a for a in run.sim.anomalies() if a.vertices is not None]
    before = cable.vertices.copy()
    result, _ = run_watching(run)
    assert_recovered(result)
    (recovery,) = result["recoveries"]
    assert recovery["tree"] == "move_cable"
    push = recovery["details"]["push"]
    (after,) = [a.vertices for a in run.sim.anomalies() if a.vertices is not None]
    moved = np.linalg.norm(after[:, :2] - before[:, :2], axis=1)
    # Pushed the way the responder chose (row 0 is the top: "up" is world +y), by the sim's
    # contact forces.
    assert push in ("up", "down")
    sign = 1.0 if push == "up" else -1.0
    assert float(np.median(moved)) > 0.15
    assert sign * (float(np.mean(after[:, 1])) - float(np.mean(before[:, 1]))) > 0.15
    assert not run.sim.jammed


def test_cable_without_replanning_is_pushed_once_and_the_route_goes_on(map_path):
    # The remaining original route runs through where the cable lies after the push: the steps
    # onto its cleaned cells are rerouted around, the rest are driven at caution speed, and the
    # oracle (resolved after the recovery) does not fire on the same cable again.
    # (One cell further from the right wall than CABLE: the return to the detection cell at a
    # wall-side cell of this 0.35 m-pixel map ends in a turn whose rim scrapes the wall.)
    cable = {"type": "cable", "cells": [[5, 6], [5, 7], [5, 8], [5, 9]]}
    run = make_run(map_path, [cable], replan=False)
    result, _ = run_watching(run)
    assert_recovered(result)
    assert [r["tree"] for r in anomaly_recoveries(result)] == ["move_cable"]
    assert not run.sim.jammed


def test_ack_and_inject_detection_commands(map_path):
    run = make_run(map_path, [], auto_ack_s=None)
    for _ in range(40):
        run.tick()
    injected = run.submit("inject_detection", "semi_static_object", [[3, 3]])
    run.tick()
    assert injected.result(timeout=1) == {"cause": "semi_static_object", "cells": [[3, 3]]}
    assert run.snapshot.detail == "awaiting_intervention"
    (pending,) = run.snapshot.pending_interventions
    assert pending.message == "Remove object at [3, 3]"
    assert run.recoveries[0]["tree"] == "await_manual_intervention"
    assert run.detections[0]["source"] == "injected"
    unknown = run.submit("ack", pending.id + 7)
    run.tick()
    assert isinstance(unknown.exception(timeout=1), InterventionNotFound)
    acked = run.submit("ack", pending.id)
    run.tick()
    assert acked.result(timeout=1)["acked_by"] == "person"
    again = run.submit("ack", pending.id)
    run.tick()
    assert isinstance(again.exception(timeout=1), InterventionAlreadyAcknowledged)
    run.tick()
    assert run.snapshot.pending_interventions == ()
    assert run.snapshot.detail == "" and run.state is RunState.CLEANING
    bad = run.submit("inject_detection", "no_such_cause", None)
    run.tick()
    assert isinstance(bad.exception(timeout=1), ValueError)


def test_two_requests_stay_pending_most_severe_first_until_each_is_acknowledged(map_path):
    run = make_run(map_path, [], auto_ack_s=None)
    for _ in range(40):
        run.tick()
    run.submit("inject_detection", "semi_static_object", [[3, 3]])  # a manual row: help
    run.tick()
    run.tick()
    (help_request,) = run.snapshot.pending_interventions
    run.submit("inject_detection", "wheels_off_ground", None)
    run.tick()
    run.tick()
    pending = run.snapshot.pending_interventions
    assert [i.cause for i in pending] == ["wheels_off_ground", "semi_static_object"]
    assert [(i.severity.kind.value, i.severity.level.value) for i in pending] == [
        ("permanent", "error"),
        ("permanent", "warning"),
    ]
    upright = pending[0]
    acked = run.submit("ack", upright.id)
    for _ in range(5):
        run.tick()
    assert acked.result(timeout=1)["id"] == upright.id
    assert [i.id for i in run.snapshot.pending_interventions] == [help_request.id]
    assert run.snapshot.detail == "awaiting_intervention"
    run.submit("ack", None)
    run.tick()
    run.tick()
    assert run.snapshot.pending_interventions == ()
    assert run.snapshot.detail == "" and run.state is RunState.CLEANING
    assert all(i["resumed_at"] is not None for i in run.interventions)


def test_pipeline_off_has_no_pipeline_commands(map_path):
    run = Run(Scenario.from_dict({"map": map_path, "pipeline": False}))
    assert isinstance(run.submit("ack", 1).exception(timeout=1), KeyError)
    assert run.recovery is None
