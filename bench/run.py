"""Benchmark headless runs on the bundled maps: speed, time per cell, failures, door approaches.

For each bundled map: a no-anomaly run (real-time factor, sim seconds per cleaned cell against
the kinematic bound cell_size / max_speed, coverage) with the approach angle at every doorway the
robot crossed (angle between its track and the threshold strip, 90 = perpendicular, measured
from the sim pose), then, with the recovery pipeline off, a flip, thresholds across every
doorway, and a 6-cell cable across open floor, each with the failure reason it ended with.

    python bench/run.py [--json] [--maps NAME ...] [--no-failures]

--json makes the last stdout line {"results": [{"map", "rtf", "s_per_cell",
"bound_s_per_cell", ...}, ...]}.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.eval import placement  # noqa: E402
from app.maps import GridMap, bundled_map_names, find_doorways, load_map  # noqa: E402
from app.runtime import Run  # noqa: E402
from app.scenario import Scenario  # noqa: E402

STRANDS_BELOW_DEG = placement.STRANDS_BELOW_DEG


def strip_crossings(grid: GridMap, trace: list[tuple[float, float]]) -> list[dict]:
    """Each time the robot's centre crossed a doorway's strip line: the door and the angle."""
    return [
        {"door": [list(c) for c in x.door.cells], "angle_deg": x.angle_deg}
        for x in placement.strip_crossings(grid, trace)
    ]


def run(scenario: dict, trace: list | None = None) -> tuple[Run, dict, float]:
    r = Run(Scenario.from_dict(scenario))
    t0 = time.perf_counter()
    while not r.finished:
        r.tick()
        if trace is not None:
            p = r.sim.true_pose()
            trace.append((p.x, p.y))
    wall = time.perf_counter() - t0
    return r, r.result().to_dict(), wall


def bench_map(name: str, failures: bool) -> dict:
    grid = load_map(name)
    trace: list[tuple[float, float]] = []
    r, result, wall = run({"map": name, "pipeline": False}, trace)
    max_speed = r.follower.desired_speed
    bound = grid.cell_size / max_speed
    crossings = strip_crossings(grid, trace)
    angles = [c["angle_deg"] for c in crossings]
    row = {
        "map": name,
        "rtf": round(result["sim_time_s"] / wall, 1),
        "s_per_cell": round(result["sim_time_s"] / max(1, result["cleaned_cells"]), 3),
        "bound_s_per_cell": round(bound, 3),
        "success": result["success"],
        "coverage": result["coverage"],
        "sim_time_s": result["sim_time_s"],
        "wall_time_s": round(wall, 1),
        "reachable_cells": result["reachable_cells"],
        "doorways": len(find_doorways(grid)),
        "door_crossings": len(crossings),
        "min_approach_deg": min(angles) if angles else None,
        "shallow_crossings": sum(a < STRANDS_BELOW_DEG for a in angles),
        "approach_angles_deg": sorted(angles),
    }
    if failures:
        doors = [{"type": "doorway", "cell": list(d.cells[0])} for d in find_doorways(grid)]
        cases = {
            "flip": [{"type": "flip", "at_s": 30}],
            "doorways": doors,
            "cable": [{"type": "cable", "cells": placement.open_floor_cable(grid)}],
        }
        for case, anomalies in cases.items():
            _, res, _ = run({"map": name, "pipeline": False, "anomalies": anomalies})
            row[f"{case}_failure"] = res["failure_reason"]
            row[f"{case}_at_s"] = res["sim_time_s"]
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--maps", nargs="*", default=None)
    parser.add_argument("--no-failures", action="store_true")
    args = parser.parse_args()
    rows = [bench_map(name, not args.no_failures) for name in (args.maps or bundled_map_names())]
    header = (
        f"{'map':14s} {'rtf':>6s} {'s/cell':>7s} {'bound':>6s} {'ratio':>6s} {'cov':>6s} "
        f"{'ok':>3s} {'doors':>5s} {'xings':>5s} {'min deg':>7s} {'<56':>4s}  failures"
    )
    print(header)
    for row in rows:
        fails = " ".join(
            f"{case}={row.get(case + '_failure', '-')}" for case in ("flip", "doorways", "cable")
        )
        min_deg = "-" if row["min_approach_deg"] is None else f"{row['min_approach_deg']:.0f}"
        print(
            f"{row['map']:14s} {row['rtf']:6.1f} {row['s_per_cell']:7.3f} "
            f"{row['bound_s_per_cell']:6.3f} {row['s_per_cell'] / row['bound_s_per_cell']:6.2f} "
            f"{row['coverage']:6.3f} {'y' if row['success'] else 'n':>3s} {row['doorways']:5d} "
            f"{row['door_crossings']:5d} {min_deg:>7s} {row['shallow_crossings']:4d}  {fails}"
        )
    for row in rows:
        print(f"{row['map']}: approach angles (deg) {row['approach_angles_deg']}")
    if args.json:
        print(json.dumps({"results": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
