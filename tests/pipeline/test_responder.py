"""The responder controller's state machine (fake executor), and whole recoveries run through
the real executor on the kinematic robot."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from py_trees.common import Status

from app.geometry import ROBOT_RADIUS_M
from app.maps import GridMap
from app.pipeline.behaviour.executor import Executor, ExecutorMode
from app.pipeline.behaviour.instructions import InstructionKind, Move
from app.pipeline.behaviour.recovery_trees import all_trees, known_tree_names
from app.pipeline.detection.bank import build_detectors
from app.pipeline.detection.base import Cause, Detection, DetectionSource, Observation
from app.pipeline.detection.oracle import InjectedAnomaly
from app.pipeline.events import EventBus
from app.pipeline.kinematic import KinematicRobot
from app.pipeline.planning.route_planners import planners_avoiding
from app.pipeline.recovery.arbitration import DetectionQueue, is_due
from app.pipeline.recovery.controller import RecoveryController, ResponderState
from app.pipeline.recovery.fmea import load_fmea
from app.pipeline.recovery.records import InterventionError, ResponseOutcome
from app.pipeline.recovery.responders import default_responders
from app.pipeline.recovery.responders.base import HEADING_OF_MOVE
from app.pipeline.robot_io import Contacts, ImuReading, Pose2D

FMEA = load_fmea(Path(__file__).resolve().parents[2] / "fmea.json", known_trees=known_tree_names())

ROOMS = """
##########
#........#
#........#
#D.......#
#........#
####..####
#........#
#........#
#........#
##########
"""


class FakeExecutor:
    """Records the controller's calls; the test sets `error_tree_status`."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []
        self.error_tree_status = Status.INVALID
        self.cleaned: set[tuple[int, int]] = set()
        self.drive_stalls: list = []

    def enter_error_state(self, reason: str) -> None:
        self.calls.append(("enter", reason))

    def run_tree(self, name, instructions) -> None:
        self.calls.append(("run", name, len(instructions)))
        self.error_tree_status = Status.RUNNING

    def end_error_state(self, *, replan: bool) -> None:
        self.calls.append(("end", replan))


def observe(tick: int, cell=(4, 4), tilt: float = 0.0) -> Observation:
    return Observation(
        tick=tick,
        sim_time=tick * 0.05,
        pose=Pose2D(0.0, 0.0, 0.0),
        imu=ImuReading((math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0), (0, 0, 0), (0, 0, 0)),
        contacts=Contacts(False, (True, True)),
        cell=cell,
    )


def door_detection(tick: int) -> Detection:
    return Detection(
        Cause.DOORWAY_BOUNDARY,
        ((5, 4), (5, 5)),
        {"entering": [5, 4]},
        tick * 0.05,
        tick=tick,
        robot_cell=(3, 4),
        anomaly_id="door",
        source=DetectionSource.ORACLE,
    )


def flip_detection(tick: int) -> Detection:
    return Detection(Cause.WHEELS_OFF_GROUND, (), {}, tick * 0.05, tick=tick, robot_cell=(4, 4))


def make(replan=True, auto_ack_s=None, acked=None, responders=None):
    grid = GridMap.from_text(ROOMS)
    ex = FakeExecutor()
    bus = EventBus()
    ctl = RecoveryController(
        FMEA,
        default_responders() if responders is None else responders,
        ex,
        grid,
        replan=replan,
        auto_ack_s=auto_ack_s,
        publish=bus.publish,
        on_acknowledged=acked,
    )
    return ctl, ex, bus


def test_bt_recovery_runs_in_error_state_and_ends_with_a_replan():
    ctl, ex, bus = make(replan=True)
    ctl.tick(observe(10, cell=(3, 4)), [door_detection(10)])
    assert ctl.state is ResponderState.RECOVERING and ctl.detail == "recovering"
    assert ex.calls[0] == ("enter", "doorway_boundary")
    assert ex.calls[1][:2] == ("run", "perpendicular_alignment_to_doorway")
    record = ctl.current_response
    assert record is not None and record.latency_ticks == 0
    ctl.tick(observe(11, cell=(3, 4)))
    assert ctl.state is ResponderState.RECOVERING and len(ex.calls) == 2
    ex.error_tree_status = Status.SUCCESS
    ctl.tick(observe(12))
    assert ctl.state is ResponderState.IDLE and ctl.detail == ""
    assert ex.calls[-1] == ("end", True)
    assert [e.kind for e in bus.history()] == [
        "detection",
        "fmea_match",
        "recovery_started",
        "recovery_finished",
    ]
    report = ctl.report()
    (rec,) = report["recoveries"]
    assert rec["outcome"] == "succeeded" and rec["latency_ticks"] == 0
    assert rec["details"]["approach_cell"] == [3, 4]
    assert report["detections"][0]["handling"] == "responding"


def test_without_replanning_the_remaining_instructions_resume():
    ctl, ex, _ = make(replan=False)
    ctl.tick(observe(1, cell=(3, 4)), [door_detection(1)])
    ex.error_tree_status = Status.SUCCESS
    ctl.tick(observe(2))
    assert ex.calls[-1] == ("end", False)


