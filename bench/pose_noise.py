"""Benchmark sensed detection and recovery under localisation error: custom_house at 0, 2 and 5 cm.

The bundled custom_house map, pipeline on, replanning on, `"detection": "detectors"`, seed 0,
`auto_ack_s` 30, for no anomaly, thresholds across every doorway, a 6-cell cable across open
floor on the route and a flip at 30 s (bench/recovery.py's placements), at each pose noise
level. `pose_noise_m` is the std of the x and y error the pipeline's pose carries (the sim's
Gauss-Markov `PoseError`, 5 s time constant); the heading error's std is scaled with it at
1 rad per metre (0.02 m with 0.02 rad, 1.1 degrees; 0.05 m with 0.05 rad, 2.9 degrees). Prints
success, coverage, sim time, recoveries and detections, and the failure reason.

    python bench/pose_noise.py [--json] [--levels M ...] [--cases NAME ...] [--jobs N]

--json makes the last stdout line {"results": [{"case", "pose_noise_m", "heading_noise_rad",
"success", ...}, ...]}.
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

from recovery import anomalies_for  # noqa: E402

from app.runtime import Run  # noqa: E402
from app.scenario import Scenario  # noqa: E402

MAP = "custom_house"
CASES = ("none", "doorways", "cable", "flip")
LEVELS_M = (0.0, 0.02, 0.05)
HEADING_PER_M = 1.0
"""Heading noise std (rad) per metre of position noise std."""


def bench_one(job: tuple[str, float]) -> dict:
    case, noise = job
    scenario = Scenario.from_dict(
        {
            "map": MAP,
            "pipeline": True,
            "replan": True,
            "detection": "detectors",
            "pose_noise_m": noise,
            "heading_noise_rad": noise * HEADING_PER_M,
            "anomalies": anomalies_for(MAP, case),
        }
    )
    t0 = time.perf_counter()
    result = Run(scenario).run_to_end().to_dict()
    detections: dict[str, int] = {}
    for d in result["detections"]:
        detections[d["cause"]] = detections.get(d["cause"], 0) + 1
    return {
        "map": MAP,
        "case": case,
        "pose_noise_m": noise,
        "heading_noise_rad": round(noise * HEADING_PER_M, 4),
        "success": result["success"],
        "state": result["state"],
        "failure_reason": result["failure_reason"],
        "coverage": result["coverage"],
        "sim_time_s": result["sim_time_s"],
        "wall_time_s": round(time.perf_counter() - t0, 1),
        "recoveries": len(result["recoveries"]),
        "recoveries_succeeded": sum(r["outcome"] == "succeeded" for r in result["recoveries"]),
        "interventions": len(result["interventions"]),
        "detections": detections,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--levels", nargs="*", type=float, default=list(LEVELS_M))
    parser.add_argument("--cases", nargs="*", default=list(CASES), choices=CASES)
    parser.add_argument("--jobs", type=int, default=2, help="parallel runs (processes)")
    args = parser.parse_args()
    jobs = [(case, level) for case in args.cases for level in args.levels]
    rows = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        # Each run takes minutes: say so as each ends, on stderr.
        for row in pool.map(bench_one, jobs):
            rows.append(row)
            print(f"done: {json.dumps(row)}", file=sys.stderr, flush=True)
    print(
        f"{'case':9s} {'noise m':>7s} {'head rad':>8s} {'ok':>3s} {'cov':>6s} {'state':>7s} "
        f"{'sim s':>7s} {'wall s':>6s} {'rec':>5s} {'int':>3s}  detections / failure"
    )
    for r in rows:
        dets = " ".join(f"{k}:{v}" for k, v in sorted(r["detections"].items())) or "-"
        print(
            f"{r['case']:9s} {r['pose_noise_m']:7.3f} {r['heading_noise_rad']:8.3f} "
            f"{'y' if r['success'] else 'n':>3s} {r['coverage']:6.3f} {r['state']:>7s} "
            f"{r['sim_time_s']:7.1f} {r['wall_time_s']:6.1f} "
            f"{r['recoveries_succeeded']:>2d}/{r['recoveries']:<2d} {r['interventions']:3d}  "
            f"{dets} / {r['failure_reason']}"
        )
    if args.json:
        print(json.dumps({"results": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
