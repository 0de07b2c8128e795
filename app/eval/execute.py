"""One evaluation run in a worker: a scenario dict in, a plain result dict out, never a raise.

`run_case` is what both backends call (a process of the pool, or a Ray task), so it takes and
returns only plain JSON-able values. It steps the run on its own thread, flat out, and records
the true pose every few ticks: the path the plots draw and the placement rule measures.
"""

from __future__ import annotations

import time
import traceback
from typing import Any

TRACE_EVERY_TICKS = 4
"""A pose every 0.2 s of sim time: fine enough for door-crossing angles at cruise speed."""


def run_case(job: dict[str, Any]) -> dict[str, Any]:
    """Run `job["scenario"]` to the end. The result holds the `RunResult` dict (`result`), the
    path driven (`path`, world x, y), the cleaned cells, the recovery paths, the wall time and,
    when the run could not be built or crashed, `error` (then `result` is None)."""
    # Imported here so the parent process never loads MuJoCo.
    from app.runtime import Run
    from app.scenario import Scenario

    t0 = time.perf_counter()
    path: list[list[float]] = []
    recovering: list[bool] = []
    try:
        run = Run(Scenario.from_dict(job["scenario"], source=job.get("name", "scenario")))

        def trace(r: Run) -> None:
            if r.ticks % TRACE_EVERY_TICKS == 0 or r.finished:
                pose = r.sim.true_pose()
                path.append([round(pose.x, 3), round(pose.y, 3)])
                recovering.append(r.executor.in_error_state)

        result = run.run_to_end(each_tick=trace).to_dict()
        return {
            "key": job["key"],
            "result": result,
            "path": path,
            "recovering": recovering,
            "cleaned": sorted([list(c) for c in run.cleaned]),
            "wall_time_s": round(time.perf_counter() - t0, 2),
            "error": None,
        }
    except Exception as exc:  # a crashed run is a row with its reason, not a crashed matrix
        return {
            "key": job["key"],
            "result": None,
            "path": path,
            "recovering": recovering,
            "cleaned": [],
            "wall_time_s": round(time.perf_counter() - t0, 2),
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(limit=8),
        }