def test_failed_recovery_asks_a_person_and_resumes_after_the_ack():
    acked = []
    ctl, ex, bus = make(acked=acked.append)
    ctl.tick(observe(1, cell=(3, 4)), [door_detection(1)])
    ex.error_tree_status = Status.FAILURE
    ctl.tick(observe(2))
    assert ctl.state is ResponderState.AWAITING_INTERVENTION
    assert ex.calls[-1] == ("run", "await_manual_intervention", 0)
    pending = ctl.pending_intervention
    assert pending is not None and "failed" in pending.message
    ctl.tick(observe(3))
    assert ctl.state is ResponderState.AWAITING_INTERVENTION  # nobody has come yet
    with pytest.raises(InterventionError, match="not pending"):
        ctl.acknowledge(pending.id + 1)
    ctl.acknowledge(pending.id)
    assert acked == [pending] and pending.acked_by == "person"
    with pytest.raises(InterventionError, match="no intervention"):
        ctl.acknowledge()
    ctl.tick(observe(4))
    assert ctl.state is ResponderState.IDLE and ex.calls[-1] == ("end", True)
    assert ctl.responses[0].outcome is ResponseOutcome.FAILED
    kinds = [e.kind for e in bus.history()]
    assert kinds[-3:] == ["recovery_finished", "intervention_raised", "intervention_acked"]


def test_flip_waits_for_the_ack_and_an_upright_robot():
    ctl, ex, _ = make(auto_ack_s=30.0)
    ctl.tick(observe(100, tilt=3.0), [flip_detection(100)])
    assert ctl.state is ResponderState.AWAITING_INTERVENTION
    assert ex.calls == [("enter", "wheels_off_ground"), ("run", "await_manual_intervention", 0)]
    pending = ctl.pending_intervention
    assert pending is not None and pending.message == "Place robot upright"
    ctl.tick(observe(699, tilt=3.0))  # 29.95 s later: not yet
    assert not pending.acknowledged
    ctl.tick(observe(700, tilt=3.0))  # 30 s: the stand-in person acknowledges...
    assert pending.acked_by == "auto" and pending.acked_at == pytest.approx(35.0)
    assert ctl.state is ResponderState.AWAITING_INTERVENTION  # ...but it is still upside down
    ctl.tick(observe(701, tilt=0.05))
    assert ctl.state is ResponderState.IDLE and ex.calls[-1] == ("end", True)
    (intervention,) = ctl.report()["interventions"]
    assert intervention["resumed_at"] == pytest.approx(35.05)
    assert ctl.responses[0].outcome is ResponseOutcome.SUCCEEDED


def test_a_flip_during_a_recovery_aborts_it():
    ctl, ex, _ = make()
    ctl.tick(observe(1, cell=(3, 4)), [door_detection(1)])
    ctl.tick(observe(2, tilt=2.5), [flip_detection(2), door_detection(2)])
    assert ctl.state is ResponderState.AWAITING_INTERVENTION
    assert [r.outcome for r in ctl.responses] == [ResponseOutcome.ABORTED, ResponseOutcome.RUNNING]
    handling = [d["handling"] for d in ctl.report()["detections"]]
    # The aborted door recovery waits in the queue; the door seen again joins it.
    assert handling == ["responding", "responding", "merged"]
    assert [d.cause for d in ctl.queued] == [Cause.DOORWAY_BOUNDARY]


def test_a_stranding_during_a_recovery_pre_empts_it_a_cable_waits():
    # High-centred on a ridge is an "error" in the FMEA, the door's recovery a "warning": the
    # robot cannot go on with the crossing, so the stranding's own recovery takes over.
    ctl, ex, _ = make()
    ctl.tick(observe(1, cell=(3, 4)), [door_detection(1)])
    cable = Detection(Cause.CABLE, ((7, 2), (7, 3)), {}, 0.1, tick=2, robot_cell=(4, 4))
    ctl.tick(observe(2, cell=(4, 4)), [cable])
    assert ctl.current_response.detection.cause is Cause.DOORWAY_BOUNDARY
    assert ctl.detections[-1]["handling"] == "queued"
    stranded = Detection(Cause.HIGH_CENTRED, ((5, 4),), {}, 0.15, tick=3, robot_cell=(5, 4))
    ctl.tick(observe(3, cell=(5, 4), tilt=0.1), [stranded])
    assert ctl.detections[-1]["handling"] == "responding"
    assert ctl.responses[0].outcome is ResponseOutcome.ABORTED
    assert ctl.responses[-1].detection is stranded
    # The aborted door recovery waits first in the queue, the cable after it.
    assert [d.cause for d in ctl.queued] == [Cause.DOORWAY_BOUNDARY, Cause.CABLE]


def test_a_cable_found_in_the_doorway_being_crossed_pre_empts_the_crossing():
    ctl, ex, _ = make()
    ctl.tick(observe(1, cell=(3, 4)), [door_detection(1)])
    elsewhere = Detection(Cause.CABLE, ((8, 2), (8, 3)), {}, 0.1, tick=2, robot_cell=(4, 4))
    ctl.tick(observe(2, cell=(4, 4)), [elsewhere])
    assert ctl.detections[-1]["handling"] == "queued"  # a warning does not pre-empt a warning
    in_door = Detection(Cause.CABLE, ((5, 5), (6, 5)), {}, 0.15, tick=3, robot_cell=(4, 5))
    ctl.tick(observe(3, cell=(4, 5)), [in_door])
    assert ctl.detections[-1]["handling"] == "responding"
    assert ctl.responses[0].outcome is ResponseOutcome.ABORTED
    assert ctl.current_response.detection is in_door


