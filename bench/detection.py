"""Benchmark the sensor detectors in MuJoCo: do thresholds and cables get detected, and in time?

Seeded trials on the bundled maps. Each anomaly trial lays one anomaly where the map's coverage
route (planned from the dock) goes onto it, and starts the robot on that route 3-6 cells
before, at rest, heading along it; the robot then follows the rest of the route with the
recovery pipeline off, while the `"detectors"` bank (`build_detectors("detectors")`, exactly
as a run builds it, fed the executor's planned cells) reads each 50 ms tick. Nothing recovers,
so what happens after the first detection is no business of this bench: a trial ends at its
first correct detection, or 5 s after the robot's first contact with the anomaly, or once the
route is well past it. Anomaly-free runs drive the whole coverage route from the dock.

Cases: `threshold` (1.5-2.5 cm high, in a random doorway, met on a random crossing of the
route), and cables of 2-10 cells: `cable_straight` (across a straight stretch of the route),
`cable_bent` (an L: across the route, then along it), `cable_wall` (a straight run along a
wall, met wherever the route first goes onto it), `cable_door_far` (across the far side of a
doorway the route goes through), and `none`.

Scoring, with ground truth as the referee (the detectors never see it):

- correct: the anomaly's cause, with reported cells within one cell (Chebyshev) of the true
  cells (a threshold's doorway; a cable's cells under its live vertices when detected);
- false alarm: any other ridge or brush detection (wrong cause or far from the anomaly), and
  any detection at all on an anomaly-free run; `high_centred` after first contact with a
  threshold is the robot really stranded, not an alarm;
- before contact: the first correct detection came before any robot geom touched the
  anomaly (`Simulator.robot_contacts_with`, checked every 10 ms);
- clearance: the gap between the robot's body and the anomaly (true poses) at detection;
- cell error: true cells missed, reported cells extra, and the Hausdorff distance in cells.

    python bench/detection.py [--trials N] [--seed S] [--maps NAME ...] [--cases NAME ...]
                              [--free-runs N] [--pose-noise M] [--jobs N] [--json]

`--trials` is per case and map; `--free-runs` anomaly-free runs per map. --json makes the last
stdout line {"results": [one row per trial], "summary": [one row per case, then "overall"]}.
Targets: recall >= 95 %, <= 0.05 false alarms per anomaly-free run, detected before first
contact in >= 90 % of trials.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.anomalies import AnomalyEntry, kind_of  # noqa: E402
from app.geometry import ROBOT_RADIUS_M  # noqa: E402
from app.maps import Cell, GridMap, bundled_map_names, cells_along, find_doorways, load_map  # noqa: E402
from app.pipeline.planning.coverage import plan_coverage  # noqa: E402

ANOMALY_CASES = ("threshold", "cable_straight", "cable_bent", "cable_wall", "cable_door_far")
CASES = (*ANOMALY_CASES, "none")

CAUSE_OF_TYPE = {"doorway": "doorway_boundary", "cable": "cable"}
RIDGE_CAUSES = frozenset(CAUSE_OF_TYPE.values())

NEAR_CELLS = 1
"""A detection's cells are at the anomaly when one lies within this many cells (Chebyshev) of a
true cell: a cable pushed a few cm by the bevel before it is judged changes cell, the sensed
points of a cable lie on its near flank."""

LEAD_CELLS = (3, 6)
"""The robot starts this many route cells (inclusive range) before the anomaly: at least a
metre of cruising before the array can see it, so it meets it at speed."""

START_CLEAR_CELLS = 2
"""The start cell lies at least this far (Chebyshev) from every anomaly cell."""

PAST_CELLS = 6
"""A trial ends once the route is this many cells past where it first goes onto the anomaly."""

AFTER_CONTACT_S = 5.0
"""...or this long after the first contact without a correct detection (a reactive detector,
the brush load, has its chance to fire)."""

MAX_TRIAL_S = 60.0

THRESHOLD_HEIGHTS_M = (0.015, 0.025)

CONTACT_CHECK_STEPS = 5
"""Physics steps between two contact checks (10 ms, 3 mm at cruise)."""


@dataclass(frozen=True)
class Trial:
    """One seeded trial: a map, a case, the sim seed, the anomaly (a scenario entry) and where on
    the coverage route the robot starts (`start_index`) and first goes onto it (`meet_index`);
    both None for an anomaly-free run, which starts on the dock."""

    map: str
    case: str
    seed: int
    anomaly: dict | None = None
    start_index: int | None = None
    meet_index: int | None = None
    pose_noise_m: float = 0.0


# -- trial generation (pure: map and route in, trials out) --------------------------------------


def coverage_route(grid: GridMap) -> list[Cell]:
    """The coverage route from the dock, as the executor would drive it (dock to dock)."""
    return [tuple(c) for c in plan_coverage(grid, grid.dock).cells]  # type: ignore[misc]


def chebyshev(a: Cell, b: Cell) -> int:
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]))


def _entries(route: Sequence[Cell], cells: Iterable[Cell]) -> list[int]:
    """Route indices where the route goes onto `cells` from a cell outside them."""
    inside = set(cells)
    return [i for i in range(1, len(route)) if route[i] in inside and route[i - 1] not in inside]


def _start_for(
    route: Sequence[Cell], meet: int, cells: Iterable[Cell], rng: np.random.Generator
) -> int | None:
    """A start index 3-6 cells before `meet` whose cell is clear of `cells`, the route from it
    meeting them first at `meet`; None if there is none."""
    cells = set(cells)
    lead = int(rng.integers(LEAD_CELLS[0], LEAD_CELLS[1] + 1))
    for k in range(lead, LEAD_CELLS[1] + 3):
        s = meet - k
        if s < 0:
            break
        if all(chebyshev(route[s], c) >= START_CLEAR_CELLS for c in cells) and not any(
            route[j] in cells for j in range(s, meet)
        ):
            return s
    return None


def _floor(grid: GridMap, cell: Cell, banned: set[Cell]) -> bool:
    return grid.is_reachable(cell) and cell not in banned


def _straight_at(route: Sequence[Cell], i: int) -> tuple[int, int] | None:
    """The route's step (d_row, d_col) at index i when it goes straight through route[i]."""
    if i < 1 or i + 1 >= len(route):
        return None
    a = (route[i][0] - route[i - 1][0], route[i][1] - route[i - 1][1])
    b = (route[i + 1][0] - route[i][0], route[i + 1][1] - route[i][1])
    return a if a == b and abs(a[0]) + abs(a[1]) == 1 else None


