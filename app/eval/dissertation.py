"""The dissertation's own figures (chapter 6, Tables 6.1-6.4 and the text around them).

Its three maps are the columns; our maps are matched to them by name (`column_of`). Times are
sim seconds (the dissertation ran in real time, so its wall and sim times are the same).
"""

from __future__ import annotations

COLUMNS = ("Custom Map", "AWS House", "AWS Bookstore")


def _t(minutes: int, seconds: int) -> float:
    return float(minutes * 60 + seconds)


EXECUTION_TIME_S: dict[str, dict[str, tuple[float, ...]]] = {
    "off": {"none": (_t(33, 23), _t(44, 48), _t(49, 44))},
    "on": {
        "none": (_t(33, 19), _t(44, 55), _t(49, 42)),
        "flip": (_t(34, 4), _t(45, 36), _t(50, 20)),
        "doorway": (_t(33, 33), _t(45, 10), _t(49, 56)),
        "cable": (_t(37, 58), _t(47, 35), _t(54, 51)),
        "mixture": (_t(39, 4), _t(38, 40), _t(55, 57)),
    },
    "replan": {
        "none": (_t(33, 25), _t(45, 1), _t(49, 37)),
        "doorway": (_t(33, 29), _t(45, 6), _t(49, 45)),
        "cable": (_t(35, 41), _t(46, 15), _t(52, 26)),
    },
}
"""Tables 6.1 (off), 6.2 (on) and 6.3 (replan): execution time where the run succeeded."""

FAILURE_REASON: dict[str, str] = {
    "flip": "Wheels off ground",
    "doorway": "Stuck on doorway",
    "cable": "Robot stuck on cable",
    "mixture": "Wheels off ground",
}
"""Table 6.1: why each run with the pipeline off failed (the same on every map)."""

OVERHEAD_PER_CELL_S: dict[tuple[str, str], tuple[float, float, float, float]] = {
    ("on", "doorway"): (7.00, 7.50, 7.00, 7.17),
    ("on", "cable"): (9.30, 8.90, 9.10, 9.10),
    ("replan", "doorway"): (2.00, 2.50, 4.00, 2.83),
    ("replan", "cable"): (4.53, 4.11, 4.97, 4.54),
}
"""Table 6.4: overhead per cell, per map and the average (seconds)."""

REPLAN_REDUCTION = {"doorway": 0.61, "cable": 0.51}
"""Section 6.3: 2.83 s against 7.18 s per doorway cell, 4.54 s against 9.30 s per cable cell."""
CABLE_AREA_CELLS = (30, 18, 34)
"""Section 6.2.3: the cells each map's cable was moved across."""
NOMINAL_S_PER_CELL = 4.75
"""Section 6.2: average navigation time per 0.45 m cell with no anomaly."""
NOMINAL_S_PER_CELL_BY_MAP = (3.94, None, 5.76)
DOORWAY_S_PER_MEETING = 14.33
"""Section 6.2.2: the mean increase per doorway met, without replanning."""
RESPONSE_LATENCY_S = 0.15
"""Section 6.2.1: detection to the intervention message, about 150 ms."""


def column_of(map_label: str) -> int | None:
    """Which of the dissertation's maps ours stands for, by name (None: none of them)."""
    name = map_label.lower()
    if "custom" in name:
        return 0
    if "bookstore" in name:
        return 2
    if "house" in name:
        return 1
    return None