def test_a_doorway_that_comes_due_brings_the_cable_lying_in_it_first():
    queue = DetectionQueue()
    door = Detection(Cause.DOORWAY_BOUNDARY, ((5, 4), (5, 5)), {}, 0.0, tick=1)
    cable = Detection(Cause.CABLE, ((5, 5), (5, 6)), {}, 0.0, tick=2)
    queue.add(door)
    queue.add(cable)
    obs = Observation(
        tick=3, sim_time=0.15, pose=Pose2D(0.0, 0.0, 0.0),
        imu=ImuReading((1.0, 0.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0)),
        contacts=Contacts(False, (True, True)), cell=(4, 4), planned_cells=((5, 4),),
    )  # fmt: skip
    assert not is_due(cable, obs) and is_due(door, obs)
    pick, _ = queue.next_due(obs, FMEA.lookup)
    assert pick is cable
    pick, _ = queue.next_due(obs, FMEA.lookup)
    assert pick is door


def test_most_severe_detection_first_and_others_queued():
    ctl, ex, _ = make()
    ctl.tick(observe(5, cell=(3, 4), tilt=2.0), [door_detection(5), flip_detection(5)])
    assert ctl.current_response.detection.cause is Cause.WHEELS_OFF_GROUND
    assert [d["handling"] for d in ctl.detections] == ["queued", "responding"]
    ctl.tick(observe(6, cell=(3, 4)), [door_detection(6)])
    assert ctl.detections[-1]["handling"] == "merged"
    assert len(ctl.queued) == 1


def test_a_cause_without_a_responder_raises_an_intervention_saying_so():
    registry = default_responders()
    del registry["perpendicular_alignment_and_speed"]
    ctl, ex, _ = make(responders=registry)
    rug = Detection(
        Cause.SMALL_SURFACE_CHANGE, (), {}, 0.0, tick=3, source=DetectionSource.INJECTED
    )
    ctl.tick(observe(3), [rug])
    assert ctl.state is ResponderState.AWAITING_INTERVENTION
    message = ctl.pending_intervention.message
    assert "No responder for solution 'perpendicular_alignment_and_speed'" in message
    assert ctl.responses[0].outcome is ResponseOutcome.NO_RESPONDER


def test_a_plan_that_cannot_be_made_raises_an_intervention():
    ctl, ex, _ = make()
    cable = Detection(Cause.CABLE, (), {}, 0.0, tick=3)
    ctl.tick(observe(3), [cable])
    assert ctl.responses[0].outcome is ResponseOutcome.UNPLANNED
    assert "could not be planned (the cable detection reported no cells)" in (
        ctl.pending_intervention.message
    )


def test_a_cause_without_an_fmea_row_is_only_recorded():
    ctl, ex, bus = make()
    ctl.fmea = type(FMEA)(tuple(r for r in FMEA if r.cause is not Cause.CABLE))
    ctl.tick(observe(1), [Detection(Cause.CABLE, ((1, 1),), {}, 0.0, tick=1)])
    assert ctl.state is ResponderState.IDLE and ex.calls == []
    assert ctl.detections[0]["handling"] == "no_fmea_row"


# ---------------------------------------------------------------------------------------------
# Whole recoveries through the real executor, on the kinematic robot
# ---------------------------------------------------------------------------------------------


def run_headless(grid, anomalies, *, replan, flip_at=None, max_ticks=20000, watch=None):
    """The loop the runtime runs: observe, detect, respond, execute, step (20 Hz).

    `watch(executor, controller, robot)` is called after every step.
    """
    robot = KinematicRobot(grid)
    bank = build_detectors(anomalies=anomalies)
    holder: dict[str, RecoveryController] = {}
    plan_route, path_to = planners_avoiding(grid, lambda: holder["ctl"].keep_clear_cells())
    ex = Executor(robot, grid, plan_route, path_to, trees=all_trees())

    def person_helps(_intervention) -> None:
        robot.tilt = 0.0

    ctl = RecoveryController(
        FMEA,
        default_responders(),
        ex,
        grid,
        replan=replan,
        auto_ack_s=20.0,
        on_acknowledged=person_helps,
        detectors=bank,
    )
    holder["ctl"] = ctl
    ex.start()
    for tick in range(max_ticks):
        if flip_at is not None and tick == flip_at:
            robot.tilt = math.pi
        planned = []
        if not ex.in_error_state:
            for ins in ex.remaining_instructions[:3]:
                if ins.kind is not InstructionKind.MOVE:
                    break
                planned.append(ins.cell)
        obs = Observation.read(robot, grid, tick=tick, planned_cells=planned)
        before = ctl.current_response
        ctl.tick(obs, bank.run(obs))
        if before is not None and before.keep_clear and ctl.current_response is None:
            # The runtime refreshes a cable's cells from the sim; here the cable moves as planned.
            cells = {tuple(c) for c in before.details["expected_cable_cells"]}
            bank.oracle(Cause.CABLE).set_anomalies(
                [InjectedAnomaly(before.detection.anomaly_id, Cause.CABLE, cells)]
            )
        ex.tick()
        robot.advance(0.05)
        if watch is not None:
            watch(ex, ctl, robot)
        if ex.mode in (ExecutorMode.FINISHED, ExecutorMode.FAILED):
            break
    return ex, ctl, robot


