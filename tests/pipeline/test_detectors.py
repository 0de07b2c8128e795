"""Detectors: the tilt rule, the oracle's trigger and debounce, injections through the bank."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.maps import GridMap, cells_along
from app.pipeline.detection.bank import DetectorBank, build_detectors
from app.pipeline.detection.base import Cause, DetectionSource, Observation
from app.pipeline.detection.oracle import InjectedAnomaly, OracleDetector
from app.pipeline.detection.wheels import WheelsOffGroundDetector
from app.pipeline.robot_io import Contacts, ImuReading, Pose2D


def _roll(angle: float) -> tuple[float, float, float, float]:
    return (math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0)


def obs(
    tick: int = 0,
    *,
    tilt: float = 0.0,
    wheels: tuple[bool, bool] = (True, True),
    cell: tuple[int, int] = (0, 0),
    planned: tuple[tuple[int, int], ...] = (),
) -> Observation:
    return Observation(
        tick=tick,
        sim_time=tick * 0.05,
        pose=Pose2D(0.0, 0.0, 0.0),
        imu=ImuReading(quat=_roll(tilt), gyro=(0, 0, 0), accel=(0, 0, 9.81)),
        contacts=Contacts(bumper=False, wheels_on_floor=wheels),
        cell=cell,
        planned_cells=planned,
        wheel_drop=(not wheels[0], not wheels[1]),
        odometry=(0.0, 0.0),
    )


STRANDED_TILT_RAD = 0.04
"""How far a robot stranded on a threshold tilts on the landed model (DESIGN.md section 4)."""


def test_wheels_off_ground_fires_once_per_flip():
    d = WheelsOffGroundDetector()
    assert d.detect(obs(0, tilt=STRANDED_TILT_RAD)) is None  # stranded is not flipped
    assert d.detect(obs(0, tilt=0.35)) is None  # nor is a tilt just inside the limit
    first = d.detect(obs(1, tilt=0.45))
    assert first is not None and first.cause is Cause.WHEELS_OFF_GROUND
    assert first.evidence["rule"] == "tilt" and first.tick == 1
    assert all(d.detect(obs(t, tilt=3.0, wheels=(False, False))) is None for t in range(2, 40))
    assert d.detect(obs(40, tilt=0.0)) is None  # upright again: re-armed
    assert d.detect(obs(41, tilt=2.0)) is not None


def test_all_wheels_off_needs_to_last():
    d = WheelsOffGroundDetector(contact_loss_s=0.2)
    # Tipping (past the upright bound, inside the tilt limit); one tick airborne over a bump is
    # not a flip.
    tipped = 0.3
    assert d.detect(obs(0, tilt=tipped, wheels=(False, False))) is None
    assert d.detect(obs(1, tilt=tipped, wheels=(True, False))) is None
    fired = [d.detect(obs(t, tilt=tipped, wheels=(False, False))) for t in range(2, 10)]
    hits = [f for f in fired if f is not None]
    assert len(hits) == 1
    assert hits[0].evidence["rule"] == "wheel_contact"
    assert hits[0].sim_time == pytest.approx(0.3)  # lost at t=0.1, held for 0.2 s


DOOR = InjectedAnomaly("door", Cause.DOORWAY_BOUNDARY, {(5, 4), (5, 5)})


def test_oracle_fires_when_the_route_is_about_to_go_onto_the_anomaly():
    o = OracleDetector(Cause.DOORWAY_BOUNDARY, [DOOR], lookahead=2)
    # Far away, and alongside the door: nothing.
    assert o.detect(obs(cell=(1, 4), planned=((2, 4), (3, 4)))) is None
    assert o.detect(obs(cell=(4, 2), planned=((4, 3), (4, 4), (4, 5)))) is None
    hit = o.detect(obs(7, cell=(3, 4), planned=((4, 4), (5, 4), (6, 4))))
    assert hit is not None
    assert hit.source is DetectionSource.ORACLE
    assert hit.anomaly_id == "door" and set(hit.cells) == {(5, 4), (5, 5)}
    assert hit.robot_cell == (3, 4) and hit.tick == 7
    assert hit.evidence == {"entering": [5, 4], "cells_ahead": 2}


def test_oracle_debounces_per_episode_and_rearms_after_leaving():
    o = OracleDetector(Cause.DOORWAY_BOUNDARY, [DOOR])
    assert o.detect(obs(cell=(3, 4), planned=((4, 4), (5, 4)))) is not None
    assert o.detect(obs(cell=(4, 4), planned=((5, 4), (6, 4)))) is None
    assert o.detect(obs(cell=(5, 4), planned=((6, 4),))) is None  # on the threshold
    assert o.detect(obs(cell=(6, 4), planned=((7, 4),))) is None  # left: re-armed
    back = o.detect(obs(cell=(7, 4), planned=((6, 4), (5, 4))))
    assert back is not None  # a new crossing is a new episode


def test_oracle_set_anomalies_keeps_state_and_resolve_stops_watching():
    cable = InjectedAnomaly("c", Cause.CABLE, {(2, 2), (2, 3)})
    o = OracleDetector(Cause.CABLE, [cable, DOOR])
    assert [a.anomaly_id for a in o.anomalies] == ["c"]  # other causes are not its business
    assert o.detect(obs(cell=(0, 2), planned=((1, 2), (2, 2)))) is not None
    o.set_anomalies([InjectedAnomaly("c", Cause.CABLE, {(2, 2), (2, 3)})])
    assert o.detect(obs(cell=(1, 2), planned=((2, 2), (3, 2)))) is None  # same episode
    # Moved (pushed): it fires again on its new cells, even with the robot standing on it.
    moved = InjectedAnomaly("c", Cause.CABLE, {(3, 2), (3, 3)})
    o.set_anomalies([moved])
    again = o.detect(obs(cell=(3, 3), planned=((3, 2),)))
    assert again is not None and set(again.cells) == moved.cells
    assert o.detect(obs(cell=(3, 3), planned=((3, 2),))) is None  # once per move
    o.detect(obs(cell=(0, 0), planned=((0, 1),)))
    o.resolve("c")
    assert o.detect(obs(cell=(1, 2), planned=((2, 2), (3, 2)))) is None
    assert o.anomalies == []


def test_bank_injections_enter_where_detector_output_does():
    bank = build_detectors(anomalies=[DOOR])
    assert set(bank.detectors) == {
        Cause.WHEELS_OFF_GROUND,
        Cause.HIGH_CENTRED,
        Cause.DOORWAY_BOUNDARY,
        Cause.CABLE,
        Cause.SHEAR_CLIFF,
        Cause.WHEEL_SLIPPAGE,
        Cause.SEMI_STATIC_OBJECT,
        Cause.SMALL_SURFACE_CHANGE,
        Cause.NO_PROGRESS,
    }
    bank.inject("cable", [(2, 2)], anomaly_id="x")
    out = bank.run(obs(12, cell=(1, 1), tilt=1.0))
    assert [d.cause for d in out] == [Cause.CABLE, Cause.WHEELS_OFF_GROUND]
    injected = out[0]
    assert injected.source is DetectionSource.INJECTED
    assert (injected.tick, injected.robot_cell, injected.cells) == (12, (1, 1), ((2, 2),))
    assert bank.run(obs(13, cell=(1, 1))) == []  # injections are delivered once
    with pytest.raises(ValueError, match="unknown detection cause 'lava'"):
        bank.inject("lava")
    assert bank.oracle(Cause.DOORWAY_BOUNDARY) is not None
    assert bank.oracle(Cause.WHEELS_OFF_GROUND) is None


def test_bank_runs_detectors_in_registry_order():
    class Always:
        cause = Cause.SHEAR_CLIFF

        def detect(self, o):
            return None

        def reset(self):
            pass

    bank = DetectorBank(
        {Cause.SHEAR_CLIFF: Always(), Cause.WHEELS_OFF_GROUND: WheelsOffGroundDetector()}
    )
    assert [d.cause for d in bank.run(obs(tilt=1.0))] == [Cause.WHEELS_OFF_GROUND]


def test_cells_along_a_cable_polyline():
    grid = GridMap.from_text("D....\n.....\n.....")
    x0, y0 = grid.cell_to_world((1, 0))
    x1, y1 = grid.cell_to_world((1, 3))
    cells = cells_along(grid, np.array([[x0, y0, 0.01], [x1, y1, 0.01]]))
    assert cells == {(1, 0), (1, 1), (1, 2), (1, 3)}
