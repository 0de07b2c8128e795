"""Seeded anomaly storms on a bundled map: does every run end, with a reason, and none crash?

Storm i has seed S + i (`app.runtime.storms.make_storm`): several thresholds, cables and flips
at random sim times, live commands through the run's queue (anomalies placed by cell or on the
route, fake detections, acknowledgements racing the automatic one), and a few of the awkward
situations (a flip during a cable sweep, a cable across a threshold, two commands in one tick,
anomalies beside the dock, commands while paused). Every run is headless, flat out, with
automatic acknowledgement. Prints how many ended docked, with each failure reason, crashed or
hung (targets: 0 crashes, 0 hangs), and lists the seed of each crash and hang.

    python bench/storms.py [--runs N] [--seed S] [--map NAME] [--horizon-s T] [--max-sim-s B]
                           [--full] [--jobs N] [--wall-limit-s W] [--json]

By default the anomalies fall in the first 30 s and each run has a 45 s sim-time budget, so 200
storms take minutes; `--full` drops the budget (the runtime's default) and spreads the storm
over a whole clean run's length. --json makes the last stdout line {"results": [one object per
storm: seed, outcome, ingredients, state, failure_reason, ..., error]}.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.maps import load_map  # noqa: E402
from app.runtime.storms import INGREDIENTS, make_storm, run_storm  # noqa: E402


def storm_one(job: tuple[str, int, float | None, float | None, float]) -> dict:
    map_name, seed, horizon_s, max_sim_s, wall_limit_s = job
    grid = load_map(map_name)
    storm = make_storm(grid, seed, map_name=map_name, horizon_s=horizon_s, max_sim_s=max_sim_s)
    return run_storm(storm, grid=grid, wall_limit_s=wall_limit_s).to_dict()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0, help="seed of the first storm")
    parser.add_argument("--map", default="custom_house", help="the smallest bundled map")
    parser.add_argument("--horizon-s", type=float, default=30.0)
    parser.add_argument("--max-sim-s", type=float, default=45.0)
    parser.add_argument("--full", action="store_true", help="whole runs: no budget of our own")
    parser.add_argument("--jobs", type=int, default=2, help="parallel runs (processes)")
    parser.add_argument("--wall-limit-s", type=float, default=600.0, help="per-run watchdog")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    horizon, budget = (None, None) if args.full else (args.horizon_s, args.max_sim_s)
    jobs = [(args.map, args.seed + i, horizon, budget, args.wall_limit_s) for i in range(args.runs)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        rows = list(pool.map(storm_one, jobs))
    wall = time.perf_counter() - t0

    outcomes = collections.Counter(row["outcome"] for row in rows)
    ingredients = collections.Counter(i for row in rows for i in row["ingredients"])
    refusals: collections.Counter[str] = collections.Counter()
    for row in rows:
        refusals.update(row["refusals"])
    sent = sum(row["commands_sent"] for row in rows)
    print(
        f"{args.runs} storms on {args.map} (seeds {args.seed}..{args.seed + args.runs - 1}), "
        f"{'whole runs' if args.full else f'anomalies in 0-{horizon:.0f} s, budget {budget:.0f} s'}"
        f", {wall:.0f} s wall with {args.jobs} jobs"
    )
    print(f"{'outcome':24s} {'runs':>5s}")
    for name in ("hang", "crash"):
        print(f"{name:24s} {outcomes.get(name, 0):5d}")
    for name, count in sorted(outcomes.items()):
        if name not in ("hang", "crash"):
            print(f"{name:24s} {count:5d}")
    print(f"{'ingredient':24s} {'runs':>5s}")
    for name in INGREDIENTS:
        print(f"{name:24s} {ingredients.get(name, 0):5d}")
    print(f"commands sent {sent}, refused {sum(refusals.values())} (answered as the API would):")
    for name, count in sorted(refusals.items()):
        print(f"  {name:50s} {count:5d}")
    sims = sorted(row["sim_time_s"] or 0.0 for row in rows)
    walls = sorted(row["wall_s"] for row in rows)
    print(f"sim s per run: median {sims[len(sims) // 2]:.1f}, max {sims[-1]:.1f}; "
          f"wall s per run: median {walls[len(walls) // 2]:.1f}, max {walls[-1]:.1f}")  # fmt: skip
    for row in rows:
        if row["outcome"] in ("hang", "crash"):
            print(f"seed {row['seed']}: {row['outcome']}: {row['error'].splitlines()[-1:]}")
    if args.json:
        print(json.dumps({"results": rows}))
    return 0 if not (outcomes.get("hang") or outcomes.get("crash")) else 1


if __name__ == "__main__":
    raise SystemExit(main())