def test_doorway_run_crosses_straight_and_replanning_is_faster():
    grid = GridMap.from_text(ROOMS)
    door = [InjectedAnomaly("door", Cause.DOORWAY_BOUNDARY, {(5, 4), (5, 5)})]
    results = {}
    for replan in (True, False):
        ex, ctl, robot = run_headless(grid, door, replan=replan)
        assert ex.mode is ExecutorMode.FINISHED
        assert ex.cleaned >= set(grid.reachable_cells())
        recoveries = ctl.report()["recoveries"]
        assert recoveries and all(r["outcome"] == "succeeded" for r in recoveries)
        assert all(r["latency_ticks"] == 0 for r in recoveries)
        # Both lanes of the two-cell door were crossed.
        assert {r["details"]["lane"] for r in recoveries} == {4, 5}
        results[replan] = robot.sim_time
    assert results[True] < results[False]


class CableRunWatch:
    """What the kinematic robot shows of a cable recovery: its poses while the move_cable tree
    runs, the cell it stands in when the tree ends, and each coverage plan made after that."""

    def __init__(self, grid: GridMap) -> None:
        self.grid = grid
        self.sweep: list[Pose2D] = []
        self.end_cell: tuple[int, int] | None = None
        self.replans: list[dict] = []

    def __call__(self, ex: Executor, ctl: RecoveryController, robot: KinematicRobot) -> None:
        if ex.mode is ExecutorMode.ERROR_TREE and ex.error_tree_name == "move_cable":
            self.sweep.append(robot.pose())
        elif self.sweep and self.end_cell is None:
            # The tree finished on this tick; the robot was stopped where it ended.
            pose = robot.pose()
            self.end_cell = self.grid.world_to_cell(pose.x, pose.y)
        if ex.plans > 1 + len(self.replans):
            self.replans.append(
                {
                    "start": ex.context.current_cell(),
                    "cleaned": frozenset(ex.cleaned),
                    "cells": {i.cell for i in ex.instructions if i.cell is not None},
                    "moves": len(ex.instructions),
                }
            )


def stroke_reaches_across(grid: GridMap, sweep: list[Pose2D], cable_cell, push: Move) -> bool:
    """Whether a stroke (the robot driving forwards in the push direction) in line with
    `cable_cell` (centre within half a cell across the push direction) took the rim past the
    cable cell's far edge. Steps along the cable between strokes do not count."""
    heading = HEADING_OF_MOVE[push]
    ux, uy = math.cos(heading), math.sin(heading)
    cx, cy = grid.cell_to_world(cable_cell)
    far_edge = grid.cell_size / 2
    for before, pose in zip(sweep, sweep[1:], strict=False):
        mx, my = pose.x - before.x, pose.y - before.y
        forwards, sideways = mx * ux + my * uy, abs(-uy * mx + ux * my)
        if forwards <= sideways:
            continue
        dx, dy = pose.x - cx, pose.y - cy
        across = abs(-uy * dx + ux * dy)
        if across <= grid.cell_size / 2 and dx * ux + dy * uy + ROBOT_RADIUS_M > far_edge:
            return True
    return False


def test_cable_run_sweeps_across_the_whole_cable_and_replans_over_the_dirty_cells():
    """The kinematic robot cannot move a cable (the oracle is told it moved as planned), so
    this checks what the robot's own motion shows: the strokes, where it ends, the new route."""
    grid = GridMap.from_text(
        "\n".join(["##########", "#D.......#"] + ["#........#"] * 6 + ["##########"])
    )
    cable_cells = {(4, c) for c in range(2, 7)}
    cable = [InjectedAnomaly("cable", Cause.CABLE, cable_cells)]
    results = {}
    for replan in (True, False):
        watch = CableRunWatch(grid)
        ex, ctl, robot = run_headless(grid, cable, replan=replan, watch=watch)
        assert ex.mode is ExecutorMode.FINISHED
        assert ex.cleaned >= set(grid.reachable_cells())
        (recovery,) = ctl.report()["recoveries"]
        assert (recovery["cause"], recovery["tree"]) == ("cable", "move_cable")
        assert recovery["outcome"] == "succeeded" and recovery["latency_ticks"] == 0
        details = recovery["details"]
        assert details["cable_cells"] == [list(c) for c in sorted(cable_cells)]
        # At every station along the cable a stroke took the rim past the cable's far edge.
        push = Move(details["push"])
        assert all(stroke_reaches_across(grid, watch.sweep, c, push) for c in cable_cells)
        (detection,) = ctl.report()["detections"]
        detected_at = tuple(detection["robot_cell"])
        if replan:
            # No trip back: a new route over the cells not yet cleaned starts where it ended.
            assert watch.end_cell == tuple(details["return_cell"])
            (plan,) = watch.replans
            assert plan["start"] == watch.end_cell
            dirty = set(grid.reachable_cells()) - plan["cleaned"]
            assert plan["cleaned"] and dirty <= plan["cells"]
            assert plan["moves"] < len(grid.reachable_cells())  # not the whole room again
        else:
            # Back to the cell it was detected from; the old route's instructions carry on.
            assert watch.end_cell == detected_at == tuple(details["return_cell"])
            assert watch.replans == []
        results[replan] = robot.sim_time
    assert results[True] < results[False]