def _run(start: Cell, step: tuple[int, int], n: int) -> list[Cell]:
    return [(start[0] + k * step[0], start[1] + k * step[1]) for k in range(n)]


def _cable_straight(grid, route, rng, banned):  # noqa: ANN001, ANN202
    i = int(rng.integers(LEAD_CELLS[1] + 1, len(route) - PAST_CELLS))
    along = _straight_at(route, i)
    if along is None:
        return None
    across = (along[1], along[0])
    n = int(rng.integers(2, 11))
    offset = int(rng.integers(0, n))
    cells = _run((route[i][0] - offset * across[0], route[i][1] - offset * across[1]), across, n)
    return cells


def _cable_bent(grid, route, rng, banned):  # noqa: ANN001, ANN202
    i = int(rng.integers(LEAD_CELLS[1] + 1, len(route) - PAST_CELLS))
    along = _straight_at(route, i)
    if along is None:
        return None
    across = (along[1], along[0])
    n = int(rng.integers(3, 11))
    leg = int(rng.integers(2, n))  # cells across the route, the rest along it
    offset = int(rng.integers(0, leg))
    first = _run((route[i][0] - offset * across[0], route[i][1] - offset * across[1]), across, leg)
    turn = along if rng.random() < 0.5 else (-along[0], -along[1])
    end = first[-1]
    second = _run((end[0] + turn[0], end[1] + turn[1]), turn, n - leg)
    return first + second


