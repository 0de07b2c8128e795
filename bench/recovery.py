"""Benchmark the recovery pipeline in MuJoCo on the bundled maps: does every failure recover?

For each bundled map, pipeline on: a baseline with no anomaly (`none`), then each with
replanning and without: a flip (at 30 s), door thresholds across every doorway, a 6-cell cable
across open floor on the route (bench/run.py's placement), and all three together. Prints
success, coverage, docked, sim time, recoveries, interventions, the worst detection-to-response
latency, and the overhead over the baseline in total and per recovery (the dissertation's
Tables 6.2-6.4 measure the same: 14.33 s per doorway met without replanning). Then the latency
distribution per detection mode: p50 / p95 / max, in control ticks and seconds, from each
detection's tick to the start of its response (queue wait included), separately for detections
that arrived while the controller was idle and while it was busy (a recovery running or a
person asked). Responses that are not a detection's first (a pre-empted recovery planned again,
a repeat sweep) are left out of it.

    python bench/recovery.py [--json] [--maps NAME ...] [--cases NAME ...] [--jobs N]
                             [--detection oracle|detectors|both] [--pipeline-off]

`--pipeline-off` adds one run per map and case with the pipeline off (replan column `off`),
to show what the anomaly does when nothing answers it. `--detection` picks how anomalies are
detected: `oracle` (the default: told the ground truth
when the route is about to meet them, the dissertation's fake detection), `detectors` (sensed:
the floor-ranging array, brush load and wheel drop), or `both`. Each mode has its own `none`
baseline. --json makes the last stdout line {"results": [{"map", "case", "detection",
"replan", "success", ..., "overhead_s", "overhead_per_recovery_s", "latencies"}, ...],
"latency": {mode: {"idle" | "busy": {"n", "p50_ticks", "p95_ticks", "max_ticks", "p50_s",
"p95_s", "max_s"}}}}; each row's "latencies" lists its responses ({"trigger", "arrived_while",
"ticks", "s", "queue_wait_ticks"}).
Targets: every run success with coverage 1.0, docked; with replanning the doorway and
cable runs take less sim time than without; latency p95 <= 1 control tick when idle, the queue
wait reported as measured when busy.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.anomalies import AnomalyEntry, KindContext  # noqa: E402
from app.anomalies.box import boxes_ahead  # noqa: E402
from app.anomalies.slippery_patch import patches_ahead  # noqa: E402
from app.eval.placement import open_floor_cable  # noqa: E402
from app.maps import Cell, GridMap, bundled_map_names, find_doorways, load_map  # noqa: E402
from app.pipeline.behaviour.executor import CONTROL_HZ  # noqa: E402
from app.pipeline.planning.coverage import plan_coverage  # noqa: E402
from app.runtime import Run  # noqa: E402
from app.scenario import Scenario  # noqa: E402

TICK_S = 1.0 / CONTROL_HZ
"""One control tick."""

CASES = (
    "none",
    "flip",
    "doorways",
    "cable",
    "all",
    "box",
    "cable_on_threshold",
    "flip_during_cable",
    "cliff",
    "slippery_patch",
    "object",
    "rug",
)
"""`none` is the baseline (no anomaly, pipeline on, run once per map): the other cases' overhead
is their sim time minus its. `box`: a box the map does not show, on the route 8 or more cells
from the dock (success counts the cells it blocks as reported, `blocked` column);
`cable_on_threshold`: a threshold across the first doorway the route crosses and a 3-cell cable
lying along its lane from the door cell on; `flip_during_cable`: the `cable` case, the robot
knocked over 2 s into the cable's recovery; `cliff`: a hole in the floor of the cell the
`box` case uses (its cell is reported as blocked); `slippery_patch`: a frictionless cell where
the initial route first meets a wall square on and turns (the kind's own placement); `object`: a
6 cm object (below the lidar) on the `box` case's cell, which a person is asked to remove; `rug`:
a 1 cm mat with more grip on the same cell, crossed square on and slowly."""

FLIP_INTO_CABLE_S = 2.0


def anomalies_for(name: str, case: str) -> list[dict]:
    grid = load_map(name)
    flip = [{"type": "flip", "at_s": 30}]
    doors = [{"type": "doorway", "cell": list(d.cells[0])} for d in find_doorways(grid)]
    cable = [{"type": "cable", "cells": open_floor_cable(grid)}]
    if case in ("box", "cliff", "object", "rug"):
        return [{"type": case, "cell": list(box_on_route(grid))}]
    if case == "slippery_patch":
        return [{"type": "slippery_patch", "cell": list(patch_on_route(grid))}]
    if case == "cable_on_threshold":
        door, cells = cable_through_first_door(grid)
        return [{"type": "doorway", "cell": list(door)}, {"type": "cable", "cells": cells}]
    cases = {
        "none": [],
        "flip": flip,
        "doorways": doors,
        "cable": cable,
        "all": flip + doors + cable,
        "flip_during_cable": cable,
    }
    return cases[case]


def box_on_route(grid: GridMap, *, first: int = 8) -> Cell:
    """The first cell at least `first` cells along the initial coverage route where a box may
    stand (BOX's own rule: not the dock, not a doorway)."""
    route = plan_coverage(grid, grid.dock).cells
    ctx = KindContext(grid, tuple(find_doorways(grid)))
    cell, _ = next(boxes_ahead(ctx, route, first=first, last=len(route) - 2))
    return cell


def patch_on_route(grid: GridMap) -> Cell:
    """The first cell of the initial coverage route where SLIPPERY_PATCH's rule puts a patch
    (the route meets a wall square on and turns), however far along (the kind itself looks
    only 30 cells ahead)."""
    route = plan_coverage(grid, grid.dock).cells
    ctx = KindContext(grid, tuple(find_doorways(grid)))
    cell, _ = next(patches_ahead(ctx, route, last=len(route) - 2))
    return cell


def cable_through_first_door(grid: GridMap) -> tuple[Cell, list[list[int]]]:
    """The first doorway cell the initial route enters, and a cable from it 3 cells along the
    passage, into the room the route enters (or out the other side where that is walled)."""
    doors = find_doorways(grid)
    by_cell = {c: d for d in doors for c in d.cells}
    for prev, cell in itertools.pairwise(plan_coverage(grid, grid.dock).cells):
        door = by_cell.get(cell)
        if door is None:
            continue
        step = (cell[0] - prev[0], cell[1] - prev[1])
        axis = (1, 0) if door.passage == "vertical" else (0, 1)
        if abs(step[0]) != axis[0] or abs(step[1]) != axis[1]:
            continue  # entered along the wall, not through the door
        for sign in (1, -1):
            cells = [(cell[0] + sign * k * step[0], cell[1] + sign * k * step[1]) for k in range(3)]
            if all(grid.is_reachable(c) and c != tuple(grid.dock) for c in cells):
                return cell, [list(c) for c in cells]
    raise ValueError(f"map {grid.name}: the route crosses no doorway with room for a cable")


def knock_over_during_cable(run: Run) -> bool:
    """Knock the robot over once the cable's recovery has run FLIP_INTO_CABLE_S."""
    ctl = run.recovery
    current = ctl.current_response if ctl is not None else None
    if current is None or current.tree != "move_cable":
        return False
    if run.sim.sim_time - current.started_at < FLIP_INTO_CABLE_S - 1e-9:
        return False
    run.add_anomaly(AnomalyEntry.make("flip"))
    return True


def bench_one(job: tuple[str, str, str, bool] | tuple[str, str, str, bool, bool]) -> dict:
    name, case, detection, replan, *rest = job
    pipeline = rest[0] if rest else True
    scenario = Scenario.from_dict(
        {
            "map": name,
            "pipeline": pipeline,
            "replan": replan,
            "detection": detection,
            "anomalies": anomalies_for(name, case),
        }
    )
    t0 = time.perf_counter()
    run = Run(scenario)
    if case == "flip_during_cable":
        hooked = False

        def hook(r: Run) -> None:
            nonlocal hooked
            hooked = hooked or knock_over_during_cable(r)

        result = run.run_to_end(each_tick=hook).to_dict()
        if not hooked:
            result["failure_reason"] = "flip_never_landed"
            result["success"] = False
    else:
        result = run.run_to_end().to_dict()
    wall = time.perf_counter() - t0
    recoveries = result["recoveries"]
    return {
        "map": name,
        "case": case,
        "detection": detection,
        "replan": replan,
        "pipeline": pipeline,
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
        "blocked_cells": len(result["blocked_cells"]),
        "cleanable_coverage": result["cleanable_coverage"],
        "max_latency_ticks": max((r["latency_ticks"] for r in recoveries), default=None),
        "latencies": [
            {
                "trigger": r["trigger"],
                "arrived_while": r["arrived_while"],
                "ticks": r["latency_ticks"],
                "s": r["latency_s"],
                "queue_wait_ticks": r["queue_wait_ticks"],
            }
            for r in recoveries
        ],
    }


def percentile(values: list[float], q: float) -> float:
    """Nearest-rank percentile (no interpolation: a tick count stays a tick count)."""
    ordered = sorted(values)
    return ordered[max(0, min(len(ordered) - 1, math.ceil(q / 100 * len(ordered)) - 1))]


def latency_distribution(rows: list[dict]) -> dict[str, dict[str, dict | None]]:
    """Per detection mode, for detections that arrived while the controller was idle and while
    it was busy: p50 / p95 / max of their first response's latency (None: no such detection)."""
    out: dict[str, dict[str, dict | None]] = {}
    for mode in dict.fromkeys(r["detection"] for r in rows):
        groups: dict[str, list[dict]] = {"idle": [], "busy": []}
        for row in rows:
            if row["detection"] != mode:
                continue
            for lat in row["latencies"]:
                if lat["trigger"] == "detection":
                    groups["idle" if lat["arrived_while"] == "idle" else "busy"].append(lat)
        out[mode] = {}
        for group, items in groups.items():
            if not items:
                out[mode][group] = None
                continue
            ticks = [x["ticks"] for x in items]
            secs = [x["s"] for x in items]
            out[mode][group] = {
                "n": len(items),
                **{f"{k}_ticks": percentile(ticks, q) for k, q in (("p50", 50), ("p95", 95))},
                "max_ticks": max(ticks),
                **{f"{k}_s": round(percentile(secs, q), 3) for k, q in (("p50", 50), ("p95", 95))},
                "max_s": round(max(secs), 3),
            }
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--maps", nargs="*", default=None)
    parser.add_argument("--cases", nargs="*", default=list(CASES), choices=CASES)
    parser.add_argument("--jobs", type=int, default=2, help="parallel runs (processes)")
    parser.add_argument("--detection", choices=("oracle", "detectors", "both"), default="oracle")
    parser.add_argument(
        "--pipeline-off",
        action="store_true",
        help="also run each case once with the pipeline off (what the anomaly does unanswered)",
    )
    args = parser.parse_args()
    modes = ("oracle", "detectors") if args.detection == "both" else (args.detection,)
    jobs: list[tuple] = [
        (name, case, mode, replan)
        for name in (args.maps or bundled_map_names())
        for mode in modes
        for case in args.cases
        for replan in ((True,) if case == "none" else (True, False))
    ]
    if args.pipeline_off:
        names = args.maps or bundled_map_names()
        jobs += [(name, case, modes[0], False, False) for name in names for case in args.cases]
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        rows = []
        # One line per finished run on stderr: a whole table takes tens of minutes.
        for done, row in enumerate(pool.map(bench_one, jobs), start=1):
            rows.append(row)
            print(
                f"[{done}/{len(jobs)}] {row['map']} {row['case']} {row['detection']} "
                f"replan={row['replan']} pipeline={row['pipeline']}: "
                f"{'ok' if row['success'] else row['failure_reason']} "
                f"{row['sim_time_s']:.1f} s sim",
                file=sys.stderr,
                flush=True,
            )
    add_overheads(rows)
    print(
        f"{'map':14s} {'case':18s} {'det':9s} {'replan':6s} {'ok':>3s} {'cov':>6s} "
        f"{'state':>7s} {'sim s':>7s} {'wall s':>6s} {'rec':>5s} {'int':>3s} {'lat':>3s} "
        f"{'over s':>6s} {'s/rec':>5s} {'blk':>3s}  failure"
    )
    for row in rows:
        lat = "-" if row["max_latency_ticks"] is None else str(row["max_latency_ticks"])
        replan = "-" if row["case"] == "none" else ("yes" if row["replan"] else "no")
        replan = replan if row["pipeline"] else "off"
        print(
            f"{row['map']:14s} {row['case']:18s} {row['detection']:9s} {replan:6s} "
            f"{'y' if row['success'] else 'n':>3s} {row['coverage']:6.3f} {row['state']:>7s} "
            f"{row['sim_time_s']:7.1f} {row['wall_time_s']:6.1f} "
            f"{row['recoveries_succeeded']:>2d}/{row['recoveries']:<2d} {row['interventions']:3d} "
            f"{lat:>3s} {_fmt(row['overhead_s'], 6)} {_fmt(row['overhead_per_recovery_s'], 5)} "
            f"{row['blocked_cells']:3d}  {row['failure_reason']}"
        )
    by_key = {(r["map"], r["case"], r["detection"], r["replan"]): r for r in rows if r["pipeline"]}
    for (name, case, mode, replan), row in by_key.items():
        other = by_key.get((name, case, mode, False))
        if replan and other is not None and case in ("doorways", "cable"):
            faster = row["sim_time_s"] < other["sim_time_s"]
            per = ""
            if row["overhead_per_recovery_s"] is not None and other["overhead_per_recovery_s"]:
                per = (
                    f"; overhead per recovery {row['overhead_per_recovery_s']:.1f} s vs "
                    f"{other['overhead_per_recovery_s']:.1f} s"
                )
            print(
                f"{name} {case} ({mode}): replan {row['sim_time_s']:.1f} s vs no replan "
                f"{other['sim_time_s']:.1f} s -> {'faster' if faster else 'NOT faster'}{per}"
            )
    latency = latency_distribution(rows)
    print(
        "latency, detection tick to response start, queue wait included "
        f"(control ticks of {TICK_S * 1000:.0f} ms; first responses only)"
    )
    print(f"{'det':9s} {'arrived':7s} {'n':>4s} {'p50':>12s} {'p95':>12s} {'max':>14s}")
    for mode, groups in latency.items():
        for group, d in groups.items():
            if d is None:
                print(f"{mode:9s} {group:7s} {0:4d} {'-':>12s} {'-':>12s} {'-':>14s}")
                continue
            cols = [f"{d[f'{k}_ticks']} ({d[f'{k}_s']:.2f} s)" for k in ("p50", "p95", "max")]
            print(f"{mode:9s} {group:7s} {d['n']:4d} {cols[0]:>12s} {cols[1]:>12s} {cols[2]:>14s}")
    if args.json:
        print(json.dumps({"results": rows, "latency": latency}))
    return 0


def add_overheads(rows: list[dict]) -> None:
    """Give each successful row `overhead_s` (its sim time minus the `none` run of its map and
    detection mode) and `overhead_per_recovery_s` (that over its recoveries); None where there
    is no baseline, the run failed, or it made no recovery."""
    baseline = {
        (r["map"], r["detection"]): r
        for r in rows
        if r["case"] == "none" and r["success"] and r["pipeline"]
    }
    for row in rows:
        base = baseline.get((row["map"], row["detection"]))
        over = None
        if base is not None and row["success"] and row["case"] != "none" and row["pipeline"]:
            over = round(row["sim_time_s"] - base["sim_time_s"], 2)
        row["overhead_s"] = over
        row["overhead_per_recovery_s"] = (
            round(over / row["recoveries"], 2) if over is not None and row["recoveries"] else None
        )


def _fmt(value: float | None, width: int) -> str:
    return f"{'-':>{width}s}" if value is None else f"{value:{width}.1f}"


if __name__ == "__main__":
    raise SystemExit(main())