def test_flip_run_resumes_after_the_auto_ack():
    grid = GridMap.from_text(ROOMS)
    ex, ctl, robot = run_headless(grid, [], replan=True, flip_at=200)
    assert ex.mode is ExecutorMode.FINISHED
    assert ex.cleaned >= set(grid.reachable_cells())
    (intervention,) = ctl.report()["interventions"]
    assert intervention["acked_by"] == "auto"
    assert intervention["acked_at"] - intervention["raised_at"] == pytest.approx(20.0)


def test_acknowledging_a_cable_intervention_settles_the_cable():
    grid = GridMap.from_text(ROOMS)
    ex = FakeExecutor()
    cable = InjectedAnomaly("c", Cause.CABLE, {(2, 2), (2, 3)})
    door = InjectedAnomaly("d", Cause.DOORWAY_BOUNDARY, {(5, 4), (5, 5)})
    bank = build_detectors(anomalies=[cable, door])
    ctl = RecoveryController(FMEA, {}, ex, grid, detectors=bank)  # no responders at all
    hit = Detection(Cause.CABLE, ((2, 2), (2, 3)), {}, 0.0, tick=1, anomaly_id="c")
    ctl.tick(observe(1), [hit])
    assert ctl.responses[0].outcome is ResponseOutcome.NO_RESPONDER
    ctl.acknowledge()
    assert bank.oracle(Cause.CABLE).anomalies == []  # the person took the cable away
    ctl.tick(observe(2))
    doorway = Detection(Cause.DOORWAY_BOUNDARY, door.cells, {}, 0.0, tick=3, anomaly_id="d")
    ctl.tick(observe(3), [doorway])
    ctl.acknowledge()
    assert [a.anomaly_id for a in bank.oracle(Cause.DOORWAY_BOUNDARY).anomalies] == ["d"]


def start_cable_recovery():
    """A room with a 5-cell cable; its detection has started a move_cable recovery."""
    grid = GridMap.from_text(
        "\n".join(["##########", "#D.......#"] + ["#........#"] * 6 + ["##########"])
    )
    ex = FakeExecutor()
    cable = InjectedAnomaly("c", Cause.CABLE, {(4, c) for c in range(2, 7)})
    bank = build_detectors(anomalies=[cable])
    ctl = RecoveryController(FMEA, default_responders(), ex, grid, detectors=bank)
    hit = Detection(
        Cause.CABLE, tuple(sorted(cable.cells)), {}, 0.0, tick=1, robot_cell=(2, 4), anomaly_id="c"
    )
    ctl.tick(observe(1, cell=(2, 4)), [hit])
    return grid, ex, cable, bank, ctl


def expected_cells(ctl) -> frozenset:
    (record,) = ctl.responses
    return frozenset(tuple(c) for c in record.details["expected_cable_cells"])


def test_keep_clear_cells_come_from_the_memory_never_from_the_oracle_feed():
    """The pipeline knows an anomaly only where it was detected and where its own recovery
    expects to have left it; the runtime's oracle feed (live cable vertices) is not read."""
    grid, ex, cable, bank, ctl = start_cable_recovery()
    expected = expected_cells(ctl)
    # While the recovery runs: where the cable was detected and where it should end up.
    assert ctl.keep_clear_cells() == cable.cells | expected
    ex.error_tree_status = Status.SUCCESS
    ctl.tick(observe(2))
    assert ctl.keep_clear_cells() == expected
    # The runtime tells the oracle the cable's live vertices now lie elsewhere: nothing changes
    # until the oracle fires on them.
    moved = InjectedAnomaly("c", Cause.CABLE, {(6, c) for c in range(2, 7)})
    bank.oracle(Cause.CABLE).set_anomalies([moved])
    assert ctl.keep_clear_cells() == expected
    plan_route, path_to = planners_avoiding(grid, ctl.keep_clear_cells)
    assert not set(path_to((2, 4), (7, 8))[1:-1]) & expected
    # Cleaned cable cells are kept off; ones not yet cleaned stay targets (driven slowly).
    route = plan_route((2, 4), expected)
    assert not {i.cell for i in route} & expected
    route = plan_route((2, 4), frozenset())
    assert expected <= {i.cell for i in route}


