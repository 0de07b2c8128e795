"""The evaluation: the matrix's runs on a backend, their rows, files and plots as they finish.

Each map's no-anomaly run with the pipeline off goes first; its path places the map's
anomalies (`app.eval.placement`), and only then are the map's other runs written as scenario
files and submitted. Every finished run becomes a row at once: results.json and results.csv are
rewritten after each, so Ctrl-C (or a crash of the parent) keeps every finished row. A run that
could not be placed, built or stepped is a row with its reason.
"""

from __future__ import annotations

import bisect
import itertools
import json
import random
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

from app.eval.backends import Backend
from app.eval.matrix import ANOMALIES, Case, case_anomalies, map_label, scenario_for
from app.eval.metrics import ack_wait_s, add_overheads, latency_s, recovery_cells
from app.eval.output import write_json, write_results
from app.eval.placement import (
    MapPlacements,
    place_all,
    place_extras,
    placements_from_dict,
)
from app.maps import MAPS_DIR, GridMap, bundled_map_names, load_map

SCENARIOS_FILE = "scenarios.json"
"""Hand-chosen placements beside a bundled map (`app.eval.placement.placements_from_dict`)."""


@dataclass
class Evaluation:
    """One evaluation into `out_dir`; `run()` returns the rows (all of them unless stopped)."""

    cases: list[Case]
    out_dir: Path
    backend: Backend
    progress: TextIO | None = sys.stderr
    on_row: Callable[[dict[str, Any], dict[str, Any]], None] | None = None
    """Called with each finished row and its run's outcome (the run store, the plots)."""
    rows: list[dict[str, Any]] = field(default_factory=list)
    placements: dict[tuple[str, int], MapPlacements | None] = field(default_factory=dict)
    interrupted: bool = False
    in_flight: int | None = None
    """At most this many runs on the backend at once (its workers), the rest held here and
    handed out longest first; None: every run is submitted as soon as it is ready."""

    def __post_init__(self) -> None:
        self._grids: dict[str, GridMap] = {}
        self._jobs: dict[str, Case] = {}
        self._held: list[tuple[float, int, dict[str, Any]]] = []
        self._order = itertools.count()
        self._rank = {c.file_stem(): i for i, c in enumerate(self.cases)}
        self._ranks: list[int] = []
        self._scenario_files: dict[str, Path] = {}
        self._notes: dict[str, str] = {}
        self._waiting = [c for c in self.cases if not c.is_placement_run]
        self._t0 = time.perf_counter()
        self._shown = -1

    def run(self) -> list[dict[str, Any]]:
        (self.out_dir / "scenarios").mkdir(parents=True, exist_ok=True)
        try:
            # The longest runs first (a long run started last would run alone at the end):
            # runs are held until a worker is free, then the longest ready one goes.
            for case in self.cases:
                if case.is_placement_run:
                    self._submit(case, [], "")
            while len(self.rows) < len(self.cases):
                self._show_progress()
                outcome = self.backend.next_done(timeout=1.0)
                if outcome is not None:
                    self._finished(outcome)
                elif not self._jobs and self._waiting:
                    self._release_all()  # placement runs ended without placing (cannot happen)
            self.backend.close()
        except KeyboardInterrupt:
            self.interrupted = True
            self.backend.terminate()
        self._show_progress(final=True)
        write_results(self.out_dir, self.rows)
        return self.rows

    # -- submitting ----------------------------------------------------------------------
    def _grid(self, map_ref: str) -> GridMap:
        if map_ref not in self._grids:
            self._grids[map_ref] = load_map(map_ref)
        return self._grids[map_ref]

    def _submit(self, case: Case, anomalies: list[dict], description: str) -> None:
        scenario = scenario_for(case, anomalies, description)
        stem = case.file_stem()
        path = self.out_dir / "scenarios" / f"{stem}.json"
        write_json(path, scenario)
        self._scenario_files[stem] = path
        self._jobs[stem] = case
        job = {"key": stem, "name": str(path), "scenario": scenario}
        cost = expected_cost(case, self._grid(case.map).reachable_count)
        self._held.append((cost, -next(self._order), job))  # ties: the earliest first
        self._pump()

    def _pump(self) -> None:
        running = len(self._jobs) - len(self._held)
        while self._held and (self.in_flight is None or running < self.in_flight):
            best = max(range(len(self._held)), key=lambda i: self._held[i][:2])
            _, _, job = self._held.pop(best)
            self.backend.submit(job)
            running += 1

    def _release(self, map_ref: str, repeat: int) -> None:
        placements = self.placements.get((map_ref, repeat))
        ready = [c for c in self._waiting if (c.map, c.repeat) == (map_ref, repeat)]
        self._waiting = [c for c in self._waiting if c not in ready]
        for case in ready:
            anomalies, why = case_anomalies(case, placements)
            note = ""
            if placements is not None and case.anomaly in ("doorway", "mixture"):
                note = placements.doorway_note
            self._notes[case.file_stem()] = "; ".join(x for x in (why, note) if x)
            if anomalies is None:
                self._add_row(case, None, error=why)
            else:
                self._submit(case, anomalies, why)

    def _release_all(self) -> None:
        for case in list(self._waiting):
            self._release(case.map, case.repeat)

    # -- finishing -----------------------------------------------------------------------
    def _finished(self, outcome: dict[str, Any]) -> None:
        case = self._jobs.pop(outcome["key"])
        if case.is_placement_run and (case.map, case.repeat) not in self.placements:
            self.placements[(case.map, case.repeat)] = self._place(case, outcome)
            self._release(case.map, case.repeat)
        self._pump()
        self._add_row(case, outcome, error=outcome.get("error"))

    def _place(self, case: Case, outcome: dict[str, Any]) -> MapPlacements | None:
        grid = self._grid(case.map)
        extras = tuple(dict.fromkeys(c.anomaly for c in self.cases if c.anomaly not in ANOMALIES))
        path = [tuple(p) for p in outcome.get("path") or []]
        rng = random.Random(case.seed) if case.repeat else None
        by_hand = hand_placements(case.map) if case.repeat == 0 else None
        if by_hand is not None:
            if not extras:
                return by_hand
            # The hand-chosen three, and the extra cases placed on the path as everywhere.
            placed, gaps = place_extras(grid, path, extras, rng)
            return replace(by_hand, extras=placed, missing=by_hand.missing + gaps)
        if len(path) < 2:
            return None
        return place_all(grid, path, rng, extras)

    def _add_row(
        self, case: Case, outcome: dict[str, Any] | None, *, error: str | None = None
    ) -> None:
        stem = case.file_stem()
        result = (outcome or {}).get("result")
        row = base_row(case, result, outcome, error)
        row["note"] = self._notes.get(stem, "")
        scenario = self._scenario_files.get(stem)
        row["scenario"] = str(scenario.relative_to(self.out_dir)) if scenario else None
        # Rows in the matrix's order, whatever order the runs finish in (tables.md puts the
        # maps in the order they first appear).
        rank = self._rank[stem]
        at = bisect.bisect(self._ranks, rank)
        self._ranks.insert(at, rank)
        self.rows.insert(at, row)
        add_overheads(self.rows)
        if self.on_row is not None and outcome is not None:
            try:
                self.on_row(row, outcome)
            except Exception as exc:  # a plot or a store write must not stop the matrix
                row["note"] = f"{row['note']}; output failed: {exc}".lstrip("; ")
        write_results(self.out_dir, self.rows, tables=False)

    # -- progress ------------------------------------------------------------------------
    def _show_progress(self, final: bool = False) -> None:
        if self.progress is None:
            return
        done, total = len(self.rows), len(self.cases)
        failed = sum(not r["success"] for r in self.rows)
        elapsed = time.perf_counter() - self._t0
        eta = elapsed / done * (total - done) if done else None
        width = 24
        filled = int(width * done / max(1, total))
        bar = "#" * filled + "." * (width - filled)
        text = (
            f"\r[eval] [{bar}] {done}/{total} runs  {failed} failed  "
            f"elapsed {_clock(elapsed)}  ETA {_clock(eta) if eta is not None else '?'}  "
        )
        # A terminal gets the clock ticking; a log file gets a line only when a run finishes.
        if self.progress.isatty() or final or done != self._shown:
            end = "\n" if final or not self.progress.isatty() else ""
            print(text.lstrip("\r") if end else text, end=end, file=self.progress, flush=True)
            self._shown = done


