"""Checking a cable sweep's outcome by sensing, as the sweep ends.

When the last pass of a sweep has backed off, the cable lies just ahead of the robot's front,
inside the forward floor array's view (0.05-0.35 m ahead). One sweep of the array says where
it is now: raised points (the ridge sensor's rule) in cells the sweep was to free (the lane:
the cells the cable was detected in and is not expected to lie in any more) mean it has not
been pushed far enough. A robot without the array (the oracle mode reads no floor scan) cannot
check, and says so. `review_sweep` turns one such check into what the recovery controller does
next: done, one more sweep (up to `MAX_SWEEPS`), or a person asked.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from app.maps import Cell, GridMap
from app.pipeline.detection.base import Detection, Observation
from app.pipeline.detection.floor import FloorProfile, WallProximity
from app.pipeline.detection.ridges import RidgeSensor
from app.pipeline.recovery.memory import DetectionMemory
from app.pipeline.recovery.records import ResponseRecord

MAX_SWEEPS = 2
"""Sweeps of one cable before a person is asked: the first, and one more when the check by
sensing still sees the cable on the lane."""


@dataclass(frozen=True)
class SweepCheck:
    """What one look at the floor ahead said about a finished sweep."""

    sensed: bool
    """The floor array was read (False: no array, nothing could be checked)."""
    cable_cells: frozenset[Cell] = frozenset()
    """Cells raised points ahead fall in: where the cable was seen now."""
    in_lane: frozenset[Cell] = frozenset()
    """Those of them the sweep was to free."""

    @property
    def cleared(self) -> bool | None:
        """True: the cable was not seen on the lane; False: it was; None: not checked."""
        return None if not self.sensed else not self.in_lane

    def to_dict(self) -> dict[str, object]:
        return {
            "sensed": self.sensed,
            "cleared": self.cleared,
            "cable_cells": [list(c) for c in sorted(self.cable_cells)],
            "in_lane": [list(c) for c in sorted(self.in_lane)],
        }


class SweepChecker:
    """Reads the floor array's sweep of one observation for a cable's raised points."""

    def __init__(self, grid: GridMap) -> None:
        self.grid = grid
        self.walls = WallProximity(grid)

    def check(self, obs: Observation, lane: frozenset[Cell]) -> SweepCheck:
        scan = obs.floor_scan
        if scan is None:
            return SweepCheck(sensed=False)
        profile = FloorProfile.read(scan, obs.pose, obs.imu.quat, self.walls)
        cells: set[Cell] = set()
        for group in RidgeSensor.raised_groups(profile):
            for x, y in group[:, :2]:
                cell = self.grid.world_to_cell(float(x), float(y))
                if self.grid.in_bounds(cell):
                    cells.add(cell)
        found = frozenset(cells)
        return SweepCheck(sensed=True, cable_cells=found, in_lane=found & lane)


class SweepCheckReader(Protocol):
    """What `review_sweep` needs of a checker (`SweepChecker`; tests give a stub)."""

    def check(self, obs: Observation, lane: frozenset[Cell]) -> SweepCheck: ...


@dataclass(frozen=True)
class SweepReview:
    """What follows a finished sweep: done, one more sweep, or a person asked."""

    cleared: bool
    """The lane was seen clear, or could not be checked: the recovery succeeded."""
    again: Detection | None = None
    """Not cleared with sweeps left: the detection the next sweep answers."""
    attempt: int = 1
    """The sweep just checked (1 for the first)."""
    message: str | None = None
    """Not cleared after the last sweep: what the person is asked to do."""


def review_sweep(
    record: ResponseRecord,
    obs: Observation,
    checker: SweepCheckReader,
    memory: DetectionMemory,
    sim_time: float,
    doorway_cells: frozenset[Cell] = frozenset(),
) -> SweepReview:
    """Check a finished sweep by sensing, note it in `record.details` and remember in `memory`
    where the cable lies now. A cable the sweep is expected to have left in one of
    `doorway_cells` (the robot's map's doorways) goes to a person at once."""
    expected = frozenset(
        (int(r), int(c))
        for r, c in record.details.get("expected_cable_cells", record.detection.cells)
    )
    lane = frozenset(record.detection.cells) - expected
    check = checker.check(obs, lane)
    attempt = int(record.details.get("attempt", 1))
    record.details["attempt"] = attempt
    record.details["outcome_check"] = check.to_dict()
    entry = memory.match(record.detection) or memory.remember(record.detection)
    # Dealt with: from now on routes keep off where the recovery expects it to lie and
    # where it was seen now, and the executor drives at caution speed near it. Sensed there
    # again later, it is avoided, not pushed again (firing again on it only repeated the
    # push on a cable already against the wall: 25 identical recoveries measured).
    memory.moved_to(entry, expected | check.cable_cells, sim_time)
    in_doorway = sorted(expected & doorway_cells)
    if in_doorway:
        # The sweep pushed what it could reach: the part in the doorway lies between the jambs,
        # where no stroke reaches it, and crossing there meets it (on a threshold, the pair
        # strands the robot). A person moves it before the door is crossed.
        return SweepReview(
            cleared=False,
            attempt=attempt,
            message=f"The cable still lies in the doorway at cells "
            f"{[list(c) for c in in_doorway]}: please move it, then acknowledge",
        )
    if check.cleared is not False:
        return SweepReview(cleared=True, attempt=attempt)
    cells = sorted(check.in_lane)
    if attempt >= MAX_SWEEPS:
        return SweepReview(
            cleared=False,
            attempt=attempt,
            message=f"The cable is still on cells {[list(c) for c in cells]} after {attempt} "
            "sweeps: please move it, then acknowledge",
        )
    again = Detection(
        cause=record.detection.cause,
        cells=tuple(sorted(expected | check.cable_cells)),
        evidence={"rule": "sweep_check", "attempt": attempt + 1, "in_lane": cells},
        sim_time=obs.sim_time,
        tick=obs.tick,
        robot_cell=obs.cell,
        anomaly_id=record.detection.anomaly_id,
    )
    return SweepReview(cleared=False, again=again, attempt=attempt)