def test_a_pushed_cable_detected_again_is_avoided_where_it_was_sensed_not_pushed_again():
    grid, ex, cable, bank, ctl = start_cable_recovery()
    ex.error_tree_status = Status.SUCCESS
    ctl.tick(observe(2))
    assert [c for c in ex.calls if c[0] == "end"] == [("end", True)]
    again = Detection(
        Cause.CABLE, ((6, 3), (6, 4), (6, 5)), {}, 3.0, tick=3, robot_cell=(5, 1), anomaly_id="c"
    )
    ctl.tick(observe(3, cell=(5, 1)), [again])
    assert len(ctl.responses) == 1  # no second push
    assert ctl.report()["detections"][-1]["handling"] == "keep_clear"
    assert ctl.keep_clear_cells() == frozenset(again.cells)
    assert ctl.state is ResponderState.IDLE
    # The route was repaired around it.
    assert [c for c in ex.calls if c[0] == "end"] == [("end", True)] * 2
    # A sensor detection (no anomaly id) next to the remembered cells is the same cable.
    sensed = Detection(Cause.CABLE, ((7, 4), (7, 5)), {}, 4.0, tick=4, robot_cell=(8, 1))
    ctl.tick(observe(4, cell=(8, 1)), [sensed])
    assert len(ctl.responses) == 1
    assert ctl.keep_clear_cells() == frozenset(sensed.cells)
    # The brush caught it after all: that is answered with a recovery.
    caught = Detection(
        Cause.CABLE, ((7, 4),), {"rule": "brush_load"}, 5.0, tick=5, robot_cell=(8, 4)
    )
    ctl.tick(observe(5, cell=(8, 4)), [caught])
    assert len(ctl.responses) == 2


def test_a_failed_cable_recovery_leaves_nothing_to_keep_clear():
    _, ex, _, _, ctl = start_cable_recovery()
    ex.error_tree_status = Status.FAILURE
    ctl.tick(observe(2))
    assert ctl.pending_intervention is not None
    assert ctl.keep_clear_cells() == frozenset()


def test_a_succeeded_cable_recovery_keeps_the_oracle_watching_it():
    """The oracle may fire again on the pushed cable's current cells (a second detection);
    the memory then keeps the route off it."""
    grid, ex, cable, bank, ctl = start_cable_recovery()
    ex.error_tree_status = Status.SUCCESS
    ctl.tick(observe(2))
    assert [a.anomaly_id for a in bank.oracle(Cause.CABLE).anomalies] == ["c"]
    assert ctl.memory.match(ctl.responses[0].detection).moved


class StubChecker:
    """Says what the floor array saw when each sweep ended."""

    def __init__(self, *checks) -> None:
        self.checks = list(checks)
        self.lanes: list[frozenset] = []

    def check(self, obs, lane):
        self.lanes.append(lane)
        return self.checks.pop(0)


def test_a_sweep_that_left_the_cable_on_the_lane_is_swept_once_more_then_a_person_asked():
    from app.pipeline.recovery.outcome import SweepCheck

    grid, ex, cable, bank, ctl = start_cable_recovery()
    expected = expected_cells(ctl)
    still = SweepCheck(
        sensed=True, cable_cells=frozenset({(4, 3), (4, 4)}), in_lane=frozenset({(4, 3), (4, 4)})
    )
    ctl.sweep_checker = StubChecker(still, still)
    ex.error_tree_status = Status.SUCCESS
    ctl.tick(observe(2, cell=(3, 4)))
    assert ctl.sweep_checker.lanes == [cable.cells - expected]
    first, second = ctl.responses
    assert first.outcome is ResponseOutcome.INCOMPLETE
    assert first.details["outcome_check"]["in_lane"] == [[4, 3], [4, 4]]
    assert second.detection.evidence["rule"] == "sweep_check"
    assert second.details["attempt"] == 2
    assert {(4, 3), (4, 4)} <= set(second.detection.cells)
    assert ctl.state is ResponderState.RECOVERING
    ex.error_tree_status = Status.SUCCESS
    ctl.tick(observe(3, cell=(3, 4)))
    assert second.outcome is ResponseOutcome.FAILED
    assert "still on cells" in ctl.pending_intervention.message
    assert "upright" not in ctl.pending_intervention.message


def test_a_sweep_checked_clear_remembers_where_the_cable_was_seen():
    from app.pipeline.recovery.outcome import SweepCheck

    grid, ex, cable, bank, ctl = start_cable_recovery()
    expected = expected_cells(ctl)
    seen = frozenset({(6, 3)})
    ctl.sweep_checker = StubChecker(SweepCheck(sensed=True, cable_cells=seen))
    ex.error_tree_status = Status.SUCCESS
    ctl.tick(observe(2, cell=(3, 4)))
    (record,) = ctl.responses
    assert record.outcome is ResponseOutcome.SUCCEEDED
    assert record.details["outcome_check"]["cleared"] is True
    assert ctl.keep_clear_cells() == expected | seen


def test_stalled_strokes_are_reported_in_the_recovery_record():
    from app.pipeline.control.follower import DriveStall

    grid, ex, cable, bank, ctl = start_cable_recovery()
    ex.drive_stalls = [DriveStall(-1.0, 1, 0.1, 0.05), DriveStall(0.07, 7, 0.1, 0.06)]
    ex.error_tree_status = Status.SUCCESS
    ctl.tick(observe(2))
    (record,) = ctl.responses
    assert record.details["stalled_strokes"] == [
        {"sim_time": 0.07, "distance_m": 0.1, "short_by_m": 0.06}
    ]