def base_row(
    case: Case,
    result: dict[str, Any] | None,
    outcome: dict[str, Any] | None,
    error: str | None,
) -> dict[str, Any]:
    """A row from one run's result, before the cross-row overheads (`add_overheads`)."""
    wall = (outcome or {}).get("wall_time_s")
    row: dict[str, Any] = {
        "map": map_label(case.map),
        "map_ref": case.map,
        "mode": case.mode,
        "detection": case.detection,
        "anomaly": case.anomaly,
        "repeat": case.repeat,
        "seed": case.seed,
        "wall_time_s": wall,
    }
    if result is None:
        row.update(
            success=False,
            failure_reason=f"internal_error: {error}" if outcome else (error or "not run"),
            sim_time_s=None,
            real_time_factor=None,
            coverage=0.0,
            cleaned_cells=0,
            recovery_cells=None,
            latency_s=None,
            ack_wait_s=0.0,
            recoveries=0,
            blocked_cells=0,
            cleanable_coverage=0.0,
        )
        return row
    recoveries = result.get("recoveries", [])
    row.update(
        success=bool(result["success"]),
        failure_reason=result["failure_reason"],
        sim_time_s=result["sim_time_s"],
        real_time_factor=round(result["sim_time_s"] / wall, 1) if wall else None,
        coverage=result["coverage"],
        cleaned_cells=result["cleaned_cells"],
        recovery_cells=recovery_cells(case.anomaly, recoveries),
        latency_s=latency_s(recoveries),
        ack_wait_s=ack_wait_s(result.get("interventions", [])),
        recoveries=len(recoveries),
        blocked_cells=len(result.get("blocked_cells", [])),
        cleanable_coverage=result.get("cleanable_coverage", result["coverage"]),
    )
    return row


_WALL_PER_CELL = {
    "off": {"none": 1.0, "flip": 0.05, "doorway": 0.6, "cable": 0.15, "mixture": 0.05},
    "on": {"none": 1.0, "flip": 1.05, "doorway": 1.1, "cable": 2.6, "mixture": 2.8},
}
"""Wall time per reachable cell relative to a no-anomaly run, roughly as measured: without the
pipeline a run stops at its first anomaly (a threshold met late); a cable's recovery pushes a
flexible body, the slowest physics there is."""


def expected_cost(case: Case, cells: int) -> float:
    """A rough guess of a run's wall time; only the order runs are handed out in depends on it."""
    table = _WALL_PER_CELL["off" if case.mode == "off" else "on"]
    return table.get(case.anomaly, 1.0) * cells


def hand_placements(map_ref: str) -> MapPlacements | None:
    """A bundled map's hand-chosen placements, when it has a scenarios file."""
    if map_ref not in bundled_map_names():
        return None
    path = MAPS_DIR / map_ref / SCENARIOS_FILE
    if not path.exists():
        return None
    return placements_from_dict(json.loads(path.read_text()))


def _clock(seconds: float) -> str:
    minutes, secs = divmod(int(seconds), 60)
    return f"{minutes}m{secs:02d}s"