def _cable_wall(grid, route, rng, banned):  # noqa: ANN001, ANN202
    r, c = route[int(rng.integers(1, len(route) - 1))]
    n = int(rng.integers(2, 11))
    for step, side in (((0, 1), (-1, 0)), ((0, 1), (1, 0)), ((1, 0), (0, -1)), ((1, 0), (0, 1))):
        if rng.random() < 0.5:
            continue
        cells = _run((r, c), step, n)
        if all(not grid.is_reachable((x[0] + side[0], x[1] + side[1])) for x in cells):
            return cells
    return None


def _cable_door_far(grid, route, rng, banned):  # noqa: ANN001, ANN202
    doors = [d for d in find_doorways(grid) if grid.dock not in d.cells]
    door = doors[int(rng.integers(len(doors)))]
    entries = _entries(route, door.cells)
    exits = [i for i in entries if i + 1 < len(route) and route[i + 1] not in door.cells]
    exits += [
        j
        for i in entries
        for j in range(i + 1, min(i + 4, len(route)))
        if route[j - 1] in door.cells and route[j] not in door.cells
    ]
    if not exits:
        return None
    j = exits[int(rng.integers(len(exits)))]
    beyond = route[j] if route[j] not in door.cells else route[j + 1]
    prev = route[j - 1]
    step = (beyond[0] - prev[0], beyond[1] - prev[1])
    if abs(step[0]) + abs(step[1]) != 1:
        return None
    vertical = door.passage == "vertical"
    if vertical != (step[1] == 0):
        return None  # the route left the door sideways, not through it
    across = (0, 1) if vertical else (1, 0)
    row = [(c[0] + step[0], c[1] + step[1]) for c in door.cells]
    lo, hi = min(row), max(row)
    before, after = int(rng.integers(0, 3)), int(rng.integers(0, 3))
    start = (lo[0] - before * across[0], lo[1] - before * across[1])
    n = chebyshev(lo, hi) + 1 + before + after
    return _run(start, across, max(2, min(10, n)))


CABLE_MAKERS = {
    "cable_straight": _cable_straight,
    "cable_bent": _cable_bent,
    "cable_wall": _cable_wall,
    "cable_door_far": _cable_door_far,
}


def _valid_cable(grid: GridMap, cells: list[Cell], banned: set[Cell]) -> bool:
    return (
        2 <= len(cells) <= 10
        and len(set(cells)) == len(cells)
        and all(_floor(grid, c, banned) for c in cells)
    )


def make_trial(
    grid: GridMap, route: Sequence[Cell], case: str, rng: np.random.Generator, seed: int
) -> Trial:
    """One trial of `case` on `grid`, drawn from `rng` (retries until a placement fits)."""
    if case == "none":
        return Trial(grid.name, case, seed)
    doors = [d for d in find_doorways(grid) if grid.dock not in d.cells]
    door_cells = {c for d in doors for c in d.cells}
    for _ in range(500):
        if case == "threshold":
            door = doors[int(rng.integers(len(doors)))]
            entries = _entries(route, door.cells)
            if not entries:
                continue
            meet = entries[int(rng.integers(len(entries)))]
            height = round(float(rng.uniform(*THRESHOLD_HEIGHTS_M)), 4)
            cells: list[Cell] = list(door.cells)
            anomaly = {"type": "doorway", "cell": list(route[meet]), "height_m": height}
        else:
            # Cables stay out of doorways (but for the far-side case, just beyond one) and off
            # the dock, so a threshold's cells never hold one.
            banned = {tuple(grid.dock)} | door_cells
            found = CABLE_MAKERS[case](grid, route, rng, banned)
            if found is None or not _valid_cable(grid, found, banned):
                continue
            cells = found
            entries = _entries(route, cells)
            entries = [i for i in entries if LEAD_CELLS[0] <= i < len(route) - PAST_CELLS]
            if not entries:
                continue
            meet = entries[int(rng.integers(len(entries)))] if case == "cable_wall" else entries[0]
            anomaly = {"type": "cable", "cells": [list(c) for c in cells]}
        start = _start_for(route, meet, cells, rng)
        if start is None:
            continue
        return Trial(grid.name, case, seed, anomaly, start, meet)
    raise ValueError(f"{grid.name}: no placement found for {case}")