def test_a_detection_while_busy_is_queued_and_answered_once_due():
    grid, ex, cable, bank, ctl = start_cable_recovery()
    door = Detection(Cause.DOORWAY_BOUNDARY, ((6, 5), (7, 5)), {}, 0.1, tick=2, anomaly_id="d")
    again = Detection(Cause.CABLE, tuple(sorted(cable.cells)), {}, 0.1, tick=2, anomaly_id="c")
    ctl.tick(observe(2, cell=(3, 4)), [door, again])
    handling = [d["handling"] for d in ctl.report()["detections"]]
    assert handling == ["responding", "queued", "merged"]
    assert ctl.queued == (door,)
    ex.error_tree_status = Status.SUCCESS
    ctl.tick(observe(3, cell=(3, 4)))  # idle now, but the door is not on the way yet
    assert ctl.state is ResponderState.IDLE and ctl.queued == (door,)
    due = Observation(**{**observe(9, cell=(5, 5)).__dict__, "planned_cells": ((6, 5),)})
    ctl.tick(due)
    assert ctl.queued == ()
    record = ctl.responses[-1]
    assert record.detection is door and record.latency_ticks == 7
    assert ctl.report()["detections"][1]["handling"] == "responding"


def test_a_flip_pre_empts_a_recovery_which_is_planned_again_afterwards():
    grid, ex, cable, bank, ctl = start_cable_recovery()
    flip = Detection(Cause.WHEELS_OFF_GROUND, (), {}, 0.1, tick=2)
    ctl.tick(observe(2, cell=(3, 4), tilt=2.0), [flip])
    first = ctl.responses[0]
    assert first.outcome is ResponseOutcome.ABORTED
    assert ctl.queued == (first.detection,)
    ctl.acknowledge()
    due = Observation(**{**observe(3, cell=(3, 4)).__dict__, "planned_cells": ((4, 4),)})
    ctl.tick(due)  # upright: the intervention ends, then the cable is due again
    assert ctl.responses[-1].detection is first.detection
    assert ctl.state is ResponderState.RECOVERING


def test_a_cable_in_a_waiting_doorway_is_moved_first():
    grid = GridMap.from_text(ROOMS)
    ex = FakeExecutor()
    ctl = RecoveryController(FMEA, default_responders(), ex, grid)
    door = Detection(Cause.DOORWAY_BOUNDARY, ((5, 4), (5, 5)), {}, 0.0, tick=1, anomaly_id="d")
    cable = Detection(Cause.CABLE, ((4, 4), (4, 5)), {}, 0.0, tick=1, anomaly_id="c")
    ctl.tick(observe(1, cell=(2, 4)), [door, cable])
    assert ctl.responses[0].detection is cable
    assert ctl.queued == (door,)


# -- several requests open at once, and latency ----------------------------------------------


def test_a_flip_while_a_person_is_asked_for_help_raises_its_own_request():
    acked = []
    ctl, ex, bus = make(acked=acked.append)
    ctl.tick(observe(1, cell=(3, 4)), [door_detection(1)])
    ex.error_tree_status = Status.FAILURE
    ctl.tick(observe(2))  # the door recovery failed: "please help" (transient warning)
    (help_request,) = ctl.pending_interventions
    ctl.tick(observe(3, tilt=2.5), [flip_detection(3)])
    upright = next(i for i in ctl.interventions if i.message == "Place robot upright")
    # Both open, the flip (permanent error) first although it is the newer.
    assert ctl.pending_interventions == (upright, help_request)
    assert ctl.pending_intervention is upright
    assert [d["handling"] for d in ctl.detections] == ["responding", "responding"]
    assert ctl.detections[1]["arrived_while"] == "awaiting_intervention"
    ctl.acknowledge(upright.id)
    assert acked == [upright] and not help_request.acknowledged
    assert ctl.pending_interventions == (help_request,)
    for tick in (4, 5):  # upright now, but the other request is still open
        ctl.tick(observe(tick))
        assert ctl.state is ResponderState.AWAITING_INTERVENTION
    assert ctl.pending_interventions == (help_request,)
    ctl.acknowledge()  # None: the most urgent one left
    assert acked == [upright, help_request]
    ctl.tick(observe(6))
    assert ctl.state is ResponderState.IDLE and ex.calls[-1] == ("end", True)
    assert upright.resumed_at == help_request.resumed_at == pytest.approx(0.3)
    assert [r.outcome for r in ctl.responses] == [ResponseOutcome.FAILED, ResponseOutcome.SUCCEEDED]
    raised = [e for e in bus.history() if e.kind == "intervention_raised"]
    assert [e.intervention_id for e in raised] == [help_request.id, upright.id]


