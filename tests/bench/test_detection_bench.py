"""bench/detection.py's pure parts: the seeded trial generator and the scoring functions.

No simulator runs here: trials are drawn from the map and its coverage route only, and the
scoring is checked on hand-made detections.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest

from app.maps import find_doorways, load_map

_BENCH = Path(__file__).resolve().parents[2] / "bench" / "detection.py"


def _load_bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_detection", _BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    # Dataclasses look their module up by name while the class is built.
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


bench = _load_bench()


def test_trials_are_seeded_and_deterministic() -> None:
    cases = [*bench.ANOMALY_CASES, "none"]
    a = bench.generate_trials(["custom_house"], cases, 3, 1, seed=7)
    b = bench.generate_trials(["custom_house"], cases, 3, 1, seed=7)
    c = bench.generate_trials(["custom_house"], cases, 3, 1, seed=8)
    assert a == b
    assert a != c
    counts = dict.fromkeys(bench.ANOMALY_CASES, 3) | {"none": 1}
    assert [t.case for t in a] == [case for case in cases for _ in range(counts[case])]


def test_trials_place_what_their_case_says() -> None:
    grid = load_map("small_house")
    route = bench.coverage_route(grid)
    doors = find_doorways(grid)
    door_cells = {c for d in doors for c in d.cells}
    for t in bench.generate_trials(["small_house"], bench.ANOMALY_CASES, 4, 0, seed=3):
        assert route[t.start_index] != route[t.meet_index]
        assert t.start_index < t.meet_index
        if t.case == "threshold":
            assert 0.015 <= t.anomaly["height_m"] <= 0.025
            assert tuple(t.anomaly["cell"]) in door_cells
            continue
        cells = [tuple(c) for c in t.anomaly["cells"]]
        assert 2 <= len(cells) <= 10
        assert all(grid.is_reachable(c) and c not in door_cells for c in cells)
        assert all(
            abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip(cells, cells[1:], strict=False)
        )
        assert route[t.meet_index] in cells
        # The route from the start meets the cable first where the trial says.
        assert not any(route[j] in cells for j in range(t.start_index, t.meet_index))
        rows, cols = {r for r, _ in cells}, {c for _, c in cells}
        if t.case == "cable_bent":
            assert len(rows) > 1 and len(cols) > 1
        else:
            assert len(rows) == 1 or len(cols) == 1


def test_cell_error_counts_missed_extra_and_hausdorff() -> None:
    assert bench.cell_error([(1, 1), (1, 2)], [(1, 1), (1, 2)]) == {
        "missed": 0,
        "extra": 0,
        "hausdorff": 0.0,
    }
    err = bench.cell_error([(1, 1), (1, 2), (1, 5)], [(1, 1), (1, 2), (2, 2)])
    assert err["missed"] == 1 and err["extra"] == 1
    assert err["hausdorff"] == pytest.approx(3.0)  # (1, 5) is 3 cells from (1, 2)
    err = bench.cell_error([(0, 0)], [(3, 4)])
    assert err["hausdorff"] == pytest.approx(5.0)
    assert bench.cell_error([], [(0, 0)])["hausdorff"] == math.inf


def test_correct_and_false_alarm_rules() -> None:
    truth = [(5, 5), (5, 6)]
    right = {"cause": "cable", "cells": [[6, 7]]}  # diagonal neighbour of (5, 6)
    far = {"cause": "cable", "cells": [[8, 8]]}
    wrong_cause = {"cause": "doorway_boundary", "cells": [[5, 5]]}
    assert bench.is_correct(right, "cable", truth)
    assert not bench.is_correct(far, "cable", truth)
    assert not bench.is_correct(wrong_cause, "cable", truth)
    assert not bench.is_false_alarm(right, "cable", truth, contacted=False)
    assert bench.is_false_alarm(far, "cable", truth, contacted=False)
    assert bench.is_false_alarm(wrong_cause, "cable", truth, contacted=False)
    # With no anomaly every detection is an alarm.
    assert bench.is_false_alarm(right, None, [], contacted=False)
    # Stranded on a threshold it touched: real, not an alarm; before touching it, an alarm.
    stranded = {"cause": "high_centred", "cells": [[9, 9]]}
    assert not bench.is_false_alarm(stranded, "doorway_boundary", truth, contacted=True)
    assert bench.is_false_alarm(stranded, "doorway_boundary", truth, contacted=False)


def _row(case: str, detected: bool, before: bool, alarms: int = 0) -> dict:
    error = {"missed": 1, "extra": 2, "hausdorff": 1.5} if detected else None
    return {
        "case": case,
        "detected": detected,
        "before_contact": before,
        "clearance_m": 0.2 if detected else None,
        "cell_error": error,
        "false_alarms": alarms,
    }


def test_summary_recall_false_alarms_and_before_contact() -> None:
    rows = [
        _row("threshold", True, True),
        _row("threshold", True, False),
        _row("threshold", False, False, alarms=1),
        _row("cable_straight", True, True),
        _row("none", False, False, alarms=1),
        _row("none", False, False),
    ]
    summary = {s["case"]: s for s in bench.summarise(rows)}
    t = summary["threshold"]
    assert t["trials"] == 3 and t["detected"] == 2
    assert t["recall"] == pytest.approx(2 / 3, abs=1e-3)
    assert t["before_contact"] == pytest.approx(1 / 3, abs=1e-3)
    assert t["false_alarms"] == 1
    assert t["missed_mean"] == 1 and t["extra_mean"] == 2 and t["hausdorff_median"] == 1.5
    overall = summary["overall"]
    assert overall["trials"] == 4 and overall["recall"] == 0.75
    assert overall["before_contact"] == 0.5
    assert overall["free_runs"] == 2
    assert overall["false_alarms"] == 1 and overall["false_alarms_per_run"] == 0.5
    assert overall["false_alarms_anomaly_trials"] == 1
    assert summary["none"]["recall"] is None
