"""The pipeline decides only from RobotIO readings, the map and its own memory.

Whole scenarios (a threshold, a cable and a flip) run in both detection modes with the
runtime's ground-truth feed replaced by one that raises when read by anything but the referee,
in oracle mode the oracle detectors inside their `detect`, and the person acknowledging a
request for help (who takes away the cable they were sent to); and with every simulator
method that is not part of RobotIO raising when the pipeline calls it.
"""

from __future__ import annotations

import functools
import sys

import pytest

import app.runtime.run as run_module
from app.pipeline.detection.base import Cause
from app.pipeline.detection.oracle import OracleDetector
from app.pipeline.robot_io import RobotIO
from app.runtime import Run
from app.runtime.truth import GroundTruth
from app.scenario import Scenario
from app.sim.simulator import Simulator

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

ANOMALIES = [
    {"type": "doorway", "cell": [3, 5]},
    {"type": "cable", "cells": [[5, 7], [5, 8], [5, 9], [5, 10]]},
    {"type": "flip", "at_s": 15},
]


class LeakError(AssertionError):
    """Ground truth reached a reader that may not have it."""


def _caller_module(depth: int) -> str:
    return sys._getframe(depth + 1).f_globals.get("__name__", "")


class GuardedTruth(GroundTruth):
    """The runtime's feed, refusing every reader but the referee and the oracles' detect."""

    reads: dict[str, int]

    def __init__(self, *args, **kwargs) -> None:
        self.reads = {"referee": 0, "oracle": 0}
        super().__init__(*args, **kwargs)

    def referee_cells(self):
        if _caller_module(1) != "app.runtime.referee":
            raise LeakError(f"referee_cells read by {_caller_module(1)}")
        self.reads["referee"] += 1
        return super().referee_cells()

    def oracle_anomalies(self):
        if sys._getframe(1).f_code is not OracleDetector.detect.__code__:
            raise LeakError(f"oracle_anomalies read by {sys._getframe(1).f_code.co_qualname}")
        self.reads["oracle"] += 1
        return super().oracle_anomalies()

    def within_reach(self, cause, cells):
        if sys._getframe(1).f_code is not Run._on_acknowledged.__code__:
            raise LeakError(f"within_reach read by {sys._getframe(1).f_code.co_qualname}")
        return super().within_reach(cause, cells)


ROBOT_IO = {name for name in dir(RobotIO) if not name.startswith("_")}


def _guard(name: str, attr):
    @functools.wraps(attr)
    def guarded(self, *args, **kwargs):
        caller = _caller_module(1)
        if caller.startswith("app.pipeline"):
            raise LeakError(f"Simulator.{name} called by {caller}")
        return attr(self, *args, **kwargs)

    return guarded


@pytest.fixture
def guarded(monkeypatch):
    for name, attr in list(vars(Simulator).items()):
        if name.startswith("_") or name in ROBOT_IO:
            continue
        if isinstance(attr, property):
            monkeypatch.setattr(Simulator, name, property(_guard(name, attr.fget)))
        elif callable(attr):
            monkeypatch.setattr(Simulator, name, _guard(name, attr))
    truths: list[GuardedTruth] = []

    def make(*args, **kwargs):
        truths.append(GuardedTruth(*args, **kwargs))
        return truths[-1]

    monkeypatch.setattr(run_module, "GroundTruth", make)
    return truths


def test_the_guard_catches_a_pipeline_reading_ground_truth(guarded, tmp_path):
    path = tmp_path / "two_rooms.txt"
    path.write_text(TWO_ROOMS)
    run = Run(Scenario.from_dict({"map": str(path), "pipeline": True, "anomalies": ANOMALIES}))
    (truth,) = guarded
    with pytest.raises(LeakError):
        truth.oracle_anomalies()
    with pytest.raises(LeakError):
        truth.referee_cells()
    with pytest.raises(LeakError):
        truth.within_reach(Cause.CABLE, [(5, 7)])
    # A pipeline module calling the simulator beyond RobotIO.
    code = compile("sim.anomalies()", "app/pipeline/leak.py", "eval")
    with pytest.raises(LeakError):
        eval(code, {"__name__": "app.pipeline.leak", "sim": run.sim})


@pytest.mark.parametrize("detection", ["oracle", "detectors"])
def test_a_whole_scenario_runs_with_ground_truth_guarded(guarded, tmp_path, detection):
    path = tmp_path / "two_rooms.txt"
    path.write_text(TWO_ROOMS)
    scenario = Scenario.from_dict(
        {"map": str(path), "pipeline": True, "detection": detection, "anomalies": ANOMALIES}
    )
    result = Run(scenario).run_to_end().to_dict()
    (truth,) = guarded
    if detection == "oracle":
        assert truth.reads["oracle"] > 0
    else:
        assert truth.reads["oracle"] == 0
    causes = {r["cause"] for r in result["recoveries"]}
    assert {"wheels_off_ground", "cable"} <= causes
    assert result["success"] and result["coverage"] == 1.0
