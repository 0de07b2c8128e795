"""`python -m app run`: one headless run, flat out, from a scenario file or flags.

    python -m app run (--scenario FILE | --map NAME [--anomaly JSON]...) [--no-pipeline]
                      [--no-replan] [--seed S] [--json]

A progress line goes to stderr; with --json stdout gets one JSON object (the `RunResult`). A bad
scenario prints one message naming the field and exits 2; a finished run exits 0 when it
succeeded and 1 when it failed.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from typing import Any

from app.maps import MapError
from app.scenario import Scenario, ScenarioError, load_scenario

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


def register(subparsers: Any) -> None:
    """Add the `run` subcommand to `python -m app`'s subparsers."""
    parser = subparsers.add_parser(
        "run",
        help="run one scenario headless and print its outcome",
        description="Run one scenario headless, flat out, and print its outcome.",
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--scenario", metavar="FILE", help="scenario JSON file")
    source.add_argument("--map", metavar="NAME", help="bundled map name or map file path")
    parser.add_argument(
        "--anomaly",
        metavar="JSON",
        action="append",
        default=[],
        help='an anomaly object, e.g. \'{"type": "flip", "at_s": 120}\' (repeatable; with --map)',
    )
    parser.add_argument(
        "--no-pipeline", action="store_true", help="run with the recovery pipeline off"
    )
    parser.add_argument(
        "--no-replan", action="store_true", help="resume the old route after a recovery"
    )
    parser.add_argument("--seed", type=int, default=None, help="seed (overrides the scenario's)")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON line")
    parser.set_defaults(func=main)


def build_scenario(args: argparse.Namespace) -> Scenario:
    """The scenario the arguments describe (file plus overrides, or --map and --anomaly)."""
    if args.scenario:
        if args.anomaly:
            raise ScenarioError("--anomaly: only with --map (put anomalies in the scenario file)")
        scenario = load_scenario(args.scenario)
    else:
        anomalies = []
        for i, text in enumerate(args.anomaly):
            try:
                anomalies.append(json.loads(text))
            except json.JSONDecodeError as exc:
                raise ScenarioError(f"--anomaly #{i + 1}: not valid JSON: {exc.msg}") from None
        scenario = Scenario.from_dict({"map": args.map, "anomalies": anomalies}, source="--anomaly")
    if args.no_pipeline:
        scenario = replace(scenario, pipeline=False)
    if args.no_replan:
        scenario = replace(scenario, replan=False)
    if args.seed is not None:
        scenario = replace(scenario, seed=args.seed)
    return scenario


def main(args: argparse.Namespace) -> int:
    # Imported here so `python -m app --help` does not load MuJoCo.
    from app.runtime import Run

    try:
        scenario = build_scenario(args)
        run = Run(scenario)
    except (ScenarioError, MapError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT

    def progress(r: Run) -> None:
        print(
            f"\r[run] {scenario.map}: sim {r.sim.sim_time:7.1f} s  state {r.state.value:9s}  "
            f"coverage {r.coverage:6.1%}",
            end="",
            file=sys.stderr,
            flush=True,
        )

    try:
        result = run.run_to_end(progress=progress, progress_every_s=30.0)
    except ScenarioError as exc:
        print(f"\nerror: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    progress(run)
    print(file=sys.stderr)
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        print(
            f"{scenario.map}: {'success' if result.success else 'FAILED'}  state {result.state}  "
            f"reason {result.failure_reason}  sim {result.sim_time_s:.1f} s  "
            f"wall {result.wall_time_s:.1f} s  coverage {result.coverage:.1%} "
            f"({result.cleaned_cells}/{result.reachable_cells})"
            + (
                f", {result.cleanable_coverage:.1%} of the cleanable cells "
                f"({len(result.not_cleanable_cells)} reported not cleanable: "
                f"blocked {[list(c) for c in result.blocked_cells]})"
                if result.not_cleanable_cells
                else ""
            )
        )
    return EXIT_OK if result.success else EXIT_FAILED
