"""Benchmark the results runner: the dissertation's whole matrix on the bundled maps, oracle mode.

Runs `python -m app eval` for the three bundled maps (13 runs each) into a fresh folder and
prints each run's outcome, sim and wall time and real-time factor, then the total wall time
against the 10-minute target.

    python bench/eval.py [--json] [--jobs N] [--maps A,B,...] [--out DIR]

--json makes the last stdout line {"results": [{"map", "mode", "anomaly", "success",
"sim_time_s", "wall_time_s", "real_time_factor", ...}, ...], "wall_s": ..., "out": ...,
"rows": (the same list as "results")}.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.__main__ import main as app_main  # noqa: E402
from app.maps import bundled_map_names  # noqa: E402

TARGET_WALL_S = 600.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--jobs", type=int, default=None)
    parser.add_argument("--maps", default=",".join(bundled_map_names()))
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="bench-eval-"))
    argv = ["eval", "--maps", args.maps, "--out", str(out), "--detection", "oracle", "--no-store"]
    if args.jobs:
        argv += ["--jobs", str(args.jobs)]
    t0 = time.perf_counter()
    code = app_main(argv)
    wall = time.perf_counter() - t0
    rows = json.loads((out / "results.json").read_text())
    print(
        f"{'map':14s} {'mode':6s} {'anomaly':8s} {'ok':>3s} {'cov':>6s} {'sim s':>7s} "
        f"{'wall s':>6s} {'rtf':>5s} {'s/cell':>6s}  failure"
    )
    for r in rows:
        per_cell = "-" if r["overhead_per_cell_s"] is None else f"{r['overhead_per_cell_s']:.2f}"
        print(
            f"{r['map']:14s} {r['mode']:6s} {r['anomaly']:8s} {'y' if r['success'] else 'n':>3s} "
            f"{r['coverage']:6.3f} {r['sim_time_s'] or 0:7.1f} {r['wall_time_s'] or 0:6.1f} "
            f"{r['real_time_factor'] or 0:5.1f} {per_cell:>6s}  {r['failure_reason']}"
        )
    met = "met" if wall <= TARGET_WALL_S else "missed"
    print(f"wall {wall:.0f} s for {len(rows)} runs (target <= {TARGET_WALL_S:.0f} s: {met}); {out}")
    if args.json:
        # "results" as every bench has; "rows" kept for scripts written against it.
        print(
            json.dumps({"results": rows, "wall_s": round(wall, 1), "out": str(out), "rows": rows})
        )
    return code


if __name__ == "__main__":
    raise SystemExit(main())
