"""The chapter 6 metrics and the tables they fill (no simulator)."""

from __future__ import annotations

from app.eval.metrics import (
    add_overheads,
    cable_sweep_area,
    latency_s,
    mean_spread,
    recovery_cells,
    replan_reduction,
)
from app.eval.tables import render_tables

DOOR = {"cause": "doorway_boundary", "instructions": 3, "latency_ticks": 0}
CABLE = {
    "cause": "cable",
    "instructions": 40,
    "latency_ticks": 2,
    "details": {
        "cable_cells": [[r, 10] for r in range(5, 11)],
        "expected_cable_cells": [[r, 8] for r in range(5, 11)],
    },
}


def test_recovery_cells_count_door_instructions_and_the_cable_sweep_area():
    assert recovery_cells("doorway", [DOOR, DOOR]) == 6
    # Six cells long, moved from column 10 to column 8: three columns of six.
    assert recovery_cells("cable", [CABLE]) == 18
    assert cable_sweep_area({}) == set()
    assert recovery_cells("flip", [DOOR]) is None
    assert recovery_cells("doorway", []) is None


def test_latency_is_the_worst_in_seconds():
    assert latency_s([DOOR, CABLE]) == 0.1
    assert latency_s([]) is None


def row(mode, anomaly, sim, success=True, cells=None, ack=0.0, cleaned=100, repeat=0):
    return {
        "map": "custom_house",
        "mode": mode,
        "detection": "oracle",
        "anomaly": anomaly,
        "repeat": repeat,
        "success": success,
        "failure_reason": "none" if success else "stuck_on_cable",
        "sim_time_s": sim,
        "coverage": 1.0 if success else 0.4,
        "cleaned_cells": cleaned,
        "recovery_cells": cells,
        "ack_wait_s": ack,
        "latency_s": 0.0,
        "note": "",
    }


def matrix_rows():
    return [
        row("off", "none", 500.0),
        row("off", "cable", 90.0, success=False),
        row("on", "none", 510.0),
        row("on", "doorway", 524.0, cells=2),
        row("on", "cable", 600.0, cells=10),
        row("on", "flip", 560.0, ack=30.0),
        row("replan", "none", 505.0),
        row("replan", "doorway", 509.0, cells=2),
        row("replan", "cable", 550.0, cells=10),
    ]


def test_overheads_are_over_the_same_modes_baseline_and_per_recovery_cell():
    rows = matrix_rows()
    add_overheads(rows)
    by = {(r["mode"], r["anomaly"]): r for r in rows}
    assert by[("on", "doorway")]["overhead_s"] == 14.0
    assert by[("on", "doorway")]["overhead_per_cell_s"] == 7.0
    assert by[("on", "doorway")]["nominal_s_per_cell"] == 5.1
    assert by[("on", "doorway")]["overhead_ratio"] == round(7.0 / 5.1, 2)
    assert by[("replan", "cable")]["overhead_per_cell_s"] == 4.5
    assert by[("on", "flip")]["overhead_excl_ack_s"] == 20.0
    assert by[("off", "cable")]["overhead_s"] is None
    assert by[("on", "none")]["overhead_per_cell_s"] is None
    assert replan_reduction(7.0, 2.0) == round(1 - 2 / 7, 3)
    assert replan_reduction(None, 2.0) is None


def test_mean_spread_skips_missing_values():
    assert mean_spread([1.0, None, 3.0]) == (2.0, 2**0.5, 2)
    assert mean_spread([None]) is None


def test_tables_put_the_dissertations_figures_beside_ours():
    rows = matrix_rows()
    add_overheads(rows)
    text = render_tables(rows)
    for title in ("Table 6.1", "Table 6.2", "Table 6.3", "Table 6.4"):
        assert title in text
    assert "8m 20s (33m 23s)" in text  # pipeline off, no anomaly, against the Custom Map's
    assert "stuck_on_cable (Robot stuck on cable)" in text
    assert "7.00 (7.00)" in text and "4.50 (4.53)" in text
    assert "(61%)" in text and "(51%)" in text
