"""Two anomalies at once, headless, oracle detection, the person standing in (`auto_ack_s`):
every case must end docked at coverage 1.0, and the records must show what the arbitration did
(which response waited, which was pre-empted and planned again).

The cases run on the two-room text map of tests/runtime/test_run_pipeline.py (8x12 cells, a
two-cell doorway between the rooms) rather than custom_house: a whole run there is 600-900 s of
sim time, here 230-350 s and a few seconds of wall time. A flip lands during a recovery by a hook
on the run's own tick loop (`add_anomaly`, the command the API uses), a set time after the
recovery started, so the case does not depend on when the route gets there.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from app.anomalies import AnomalyEntry
from app.pipeline.recovery.controller import ResponderState
from app.runtime import Run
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
"""The dock's room (columns 1-4), the doorway (3, 5) and (4, 5), the right room (columns 6-10).
The route sweeps the dock's room first, crosses the door along row 3 ~60 s in and comes back
along row 4."""

DOOR = [3, 5]

CABLE = [[2, 1], [2, 2], [2, 3]]
"""Across the dock's room, two rows below its top wall: met ~9 s in."""

AUTO_ACK_S = 5.0

Hook = Callable[[Run], bool]
"""Called after every tick; returns True once it has acted (it is not called again)."""


@pytest.fixture(scope="module")
def map_path(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("maps") / "two_rooms.txt"
    path.write_text(TWO_ROOMS)
    return str(path)


def run_case(map_path: str, anomalies: list[dict], hook: Hook | None = None) -> dict:
    scenario = Scenario.from_dict(
        {
            "map": map_path,
            "pipeline": True,
            "detection": "oracle",
            "auto_ack_s": AUTO_ACK_S,
            "anomalies": anomalies,
        }
    )
    run = Run(scenario)
    while not run.finished:
        run.tick()
        if hook is not None and hook(run):
            hook = None
    assert hook is None, "the hook never acted"
    # The report reuses settled records' dicts (pre-emptions, failures and requests included
    # here): they must still say what the records say at the end.
    ctl = run.recovery
    assert run.recoveries == [r.to_dict() for r in ctl.responses]
    assert run.interventions == [i.to_dict() for i in ctl.interventions]
    return run.result().to_dict()


def during(tree: str, after_s: float, action: Callable[[Run], None]) -> Hook:
    """Act once a recovery running `tree` has run `after_s` sim seconds."""

    def hook(run: Run) -> bool:
        ctl = run.recovery
        assert ctl is not None
        current = ctl.current_response
        if current is None or current.tree != tree or ctl.state is not ResponderState.RECOVERING:
            return False
        if run.sim.sim_time - current.started_at < after_s - 1e-9:
            return False
        action(run)
        return True

    return hook


def knock_over(run: Run) -> None:
    run.add_anomaly(AnomalyEntry.make("flip"))


def assert_success(result: dict) -> None:
    assert result["success"], (result["failure_reason"], result["missed_cells"])
    assert result["state"] == "docked" and result["coverage"] == 1.0
    # Nothing lost: every detection was answered, joined another's response or was avoided.
    assert {d["handling"] for d in result["detections"]} <= {"responding", "merged", "keep_clear"}
    assert all(i["acked_at"] is not None for i in result["interventions"])


def records(result: dict, cause: str) -> list[dict]:
    return [r for r in result["recoveries"] if r["cause"] == cause]


def assert_flip_pre_empted(result: dict, cause: str) -> None:
    """The flip's request came while a recovery of `cause` ran; that recovery was aborted, its
    detection queued again, and a later recovery of the anomaly (planned again from that
    detection, or from a fresh one it was merged into) succeeded once the robot was upright."""
    (flip,) = records(result, "wheels_off_ground")
    (request,) = [i for i in result["interventions"] if i["cause"] == "wheels_off_ground"]
    assert request["message"] == "Place robot upright" and request["acked_by"] == "auto"
    assert flip["arrived_while"] == "recovering" and flip["latency_ticks"] == 0
    first, *rest = records(result, cause)
    assert first["outcome"] == "aborted"
    assert first["started_at"] < request["raised_at"] == first["finished_at"]
    (requeued,) = [d for d in result["detections"] if "requeued_at" in d]
    assert requeued["cause"] == cause and requeued["requeued_at"] == request["raised_at"]
    again = rest[0]
    assert again["started_at"] >= request["resumed_at"]
    assert again["outcome"] == "succeeded"
    if requeued["handling"] == "responding":
        assert again["trigger"] == "pre_empted" and again["queue_wait_ticks"] > 0
    else:  # the oracle saw it again as the route resumed: that detection was answered
        assert requeued["handling"] == "merged"


CABLE_THROUGH_DOOR = {"type": "cable", "cells": [[3, 5], [3, 6], [3, 7]]}
"""Along the lane the route crosses by, from the door cell into the right room."""


@pytest.fixture(scope="module")
def cable_through_thresholded_door(map_path) -> dict:
    return run_case(map_path, [{"type": "doorway", "cell": DOOR}, CABLE_THROUGH_DOOR])


def test_a_cable_lying_through_a_thresholded_doorway_is_moved_before_the_crossing(
    cable_through_thresholded_door,
):
    # The sweep reaches the cable's part in the room; its end in the door cell lies between
    # the jambs, where no stroke reaches it, so the sweep asks a person before the door is
    # crossed. The sweep's own trip to its push line crosses the thresholded door square on,
    # on the lane the cable leaves free (before, A* entered the door at an angle and the robot
    # stranded on the ridge, again after every lift).
    result = cable_through_thresholded_door
    assert_success(result)
    moves, crossings = records(result, "cable"), records(result, "doorway_boundary")
    assert moves and crossings
    assert moves[0]["started_at"] < crossings[0]["started_at"]
    assert crossings[-1]["outcome"] == "succeeded"
    # Every stranding on the way pre-empted what was running and was answered at once.
    for stranded in records(result, "high_centred"):
        assert stranded["trigger"] == "detection"
        assert not any(
            r["started_at"] < stranded["started_at"] < (r["finished_at"] or 1e9)
            and r["outcome"] != "aborted"
            for r in result["recoveries"] if r is not stranded
        )  # fmt: skip
    asked = [i for i in result["interventions"] if i["cause"] == "cable"]
    for move in moves:
        if move["outcome"] != "succeeded":
            assert move["intervention_id"] in [i["id"] for i in asked]
    if asked:
        assert "doorway" in asked[0]["message"]
        assert asked[0]["acked_at"] <= crossings[0]["started_at"]


@pytest.mark.xfail(
    strict=True,
    reason="open: once the cable is gone, the square-on crossing of the door's upper lane "
    "westward strands on the ridge twice (the robot's rim touches the jamb on its right: the "
    "lane's clearance is 0 m) and a person's lifts get it through; the lower lane westward and "
    "the upper lane eastward cross cleanly on this map. The follower's shift of waypoints off "
    "walls gains nothing on a text map's 0.35 m clearance pixels (see docs/pipeline.md)",
)
def test_the_crossing_after_the_cable_is_moved_does_not_strand(cable_through_thresholded_door):
    crossings = records(cable_through_thresholded_door, "doorway_boundary")
    assert all(r["outcome"] == "succeeded" for r in crossings)
    assert not records(cable_through_thresholded_door, "high_centred")


def test_a_flip_during_a_cable_recovery_pre_empts_it_and_the_cable_is_moved_afterwards(map_path):
    hook = during("move_cable", 3.0, knock_over)
    result = run_case(map_path, [{"type": "cable", "cells": CABLE}], hook)
    assert_success(result)
    assert_flip_pre_empted(result, "cable")


def test_a_flip_during_a_doorway_crossing_pre_empts_it_and_the_door_is_crossed_afterwards(
    map_path,
):
    hook = during("perpendicular_alignment_to_doorway", 1.5, knock_over)
    result = run_case(map_path, [{"type": "doorway", "cell": DOOR}], hook)
    assert_success(result)
    assert_flip_pre_empted(result, "doorway_boundary")


def test_two_cables_met_in_one_sweep_are_each_moved(map_path):
    # Side by side across the dock's room, one free row between them: the first sweep works
    # from that row, beside the second.
    first = {"type": "cable", "cells": [[2, 2], [2, 3]]}
    second = {"type": "cable", "cells": [[4, 2], [4, 3]]}
    result = run_case(map_path, [first, second])
    assert_success(result)
    answered = {
        d["anomaly_id"]
        for d in result["detections"]
        if d["cause"] == "cable" and d["handling"] == "responding"
    }
    assert answered == {"cable:1", "cable:2"}
    sweeps = records(result, "cable")
    assert sweeps[0]["outcome"] == "succeeded"
    # No two sweeps at once: each starts after the one before ended.
    assert all(
        a["finished_at"] <= b["started_at"] for a, b in zip(sweeps, sweeps[1:], strict=False)
    )


def test_a_detection_injected_during_a_recovery_waits_and_is_answered_when_due(map_path):
    def inject(run: Run) -> None:
        run.inject_detection("doorway_boundary", [[3, 5], [4, 5]])

    cable = {"type": "cable", "cells": [[2, 2], [2, 3]]}
    result = run_case(map_path, [cable], during("move_cable", 2.0, inject))
    assert_success(result)
    (injected,) = [d for d in result["detections"] if d["source"] == "injected"]
    assert injected["arrived_while"] == "recovering" and injected["handling"] == "responding"
    (cable,) = [r for r in records(result, "cable") if r["trigger"] == "detection"][:1]
    (door,) = records(result, "doorway_boundary")
    assert cable["started_at"] < injected["sim_time"] < cable["finished_at"]
    assert door["outcome"] == "succeeded" and door["started_at"] >= cable["finished_at"]
    # Queued from its tick until the route came to the door: all of its latency is queue wait.
    assert door["latency_ticks"] == door["queue_wait_ticks"] > 0
    assert door["arrived_while"] == "recovering"