def test_acknowledging_one_request_leaves_the_others_pending_until_each_is_acknowledged():
    ctl, ex, _ = make(auto_ack_s=10.0)
    cable = Detection(Cause.CABLE, (), {}, 0.0, tick=1)  # no cells: cannot be planned
    ctl.tick(observe(1), [cable])
    ctl.tick(observe(41, tilt=2.5), [flip_detection(41)])  # 2 s later
    first, second = ctl.interventions
    assert ctl.pending_interventions == (second, first)
    with pytest.raises(InterventionError, match="not pending"):
        ctl.acknowledge(first.id + 7)
    ctl.tick(observe(201, tilt=2.5))  # 10 s after the first: only that one is acknowledged
    assert first.acked_by == "auto" and not second.acknowledged
    assert ctl.pending_interventions == (second,)
    ctl.tick(observe(202))
    assert ctl.state is ResponderState.AWAITING_INTERVENTION
    ctl.tick(observe(241))  # 10 s after the second
    assert second.acked_by == "auto"
    assert ctl.state is ResponderState.IDLE
    assert [i["severity"] for i in ctl.report()["interventions"]] == [
        {"kind": "transient", "level": "warning"},
        {"kind": "permanent", "level": "error"},
    ]


def test_a_second_flip_of_the_same_episode_joins_the_open_request():
    ctl, ex, _ = make()
    ctl.tick(observe(1, tilt=2.5), [flip_detection(1)])
    ctl.tick(observe(2, tilt=2.5), [flip_detection(2)])
    assert len(ctl.interventions) == 1
    assert [d["handling"] for d in ctl.detections] == ["responding", "merged"]


def test_pending_requests_are_ordered_by_level_then_permanence_then_age():
    from app.pipeline.recovery.fmea import Severity, SeverityKind, SeverityLevel
    from app.pipeline.recovery.records import Intervention

    def request(ident, raised_at, kind, level):
        severity = Severity(SeverityKind(kind), SeverityLevel(level))
        return Intervention(ident, "x", "m", raised_at, severity=severity)

    items = [
        request(1, 0.0, "transient", "info"),
        request(2, 1.0, "transient", "warning"),
        request(3, 2.0, "permanent", "warning"),
        request(4, 3.0, "transient", "error"),
        request(5, 4.0, "permanent", "error"),
        request(6, 5.0, "permanent", "error"),
        Intervention(7, "x", "m", -1.0),
    ]
    assert [i.id for i in sorted(items, key=lambda i: i.urgency)] == [5, 6, 4, 3, 2, 1, 7]


def test_each_recovery_reports_its_latency_queue_wait_and_what_it_arrived_during():
    grid, ex, cable, bank, ctl = start_cable_recovery()
    door = Detection(Cause.DOORWAY_BOUNDARY, ((6, 5), (7, 5)), {}, 0.1, tick=2, anomaly_id="d")
    ctl.tick(observe(2, cell=(3, 4)), [door])
    flip = Detection(Cause.WHEELS_OFF_GROUND, (), {}, 0.15, tick=3)
    ctl.tick(observe(3, cell=(3, 4), tilt=2.0), [flip])  # pre-empts the cable sweep
    ctl.acknowledge()
    ctl.tick(Observation(**{**observe(5, cell=(3, 4)).__dict__, "planned_cells": ((4, 4),)}))
    ex.error_tree_status = Status.SUCCESS
    ctl.tick(observe(6, cell=(3, 4)))
    ctl.tick(Observation(**{**observe(9, cell=(5, 5)).__dict__, "planned_cells": ((6, 5),)}))
    records = {(r.detection.cause, r.trigger): r.to_dict() for r in ctl.responses}
    first = records[(Cause.CABLE, "detection")]
    assert (first["latency_ticks"], first["queue_wait_ticks"], first["arrived_while"]) == (
        0,
        0,
        "idle",
    )
    upright = records[(Cause.WHEELS_OFF_GROUND, "detection")]
    assert upright["latency_ticks"] == 0 and upright["arrived_while"] == "recovering"
    again = records[(Cause.CABLE, "pre_empted")]
    assert again["latency_ticks"] == 4 and again["queue_wait_ticks"] == 2
    door_record = records[(Cause.DOORWAY_BOUNDARY, "detection")]
    assert door_record["arrived_while"] == "recovering"
    assert door_record["latency_ticks"] == door_record["queue_wait_ticks"] == 7
    assert door_record["latency_s"] == pytest.approx(0.35)


def test_a_detection_waiting_behind_another_of_its_own_tick_counts_as_arriving_busy():
    grid = GridMap.from_text(
        "\n".join(["##########", "#D.......#"] + ["#........#"] * 6 + ["##########"])
    )
    ctl = RecoveryController(FMEA, default_responders(), FakeExecutor(), grid)
    cable = Detection(Cause.CABLE, tuple((4, c) for c in range(2, 7)), {}, 0.05, tick=1,
                      robot_cell=(2, 4), anomaly_id="c")  # fmt: skip
    flip = Detection(Cause.WHEELS_OFF_GROUND, (), {}, 0.05, tick=1)
    ctl.tick(observe(1, cell=(2, 4), tilt=2.0), [cable, flip])
    by_cause = {d["cause"]: d for d in ctl.detections}
    assert by_cause["wheels_off_ground"]["handling"] == "responding"
    assert by_cause["wheels_off_ground"]["arrived_while"] == "idle"
    assert by_cause["cable"]["handling"] == "queued"
    assert by_cause["cable"]["arrived_while"] == "took_another"
