"""The evaluation's metrics, defined as in the dissertation's chapter 6. Pure functions on rows.

- Execution success, execution time (sim seconds), reason for failure, floor coverage.
- Overhead: a run's sim time over the no-anomaly run of its map, mode, detection and seed.
- Overhead per cell: for a doorway, the overhead over the cells its recovery instructions
  added (each instruction is a cell to drive to; the dissertation's recovery added two); for a
  cable, over the cells of the area the cable was moved across (its cells, the cells it was
  pushed to and those between: the dissertation's 30, 18 and 34).
- That per-cell overhead as a ratio to the map's nominal time per cell (the no-anomaly run's
  sim time over the cells it cleaned; the dissertation's 4.75 s per 0.45 m cell).
- Detection-to-response latency, and the flip's overhead without the time the person took.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Sequence
from typing import Any

TICK_S = 0.05
"""One control tick (20 Hz sim time)."""

COLUMNS = (
    "map", "mode", "detection", "anomaly", "repeat", "seed", "success", "failure_reason",
    "sim_time_s", "wall_time_s", "real_time_factor", "coverage", "overhead_s",
    "overhead_per_cell_s", "recovery_cells", "nominal_s_per_cell", "overhead_ratio",
    "latency_s", "ack_wait_s", "overhead_excl_ack_s", "recoveries", "note", "scenario", "plot",
    "blocked_cells", "cleanable_coverage",
)  # fmt: skip
"""results.json / results.csv columns, in order."""


def recovery_cells(anomaly: str, recoveries: Sequence[dict[str, Any]]) -> int | None:
    """The cells a doorway's or a cable's recoveries added (the module docstring says which);
    None for the other anomalies or when there was no such recovery."""
    if anomaly == "doorway":
        doors = [r for r in recoveries if r.get("cause") == "doorway_boundary"]
        return sum(int(r.get("instructions") or 0) for r in doors) or None
    if anomaly == "cable":
        cables = [r for r in recoveries if r.get("cause") == "cable"]
        area: set[tuple[int, int]] = set()
        for r in cables:
            area |= cable_sweep_area(r.get("details") or {})
        return len(area) or None
    return None


def cable_sweep_area(details: dict[str, Any]) -> set[tuple[int, int]]:
    """The cells between where a cable lay and where it was pushed to, both included."""
    start = [tuple(c) for c in details.get("cable_cells") or []]
    end = [tuple(c) for c in details.get("expected_cable_cells") or []]
    cells = start + end
    if not cells:
        return set()
    rows = [r for r, _ in cells]
    cols = [c for _, c in cells]
    return {
        (r, c) for r in range(min(rows), max(rows) + 1) for c in range(min(cols), max(cols) + 1)
    }


def latency_s(recoveries: Sequence[dict[str, Any]]) -> float | None:
    """The worst detection-to-response latency of a run, seconds of sim time."""
    ticks = [r["latency_ticks"] for r in recoveries if r.get("latency_ticks") is not None]
    return round(max(ticks) * TICK_S, 3) if ticks else None


def ack_wait_s(interventions: Sequence[dict[str, Any]]) -> float:
    """Sim seconds the run waited for a person (raised to acknowledged)."""
    return round(
        sum(
            i["acked_at"] - i["raised_at"]
            for i in interventions
            if i.get("acked_at") is not None and i.get("raised_at") is not None
        ),
        3,
    )


def add_overheads(rows: list[dict[str, Any]]) -> None:
    """Fill each row's overheads from the no-anomaly row of its map, mode, detection and seed.
    A failed run, or one without a successful baseline, gets None."""
    baselines = {
        _group(r): r for r in rows if r["anomaly"] == "none" and r["success"] and r["sim_time_s"]
    }
    for row in rows:
        base = baselines.get(_group(row))
        nominal = None
        if base is not None:
            nominal = round(base["sim_time_s"] / max(1, base["cleaned_cells"]), 3)
        row["nominal_s_per_cell"] = nominal
        over = None
        if base is not None and row["success"] and row["anomaly"] != "none":
            over = round(row["sim_time_s"] - base["sim_time_s"], 2)
        row["overhead_s"] = over
        per_cell = None
        if over is not None and row["recovery_cells"]:
            per_cell = round(over / row["recovery_cells"], 2)
        row["overhead_per_cell_s"] = per_cell
        row["overhead_ratio"] = (
            round(per_cell / nominal, 2) if per_cell is not None and nominal else None
        )
        row["overhead_excl_ack_s"] = (
            round(over - row["ack_wait_s"], 2)
            if over is not None and row["anomaly"] == "flip"
            else None
        )


def _group(row: dict[str, Any]) -> tuple[Any, ...]:
    return (row["map"], row["mode"], row["detection"], row["repeat"])


def mean_spread(values: Iterable[float | None]) -> tuple[float, float, int] | None:
    """Mean, standard deviation (0 for one value) and count of the values that are not None."""
    present = [v for v in values if v is not None and not math.isnan(v)]
    if not present:
        return None
    spread = statistics.stdev(present) if len(present) > 1 else 0.0
    return statistics.fmean(present), spread, len(present)


def replan_reduction(without: float | None, with_replan: float | None) -> float | None:
    """How much replanning cut the overhead per cell, as a fraction (0.61 for 61 %)."""
    if without is None or with_replan is None or without <= 0:
        return None
    return round(1 - with_replan / without, 3)
