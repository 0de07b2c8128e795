"""Referee: watches a run with ground truth, ends it as failed, and says why.

Two watches, as the dissertation's experiments judged a run: no progress (no new cell reached
for 20 s of sim time while a motion goal is active) and the robot's tilt (wheels off the
ground). The reason for a no-progress failure is labelled from where the robot stands relative
to the anomalies the scenario put in the world. Those positions are ground truth and are used
only for this label, never for a pipeline decision; the caller passes them in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import StrEnum

from app.geometry import tilt_from_quat
from app.maps import Cell, GridMap
from app.pipeline.robot_io import RobotIO


class FailureReason(StrEnum):
    """Why a run failed (the dissertation's Table 6.1 reasons, plus a catch-all and time)."""

    NONE = "none"
    """The run did not fail."""
    WHEELS_OFF_GROUND = "wheels_off_ground"
    """Tilt from the orientation quaternion above 0.4 rad, or no wheel on the floor."""
    STUCK_ON_DOORWAY = "stuck_on_doorway"
    """No progress within a cell of a door threshold."""
    STUCK_ON_CABLE = "stuck_on_cable"
    """No progress within a cell of a cable."""
    STUCK_ON_OBJECT = "stuck_on_object"
    """No progress within a cell of an object the map does not show (a box)."""
    FELL_OFF_CLIFF = "fell_off_cliff"
    """Tipped, or no wheel on the floor, within a cell of a hole in the floor: it went over
    the edge."""
    STUCK_SLIPPING = "stuck_slipping"
    """No progress within a cell of a slippery patch (the wheels spin, the robot stays)."""
    STUCK_ON_RUG = "stuck_on_rug"
    """No progress within a cell of a rug (never measured: the robot climbs a 1 cm rug)."""
    STUCK = "stuck"
    """No progress anywhere else."""
    CELLS_MISSED = "cells_missed"
    """The robot docked, but reachable cells were never cleaned (a run that docks early is not
    a success)."""
    TIMEOUT = "timeout"
    """The run's sim-time budget ran out while still going."""
    INTERNAL_ERROR = "internal_error"
    """The run's own code failed (an exception in its owner thread); the log has the
    traceback."""


@dataclass(frozen=True)
class Verdict:
    """The observer's decision that a run has failed."""

    reason: FailureReason
    sim_time: float
    cell: Cell
    detail: str


@dataclass(frozen=True)
class AnomalyCells:
    """Ground truth for labelling only: the label a run stranded beside an anomaly gets (its
    kind's `failure_label`) and the cells the anomaly lies in now."""

    label: FailureReason
    cells: tuple[Cell, ...]


class Referee:
    """Watches one run; `update()` once per control tick returns a Verdict when it has failed.

    Progress means entering the centre region of a cell other than the last two cells reached
    (so rocking across one cell boundary is not progress). The clock only runs while a goal is
    active: standing still on purpose (waiting for a person, a WAIT instruction) is not stuck.
    """

    def __init__(
        self,
        grid: GridMap,
        *,
        no_progress_s: float = 20.0,
        tilt_limit: float = 0.4,
        tilt_hold_s: float = 0.5,
        max_sim_s: float | None = None,
        anomaly_cells: Callable[[], Iterable[AnomalyCells]] = tuple,
    ) -> None:
        self.grid = grid
        self.no_progress_s = no_progress_s
        self.tilt_limit = tilt_limit
        self.tilt_hold_s = tilt_hold_s
        self.max_sim_s = max_sim_s
        self.anomaly_cells = anomaly_cells
        self._recent: list[Cell] = []
        self._stalled_s = 0.0
        self._tipped_since: float | None = None
        self._last_time: float | None = None
        self._anchor: tuple[float, float] | None = None

    @property
    def stalled_s(self) -> float:
        """Sim seconds with an active goal since the last progress."""
        return self._stalled_s

    def reset_progress(self) -> None:
        """Restart the no-progress clock (e.g. after a person helped the robot)."""
        self._stalled_s = 0.0
        self._tipped_since = None
        self._anchor = None

    def update(
        self,
        robot: RobotIO,
        *,
        goal_active: bool,
        watch_tilt: bool = True,
        moved_counts_m: float | None = None,
    ) -> Verdict | None:
        """One tick. `moved_counts_m` also counts moving that far from where progress was last
        seen as progress: a recovery's slow strokes back and forth along one row of cells (the
        cable sweep) move the robot without reaching new cell centres, and a jammed robot
        (0.000 m of motion) still fails."""
        now = robot.sim_time
        dt = 0.0 if self._last_time is None else max(0.0, now - self._last_time)
        self._last_time = now
        pose = robot.pose()
        cell = self.grid.world_to_cell(pose.x, pose.y)

        if watch_tilt:
            imu = robot.imu()
            wheels = robot.contacts().wheels_on_floor
            tilted = tilt_from_quat(imu.quat) > self.tilt_limit
            if tilted or not any(wheels):
                if self._tipped_since is None:
                    self._tipped_since = now
                if now - self._tipped_since >= self.tilt_hold_s:
                    reason = FailureReason.WHEELS_OFF_GROUND
                    label = self._label(cell)
                    if label is FailureReason.FELL_OFF_CLIFF:
                        # Tipped or hanging beside a hole: it went over the edge.
                        reason = label
                    elif not tilted and label is not FailureReason.STUCK:
                        # Upright but no wheel on the floor: beached on a threshold or cable
                        # counts as stuck there; anywhere else the wheels are off the ground.
                        reason = label
                    return Verdict(
                        reason,
                        now,
                        cell,
                        f"tilt {tilt_from_quat(imu.quat):.2f} rad, wheels on floor {wheels}",
                    )
            else:
                self._tipped_since = None

        moved = False
        if moved_counts_m is not None:
            if self._anchor is None:
                self._anchor = (pose.x, pose.y)
            moved = math.hypot(pose.x - self._anchor[0], pose.y - self._anchor[1]) >= moved_counts_m
        else:
            self._anchor = None
        if self._reached_new_cell(pose.x, pose.y) or moved:
            self._stalled_s = 0.0
            self._anchor = (pose.x, pose.y) if moved_counts_m is not None else None
        elif goal_active:
            self._stalled_s += dt
            if self._stalled_s >= self.no_progress_s:
                return Verdict(
                    self._label(cell),
                    now,
                    cell,
                    f"no new cell for {self._stalled_s:.1f} s with a goal active",
                )

        if self.max_sim_s is not None and now >= self.max_sim_s:
            return Verdict(FailureReason.TIMEOUT, now, cell, f"sim time {now:.0f} s reached")
        return None

    def _reached_new_cell(self, x: float, y: float) -> bool:
        grid = self.grid
        cell = grid.world_to_cell(x, y)
        if not grid.in_bounds(cell) or cell in self._recent:
            return False
        cx, cy = grid.cell_to_world(cell)
        # Hysteresis: the centre region, not the boundary, must be entered.
        if max(abs(x - cx), abs(y - cy)) > 0.3 * grid.cell_size:
            return False
        self._recent = [cell, *self._recent[:1]]
        return True

    def _label(self, cell: Cell) -> FailureReason:
        """The label of the first anomaly within one cell of `cell` (e.g. stuck_on_cable)."""
        near = {(cell[0] + dr, cell[1] + dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)}
        for anomaly in self.anomaly_cells():
            if near.intersection(anomaly.cells):
                return anomaly.label
        return FailureReason.STUCK
