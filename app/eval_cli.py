"""`python -m app eval`: the dissertation's experiment matrix, its tables and plots.

    python -m app eval [--maps A,B,...] [--out DIR] [--jobs N] [--backend process|ray]
                       [--seed S] [--repeat K] [--detection oracle|detectors|both]

For each map (a bundled name or a map file path) and detection mode, the thirteen runs of
chapter 5 (`app.eval.matrix`), each written as a scenario file in DIR/scenarios/ first, so any
row re-runs with `python -m app run --scenario FILE`. DIR gets results.json, results.csv,
tables.md (Tables 6.1-6.4 with the dissertation's figures beside ours), summary.png and a PNG
per run in DIR/runs/; the rows also go to the run store (the server's history). A progress bar
goes to stderr. Exit status 0 when every row was run (failed runs are rows too), 130 after
Ctrl-C (the finished rows are written), 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from app.eval.matrix import DETECTIONS, build_matrix, extra_cases
from app.maps import MapError, bundled_map_names, load_map

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def register(subparsers: Any) -> None:
    """Add the `eval` subcommand to `python -m app`'s subparsers."""
    parser = subparsers.add_parser(
        "eval",
        help="run the dissertation's experiment matrix and write its tables and plots",
        description="Run the dissertation's experiment matrix (chapter 5) and write Tables "
        "6.1-6.4, results and plots.",
    )
    parser.add_argument(
        "--maps",
        default=",".join(bundled_map_names()),
        help="comma-separated bundled map names or map file paths (default: the bundled maps)",
    )
    parser.add_argument("--out", default=None, help="output folder (default: DATA_DIR/eval-TIME)")
    parser.add_argument(
        "--jobs", type=int, default=None, help="runs in parallel (default: all cores)"
    )
    parser.add_argument("--backend", choices=("process", "ray"), default="process")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first repeat")
    parser.add_argument(
        "--repeat", type=int, default=1, help="seeds per cell (placements jittered after the first)"
    )
    parser.add_argument("--detection", choices=(*DETECTIONS, "both"), default="oracle")
    parser.add_argument(
        "--extra-cases",
        default="",
        help="comma-separated anomaly kinds beyond the dissertation's, each run with the "
        f"pipeline off and on (known: {', '.join(extra_cases())})",
    )
    parser.add_argument("--no-store", action="store_true", help="do not write the run store")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNGs")
    # A subset of the matrix, for tests and quick looks: "off:none,on:doorway".
    parser.add_argument("--only", default=None, help=argparse.SUPPRESS)
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from app.config import Settings
    from app.eval.backends import BackendError, default_jobs, make_backend
    from app.eval.runner import Evaluation

    maps = [m.strip() for m in args.maps.split(",") if m.strip()]
    if not maps or args.repeat < 1 or (args.jobs is not None and args.jobs < 1):
        print("error: --maps needs a map, --repeat and --jobs at least 1", file=sys.stderr)
        return EXIT_BAD_INPUT
    grids = {}
    for name in maps:
        try:
            grids[name] = load_map(name)
        except MapError as exc:
            print(f"error: --maps: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    detections = list(DETECTIONS) if args.detection == "both" else [args.detection]
    extras = [e.strip() for e in args.extra_cases.split(",") if e.strip()]
    try:
        cases = build_matrix(maps, detections, repeat=args.repeat, seed=args.seed, extras=extras)
    except ValueError as exc:
        print(f"error: --extra-cases: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.only:
        wanted = {tuple(item.split(":")) for item in args.only.split(",")}
        cases = [c for c in cases if (c.mode, c.anomaly) in wanted or c.is_placement_run]
    settings = Settings()
    out = Path(args.out) if args.out else settings.data_dir / time.strftime("eval-%Y%m%d-%H%M%S")
    try:
        jobs = args.jobs or default_jobs()
        backend = make_backend(args.backend, jobs)
    except BackendError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    recorder = RowRecorder(out, grids, settings, plots=not args.no_plots, store=not args.no_store)
    evaluation = Evaluation(cases, out, backend, on_row=recorder, in_flight=jobs)
    rows = evaluation.run()
    recorder.close(rows)
    ok = sum(bool(r["success"]) for r in rows)
    print(
        f"{len(rows)}/{len(cases)} runs, {ok} succeeded; results in {out}/ "
        f"(tables.md, results.json, results.csv, summary.png)",
        file=sys.stderr,
    )
    return EXIT_INTERRUPTED if evaluation.interrupted else EXIT_OK


class RowRecorder:
    """What happens to each finished row besides results.json: its PNG and its store row."""

    def __init__(
        self, out: Path, grids: dict[str, Any], settings: Any, *, plots: bool, store: bool
    ) -> None:
        self.out = out
        self.grids = grids
        self.plots = plots
        self.store = None
        self.number = 0
        self.warnings: list[str] = []
        if store:
            from app.store import FILE_NAME, RunStore, StoreError

            try:
                self.store = RunStore(settings.data_dir / FILE_NAME)
                self.number = self.store.last_number()
            except StoreError as exc:
                print(f"warning: rows not stored: {exc}", file=sys.stderr)

    def __call__(self, row: dict[str, Any], outcome: dict[str, Any]) -> None:
        scenario = _read_scenario(self.out, row)
        if self.plots:
            from app.eval.plots import run_png

            png = self.out / "runs" / f"{Path(row['scenario']).stem}.png"
            png.parent.mkdir(parents=True, exist_ok=True)
            run_png(png, self.grids[row["map_ref"]], row, outcome, scenario.get("anomalies", []))
            row["plot"] = str(png.relative_to(self.out))
        if self.store is not None and outcome.get("result") is not None:
            self.number += 1
            result = dict(outcome["result"])
            now = time.time()
            result["eval"] = {"dir": str(self.out), **{k: row.get(k) for k in row}}
            self.store.begin_run(
                f"run-{self.number}",
                self.number,
                map=row["map_ref"],
                map_name=self.grids[row["map_ref"]].name,
                seed=row["seed"],
                pipeline=row["mode"] != "off",
                replan=row["mode"] == "replan",
                planner="default",
                speed="max",
                state=result["state"],
                started_at=now - (row["wall_time_s"] or 0),
                scenario=scenario,
            )
            self.store.finish_run(
                f"run-{self.number}",
                state=result["state"],
                ended_at=now,
                sim_time=result["sim_time_s"],
                coverage=result["coverage"],
                recoveries=len(result["recoveries"]),
                interventions=len(result["interventions"]),
                result=result,
            )

    def close(self, rows: list[dict[str, Any]]) -> None:
        if self.plots and rows:
            from app.eval.plots import summary_png

            try:
                summary_png(self.out / "summary.png", rows)
            except Exception as exc:  # the tables are still worth having
                print(f"warning: summary.png not drawn: {exc}", file=sys.stderr)
        from app.eval.output import write_results

        write_results(self.out, rows)
        if self.store is not None:
            self.store.flush()
            self.store.close()


def _read_scenario(out: Path, row: dict[str, Any]) -> dict[str, Any]:
    import json

    if not row.get("scenario"):
        return {}
    return json.loads((out / row["scenario"]).read_text())
