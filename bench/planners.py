"""Benchmark the coverage planners: moves, overlap, turns and planning time per map.

Runs every planner on the bundled maps and, when the shared folder is present, on the four
reference ROS maps at 0.35 m cells (the dock at world (0, 0), snapped to the nearest free cell as
`load_map` does; turtlebot3's tb3_world at its spawn (-2.0, -0.5)), then times the ~10,000-cell
case (the bundled small house at 0.125 m cells). Times are the median of a few warm runs.

    python bench/planners.py [--json] [--repeats N]

With --json the last stdout line is one JSON object {"results": [...]}.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from app.maps import GridMap, bundled_map_names, load_map  # noqa: E402
from app.pipeline.planning.coverage import PLANNERS, overlap, plan_coverage  # noqa: E402

MAPS_SOURCE = REPO / ".." / "shared" / "maps-source"
REFERENCE_MAPS = {
    "aws_small_house": ("aws-robomaker-small-house-world/map.yaml", None),
    "aws_bookstore": ("aws-robomaker-bookstore-world/map.yaml", None),
    "tb3_house_gmapping": ("turtlebot3_neonavigation/turtlebot3_house.yaml", None),
    "tb3_world": ("turtlebot3/map.yaml", (-2.0, -0.5)),
}
LARGE_CASE = ("small_house", 0.125)
"""About 8,400 reachable cells: the ~10,000-cell timing case."""


def bench_maps() -> list[tuple[str, GridMap]]:
    maps = [(name, load_map(name)) for name in bundled_map_names()]
    if MAPS_SOURCE.is_dir():
        for name, (rel, dock_xy) in REFERENCE_MAPS.items():
            maps.append((name, load_map(MAPS_SOURCE / rel, dock_xy=dock_xy)))
    else:
        print(f"(reference maps skipped: {MAPS_SOURCE.resolve()} not found)")
    return maps


def measure(name: str, grid: GridMap, planner: str, repeats: int) -> dict:
    plan = plan_coverage(grid, grid.dock, planner=planner)  # warm-up, and the figures
    times = [plan_coverage(grid, grid.dock, planner=planner).plan_ms for _ in range(repeats)]
    return {
        "map": name,
        "planner": planner,
        "cells": grid.reachable_count,
        "moves": plan.length,
        "overlap": round(overlap(plan, grid), 4),
        "turns": plan.turns,
        "ms": round(statistics.median(times), 2),
    }


def print_table(rows: list[dict]) -> None:
    header = f"{'map':20s} {'planner':13s} {'cells':>6s} {'moves':>6s} {'overlap':>8s} "
    print(header + f"{'turns':>6s} {'ms':>8s}")
    for r in rows:
        print(
            f"{r['map']:20s} {r['planner']:13s} {r['cells']:6d} {r['moves']:6d} "
            f"{r['overlap']:8.3f} {r['turns']:6d} {r['ms']:8.2f}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="last line: one JSON object")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per case (median)")
    args = parser.parse_args(argv)

    results = []
    for name, grid in bench_maps():
        for planner in PLANNERS:
            results.append(measure(name, grid, planner, args.repeats))
    large_name, cell = LARGE_CASE
    large = load_map(large_name, cell_size=cell)
    for planner in PLANNERS:
        results.append(measure(f"{large_name}@{cell}m", large, planner, max(1, args.repeats // 2)))
    print_table(results)
    if args.json:
        print(json.dumps({"results": results}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
