"""build_pipeline: wire a scenario's detectors, responders, trees and executor for one run."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from app.maps import Cell, GridMap
from app.pipeline.behaviour.executor import Executor
from app.pipeline.behaviour.recovery_trees import MOVE_CABLE, all_trees, known_tree_names
from app.pipeline.behaviour.trees import TREES
from app.pipeline.control.follower import FollowerConfig
from app.pipeline.detection.bank import DetectorBank, build_detectors
from app.pipeline.events import Event, EventBus
from app.pipeline.planning.route_planners import path_finder, plan_route_with, planners_avoiding
from app.pipeline.recovery.controller import RecoveryController
from app.pipeline.recovery.fmea import FmeaTable, load_fmea
from app.pipeline.recovery.records import Intervention
from app.pipeline.recovery.responders import default_responders
from app.pipeline.recovery.responders.cable import CableResponder, SweepPushParams
from app.pipeline.robot_io import RobotIO
from app.scenario import Scenario

SWEEP_PUSH = SweepPushParams(
    push_m=0.20, step_m=0.30, push_speed=0.12, travel_speed=0.18, back_off_m=0.20
)
"""The cable sweep as tuned in MuJoCo: deeper strokes and wider stations than the responder's
defaults cut the passes, and travel stays below the brush's 0.2 m/s jam speed."""


def load_run_fmea(path: Path) -> FmeaTable:
    """The FMEA table a run uses, checked against the recovery trees that exist."""
    return load_fmea(path, known_trees=known_tree_names())


def tree_responders() -> dict[str, bool]:
    """Every tree an FMEA row may name, and whether a responder plans its instructions. A row
    may name one without (the bundled table does, for causes not handled yet): its detection
    then asks a person ("No responder for solution ...")."""
    planned = set(default_responders())
    return {name: name in planned for name in sorted(known_tree_names())}


@dataclass
class Pipeline:
    """What build_pipeline wires: the executor always; detectors and the recovery controller
    when the scenario's pipeline is on."""

    executor: Executor
    detectors: DetectorBank | None = None
    recovery: RecoveryController | None = None


def build_pipeline(
    scenario: Scenario,
    grid: GridMap,
    robot: RobotIO,
    *,
    fmea: FmeaTable,
    bus: EventBus,
    follower: FollowerConfig,
    wall_clock: Callable[[], float],
    publish: Callable[[Event], None],
    on_acknowledged: Callable[[Intervention], None],
) -> Pipeline:
    """The robot's brain for one run, reading only `robot`, the map and its own memory."""
    if not scenario.pipeline:
        executor = Executor(
            robot,
            grid,
            plan_route_with(grid, scenario.planner),
            path_finder(grid),
            trees=dict(TREES),
            follower=follower,
            bus=bus,
            wall_clock=wall_clock,
        )
        return Pipeline(executor)
    detectors = build_detectors(scenario.detection, grid=grid)
    holder: dict[str, RecoveryController] = {}

    def keep_clear() -> frozenset[Cell]:
        ctl = holder.get("ctl")
        return ctl.keep_clear_cells() if ctl is not None else frozenset()

    def blocked() -> frozenset[Cell]:
        ctl = holder.get("ctl")
        return ctl.blocked_cells() if ctl is not None else frozenset()

    plan_route, path_to = planners_avoiding(grid, keep_clear, scenario.planner, blocked=blocked)
    executor = Executor(
        robot,
        grid,
        plan_route,
        path_to,
        trees=all_trees(),
        follower=follower,
        bus=bus,
        wall_clock=wall_clock,
    )
    executor.skip_cleaned_on_resume = True
    executor.keep_clear = keep_clear
    executor.context.blocked = blocked
    responders = default_responders()
    responders[MOVE_CABLE] = CableResponder(SWEEP_PUSH)
    holder["ctl"] = RecoveryController(
        fmea,
        responders,
        executor,
        grid,
        replan=scenario.replan,
        auto_ack_s=scenario.auto_ack_s,
        publish=publish,
        on_acknowledged=on_acknowledged,
        detectors=detectors,
        wall_clock=wall_clock,
    )
    return Pipeline(executor, detectors, holder["ctl"])