def generate_trials(
    map_names: Sequence[str],
    cases: Sequence[str],
    trials: int,
    free_runs: int,
    seed: int,
    pose_noise_m: float = 0.0,
) -> list[Trial]:
    """Every trial of a bench run, deterministically from `seed`: `trials` per anomaly case and
    map, `free_runs` anomaly-free runs per map. Each trial's sim seed is drawn too."""
    out: list[Trial] = []
    for m, name in enumerate(map_names):
        grid = load_map(name)
        route = coverage_route(grid)
        for k, case in enumerate(cases):
            rng = np.random.default_rng([seed, m, k])
            count = free_runs if case == "none" else trials
            for _ in range(count):
                sim_seed = int(rng.integers(2**31))
                trial = make_trial(grid, route, case, rng, sim_seed)
                if pose_noise_m:
                    trial = Trial(**{**asdict(trial), "pose_noise_m": pose_noise_m})
                out.append(trial)
    return out


# -- scoring (pure) -----------------------------------------------------------------------------


def near(reported: Iterable[Cell], true: Iterable[Cell], tol: int = NEAR_CELLS) -> bool:
    """Whether some reported cell lies within `tol` cells (Chebyshev) of some true cell."""
    true = list(true)
    return any(chebyshev(a, b) <= tol for a in reported for b in true)


def cell_error(reported: Iterable[Cell], true: Iterable[Cell]) -> dict[str, float | int]:
    """True cells missed, reported cells extra, and the Hausdorff distance between the two sets
    (in cells, Euclidean between cell indices; inf when either is empty)."""
    rep = {tuple(c) for c in reported}
    tru = {tuple(c) for c in true}
    if rep and tru:
        a, b = np.array(sorted(rep), float), np.array(sorted(tru), float)
        d = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2))
        hausdorff = float(max(d.min(axis=1).max(), d.min(axis=0).max()))
    else:
        hausdorff = math.inf
    return {"missed": len(tru - rep), "extra": len(rep - tru), "hausdorff": round(hausdorff, 3)}


def is_correct(detection: dict, truth_cause: str, truth_cells: Iterable[Cell]) -> bool:
    return detection["cause"] == truth_cause and near(
        [tuple(c) for c in detection["cells"]], truth_cells
    )


def is_false_alarm(detection: dict, truth_cause: str | None, truth_cells, contacted: bool) -> bool:  # noqa: ANN001
    """A detection that is not the anomaly: any detection with no anomaly; otherwise anything
    but a correct one, except the robot really stranded on a threshold it touched."""
    if truth_cause is None:
        return True
    if is_correct(detection, truth_cause, truth_cells):
        return False
    return not (
        detection["cause"] == "high_centred" and truth_cause == "doorway_boundary" and contacted
    )


