"""Benchmark the recovery pipeline in MuJoCo on the bundled maps: does every failure recover?

For each bundled map, pipeline on, each with replanning and without: a flip (at 30 s), door
thresholds across every doorway, a 6-cell cable across open floor on the route (bench/run.py's
placement), and all three together. Prints success, coverage, docked, sim time, recoveries,
interventions and the worst detection-to-response latency.

    python bench/recovery.py [--json] [--maps NAME ...] [--cases NAME ...] [--jobs N]

--json makes the last stdout line {"results": [{"map", "case", "replan", "success", ...}, ...]}.
Targets (issue [4]): every run success with coverage 1.0, docked; with replanning the doorway and
cable runs take less sim time than without.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from run import open_floor_cable  # noqa: E402

from app.maps import bundled_map_names, find_doorways, load_map  # noqa: E402
from app.runtime import Run  # noqa: E402
from app.scenario import Scenario  # noqa: E402

CASES = ("flip", "doorways", "cable", "all")


def anomalies_for(name: str, case: str) -> list[dict]:
    grid = load_map(name)
    flip = [{"type": "flip", "at_s": 30}]
    doors = [{"type": "doorway", "cell": list(d.cells[0])} for d in find_doorways(grid)]
    cable = [{"type": "cable", "cells": open_floor_cable(grid)}]
    return {"flip": flip, "doorways": doors, "cable": cable, "all": flip + doors + cable}[case]


def bench_one(job: tuple[str, str, bool]) -> dict:
    name, case, replan = job
    scenario = Scenario.from_dict(
        {"map": name, "pipeline": True, "replan": replan, "anomalies": anomalies_for(name, case)}
    )
    t0 = time.perf_counter()
    run = Run(scenario)
    result = run.run_to_end().to_dict()
    wall = time.perf_counter() - t0
    recoveries = result["recoveries"]
    return {
        "map": name,
        "case": case,
        "replan": replan,
        "success": result["success"],
        "state": result["state"],
        "failure_reason": result["failure_reason"],
        "coverage": result["coverage"],
        "sim_time_s": result["sim_time_s"],
        "wall_time_s": round(wall, 1),
        "recoveries": len(recoveries),
        "recoveries_succeeded": sum(r["outcome"] == "succeeded" for r in recoveries),
        "interventions": len(result["interventions"]),
        "detections": len(result["detections"]),
        "max_latency_ticks": max((r["latency_ticks"] for r in recoveries), default=None),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--maps", nargs="*", default=None)
    parser.add_argument("--cases", nargs="*", default=list(CASES), choices=CASES)
    parser.add_argument("--jobs", type=int, default=2, help="parallel runs (processes)")
    args = parser.parse_args()
    jobs = [
        (name, case, replan)
        for name in (args.maps or bundled_map_names())
        for case in args.cases
        for replan in (True, False)
    ]
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        rows = list(pool.map(bench_one, jobs))
    print(
        f"{'map':14s} {'case':9s} {'replan':6s} {'ok':>3s} {'cov':>6s} {'state':>7s} "
        f"{'sim s':>7s} {'wall s':>6s} {'rec':>4s} {'int':>4s} {'lat':>4s}  failure"
    )
    for row in rows:
        lat = "-" if row["max_latency_ticks"] is None else str(row["max_latency_ticks"])
        print(
            f"{row['map']:14s} {row['case']:9s} {'yes' if row['replan'] else 'no':6s} "
            f"{'y' if row['success'] else 'n':>3s} {row['coverage']:6.3f} {row['state']:>7s} "
            f"{row['sim_time_s']:7.1f} {row['wall_time_s']:6.1f} "
            f"{row['recoveries_succeeded']}/{row['recoveries']:<2d} {row['interventions']:4d} "
            f"{lat:>4s}  {row['failure_reason']}"
        )
    by_key = {(r["map"], r["case"], r["replan"]): r for r in rows}
    for (name, case, replan), row in by_key.items():
        other = by_key.get((name, case, False))
        if replan and other is not None and case in ("doorways", "cable"):
            faster = row["sim_time_s"] < other["sim_time_s"]
            print(
                f"{name} {case}: replan {row['sim_time_s']:.1f} s vs no replan "
                f"{other['sim_time_s']:.1f} s -> {'faster' if faster else 'NOT faster'}"
            )
    if args.json:
        print(json.dumps({"results": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