@dataclass
class CaseSummary:
    case: str
    trials: int = 0
    detected: int = 0
    before_contact: int = 0
    false_alarms: int = 0
    clearances: list[float] = field(default_factory=list)
    missed: list[int] = field(default_factory=list)
    extra: list[int] = field(default_factory=list)
    hausdorff: list[float] = field(default_factory=list)

    def to_dict(self) -> dict:
        def median(xs: list) -> float | None:
            return round(float(np.median(xs)), 3) if xs else None

        def mean(xs: list) -> float | None:
            return round(float(np.mean(xs)), 2) if xs else None

        anomaly = self.case != "none"
        return {
            "case": self.case,
            "trials": self.trials,
            "detected": self.detected if anomaly else None,
            "recall": round(self.detected / self.trials, 3) if anomaly and self.trials else None,
            "before_contact": (
                round(self.before_contact / self.trials, 3) if anomaly and self.trials else None
            ),
            "false_alarms": self.false_alarms,
            "false_alarms_per_run": round(self.false_alarms / self.trials, 3)
            if self.trials
            else None,
            "clearance_median_m": median(self.clearances),
            "clearance_min_m": round(min(self.clearances), 3) if self.clearances else None,
            "missed_mean": mean(self.missed),
            "extra_mean": mean(self.extra),
            "hausdorff_median": median(self.hausdorff),
            "hausdorff_max": round(max(self.hausdorff), 3) if self.hausdorff else None,
        }


def summarise(rows: Sequence[dict]) -> list[dict]:
    """Per case (in CASES order) and "overall" (its recall and before-contact over the anomaly
    trials, its false alarms per run over the anomaly-free runs)."""
    by_case: dict[str, CaseSummary] = {}
    overall = CaseSummary("overall")
    free = CaseSummary("none")
    for row in rows:
        summary = by_case.setdefault(row["case"], CaseSummary(row["case"]))
        targets = [summary] + ([overall] if row["case"] != "none" else [])
        for s in targets:
            s.trials += 1
            s.false_alarms += row["false_alarms"]
            if row["detected"]:
                s.detected += 1
                s.before_contact += bool(row["before_contact"])
                if row["clearance_m"] is not None:
                    s.clearances.append(row["clearance_m"])
                s.missed.append(row["cell_error"]["missed"])
                s.extra.append(row["cell_error"]["extra"])
                s.hausdorff.append(row["cell_error"]["hausdorff"])
        if row["case"] == "none":
            free.trials += 1
            free.false_alarms += row["false_alarms"]
    out = [by_case[c].to_dict() for c in CASES if c in by_case]
    total = overall.to_dict()
    total["false_alarms_anomaly_trials"] = total["false_alarms"]
    total["false_alarms"] = free.false_alarms
    total["false_alarms_per_run"] = (
        round(free.false_alarms / free.trials, 3) if free.trials else None
    )
    total["free_runs"] = free.trials
    return [*out, total]


# -- running a trial (MuJoCo) -------------------------------------------------------------------


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def body_clearance(sim, anomaly_id: int) -> float:  # noqa: ANN001
    """Gap (m) between the robot's body disc and the anomaly's footprint, true poses: a
    threshold's strip (half its base either side), a cable's polyline (half its diameter)."""
    pose = sim.true_pose()
    p = np.array([pose.x, pose.y])
    active = next(a for a in sim.anomalies() if a.id == anomaly_id)
    if active.strip is not None:
        a, b = (np.array(e) for e in active.strip.endpoints())
        return _segment_distance(p, a, b) - ROBOT_RADIUS_M - active.spec.base_m / 2
    v = np.asarray(active.vertices)[:, :2]
    d = min(_segment_distance(p, v[k], v[k + 1]) for k in range(len(v) - 1))
    return d - ROBOT_RADIUS_M - active.spec.diameter_m / 2


def true_cells(sim, grid: GridMap, anomaly_id: int) -> list[Cell]:  # noqa: ANN001
    active = next(a for a in sim.anomalies() if a.id == anomaly_id)
    if active.strip is not None:
        door = next(d for d in find_doorways(grid) if tuple(active.spec.cell) in d.cells)
        return sorted(door.cells)
    return sorted(cells_along(grid, active.vertices))


def run_trial(trial: Trial) -> dict:
    """Drive one trial in MuJoCo; the row the bench scores (see the module docstring)."""
    from app.pipeline.behaviour.executor import Executor
    from app.pipeline.behaviour.instructions import moves_to_instructions
    from app.pipeline.detection.bank import build_detectors
    from app.pipeline.detection.base import Observation
    from app.pipeline.planning.route_planners import path_finder, plan_route_with
    from app.pipeline.robot_io import Pose2D
    from app.runtime.run import STEPS_PER_TICK
    from app.sim.simulator import Simulator

    t0 = time.perf_counter()
    grid = load_map(trial.map)
    plan = plan_coverage(grid, grid.dock)
    route = [tuple(c) for c in plan.cells]
    s = trial.start_index or 0
    here, nxt = route[s], route[s + 1]
    yaw = math.atan2(-(nxt[0] - here[0]), nxt[1] - here[1])  # row 0 is the map's top
    x, y = grid.cell_to_world(here)
    sim = Simulator(
        grid,
        seed=trial.seed,
        start=Pose2D(x, y, yaw),
        pose_noise_m=trial.pose_noise_m,
        heading_noise_rad=trial.pose_noise_m * HEADING_PER_M,
    )
    anomaly_id = None
    truth_cause = None
    if trial.anomaly is not None:
        data = dict(trial.anomaly)
        kind = kind_of(data.pop("type"))
        cells = [data.pop("cell")] if "cell" in data else data.pop("cells")
        entry = AnomalyEntry.make(kind.name, cells, **data)
        anomaly_id = sim.add_anomaly(kind.sim_spec(entry, validate_on=grid))
        truth_cause = CAUSE_OF_TYPE[kind.name]
    executor = Executor(sim, grid, plan_route_with(grid), path_finder(grid))
    executor.start(moves_to_instructions(here, plan.moves[s:]))
    bank = build_detectors("detectors", grid=grid)
    contact_t: float | None = None
    hit: dict | None = None
    detections: list[dict] = []
    false_alarms = 0
    end_cursor = None if trial.meet_index is None else trial.meet_index - s + PAST_CELLS
    tick = 0
    while True:
        obs = Observation.read(
            sim, grid, tick=tick, planned_cells=executor.planned_cells(), sensing=True
        )
        for det in bank.run(obs):
            d = det.to_dict()
            row = {"cause": d["cause"], "cells": d["cells"], "sim_time": d["sim_time"]}
            truth = true_cells(sim, grid, anomaly_id) if anomaly_id is not None else []
            if hit is None and truth_cause and is_correct(row, truth_cause, truth):
                hit = {
                    **row,
                    "truth_cells": [list(c) for c in truth],
                    "clearance_m": round(body_clearance(sim, anomaly_id), 3),
                    "distance_ahead_m": d["evidence"].get("distance_ahead_m"),
                    "approach_deg": d["evidence"].get("approach_deg"),
                    "before_contact": contact_t is None,
                    "cell_error": cell_error([tuple(c) for c in d["cells"]], truth),
                }
            elif is_false_alarm(row, truth_cause, truth, contact_t is not None):
                false_alarms += 1
                detections.append(row)
        if hit is not None or executor.mode.value in ("finished", "failed"):
            break
        executor.tick()
        for _ in range(STEPS_PER_TICK // CONTACT_CHECK_STEPS):
            sim.step(CONTACT_CHECK_STEPS)
            if anomaly_id is not None and contact_t is None and sim.robot_contacts_with(anomaly_id):
                contact_t = sim.sim_time
        tick += 1
        if anomaly_id is not None and (
            sim.sim_time >= MAX_TRIAL_S
            or (contact_t is not None and sim.sim_time - contact_t >= AFTER_CONTACT_S)
            or (end_cursor is not None and executor.cursor >= end_cursor)
        ):
            break
    return {
        **asdict(trial),
        "detected": hit is not None,
        "before_contact": bool(hit and hit["before_contact"]),
        "contact_s": None if contact_t is None else round(contact_t, 3),
        "detection": hit,
        "clearance_m": hit["clearance_m"] if hit else None,
        "cell_error": hit["cell_error"] if hit else None,
        "false_alarms": false_alarms,
        "false_alarm_detections": detections,
        "sim_time_s": round(sim.sim_time, 2),
        "wall_time_s": round(time.perf_counter() - t0, 2),
    }


HEADING_PER_M = 1.0
"""Heading noise (rad) per metre of position noise when `--pose-noise` is given: 0.05 m with
0.05 rad (2.9 degrees), about what a lidar localiser's position and heading errors pair as."""


# -- output -------------------------------------------------------------------------------------


def print_table(summary: Sequence[dict]) -> None:
    print(
        f"{'case':15s} {'n':>4s} {'recall':>7s} {'before':>7s} {'FA':>3s} {'FA/run':>6s} "
        f"{'clear med':>9s} {'clear min':>9s} {'missed':>6s} {'extra':>6s} {'haus med':>8s} "
        f"{'haus max':>8s}"
    )
    for s in summary:
        print(
            f"{s['case']:15s} {s['trials']:4d} {_pct(s['recall'])} {_pct(s['before_contact'])} "
            f"{s['false_alarms']:3d} {_num(s['false_alarms_per_run'], 6, 3)} "
            f"{_num(s['clearance_median_m'], 9, 3)} {_num(s['clearance_min_m'], 9, 3)} "
            f"{_num(s['missed_mean'], 6, 2)} {_num(s['extra_mean'], 6, 2)} "
            f"{_num(s['hausdorff_median'], 8, 2)} {_num(s['hausdorff_max'], 8, 2)}"
        )
    total = summary[-1]
    if total["case"] == "overall":
        print(
            f"overall: recall {_pct(total['recall']).strip()} (target >= 95 %), "
            f"{total['false_alarms']} false alarms in {total['free_runs']} anomaly-free runs "
            f"(target <= 0.05 per run), {total['false_alarms_anomaly_trials']} in anomaly trials, "
            f"before contact {_pct(total['before_contact']).strip()} (target >= 90 %)"
        )


def _pct(v: float | None) -> str:
    return f"{'-':>7s}" if v is None else f"{100 * v:6.1f}%"


def _num(v: float | None, width: int, digits: int) -> str:
    return f"{'-':>{width}s}" if v is None else f"{v:{width}.{digits}f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=8, help="trials per anomaly case and map")
    parser.add_argument("--free-runs", type=int, default=1, help="anomaly-free runs per map")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--maps", nargs="*", default=None)
    parser.add_argument("--cases", nargs="*", default=list(CASES), choices=CASES)
    parser.add_argument("--pose-noise", type=float, default=0.0, help="pose noise std, metres")
    parser.add_argument("--jobs", type=int, default=2, help="parallel trials (processes)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    trials = generate_trials(
        args.maps or bundled_map_names(),
        args.cases,
        args.trials,
        args.free_runs,
        args.seed,
        args.pose_noise,
    )
    t0 = time.perf_counter()
    # Long anomaly-free runs first, so the pool is not left waiting on one at the end.
    order = sorted(range(len(trials)), key=lambda i: trials[i].case != "none")
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        done = list(pool.map(run_trial, [trials[i] for i in order]))
    rows: list[dict] = [{}] * len(trials)
    for i, row in zip(order, done, strict=True):
        rows[i] = row
    summary = summarise(rows)
    print_table(summary)
    misses = [r for r in rows if r["case"] != "none" and not r["before_contact"]]
    for r in misses:
        what = "late" if r["detected"] else "missed"
        print(
            f"  {what}: {r['map']} {r['case']} seed {r['seed']} {json.dumps(r['anomaly'])} "
            f"start {r['start_index']} contact {r['contact_s']} s"
        )
    for r in rows:
        for d in r["false_alarm_detections"]:
            print(f"  false alarm: {r['map']} {r['case']} seed {r['seed']}: {json.dumps(d)}")
    print(f"{len(rows)} trials, {time.perf_counter() - t0:.0f} s wall")
    if args.json:
        print(json.dumps({"results": rows, "summary": summary}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
