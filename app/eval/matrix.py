"""The dissertation's experiment matrix: which runs one map and detection mode gets.

Chapter 5: the pipeline off with no anomaly, the wheels off the ground (a flip), a doorway
threshold, a cable and all three; the pipeline on without replanning with the same five; the
pipeline on with replanning for the recoveries that leave the route (doorway and cable) and its
own no-anomaly baseline. Thirteen runs, plus two (off and on) for each extra case: an anomaly
kind beyond the dissertation's (a box, a cliff). Pure: cases and scenario dicts, no simulator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from app.eval.placement import MapPlacements

MODES = ("off", "on", "replan")
"""off: pipeline off; on: pipeline on without replanning; replan: pipeline on with replanning."""
ANOMALIES = ("none", "flip", "doorway", "cable", "mixture")
MATRIX: dict[str, tuple[str, ...]] = {
    "off": ANOMALIES,
    "on": ANOMALIES,
    "replan": ("none", "doorway", "cable"),
}
"""The anomalies each mode is run with (Tables 6.1, 6.2 and 6.3)."""
DETECTIONS = ("oracle", "detectors")
EXTRA_MODES = ("off", "on")
"""What an extra case (`--extra-cases`) is run with: the pipeline off, to show the failure, and
on, to show the recovery."""


def extra_cases() -> tuple[str, ...]:
    """The anomaly kinds beyond the dissertation's that an evaluation may add as cases: every
    registered kind the server can place on the route by itself, but the matrix's own."""
    from app.anomalies import ANOMALY_KINDS

    own = {"doorway", "cable", "flip"}
    return tuple(n for n, k in ANOMALY_KINDS.items() if k.auto_place and n not in own)


@dataclass(frozen=True)
class Case:
    """One row of the matrix."""

    map: str
    """A bundled map name or a map file path, as the scenario names it."""
    mode: str
    detection: str
    anomaly: str
    seed: int = 0
    repeat: int = 0
    """Which of `--repeat K` seeds (0-based)."""

    @property
    def is_placement_run(self) -> bool:
        """The no-anomaly run with the pipeline off: its path places the anomalies."""
        return self.mode == "off" and self.anomaly == "none"

    @property
    def key(self) -> tuple[str, str, str, str, int]:
        return (self.map, self.mode, self.detection, self.anomaly, self.repeat)

    def file_stem(self) -> str:
        name = map_label(self.map)
        suffix = f"-r{self.repeat}" if self.repeat else ""
        return f"{name}-{self.detection}-{self.mode}-{self.anomaly}{suffix}"


def map_label(map_ref: str) -> str:
    """A short name for a map reference: the bundled name, or the folder of a map file."""
    path = Path(map_ref)
    if path.suffix.lower() in (".yaml", ".yml", ".txt"):
        return path.parent.name if path.stem == "map" else path.stem
    return path.name


def build_matrix(
    maps: list[str],
    detections: list[str],
    *,
    repeat: int = 1,
    seed: int = 0,
    extras: Sequence[str] = (),
) -> list[Case]:
    """Every case, placement runs first within each map, seeds `seed .. seed + repeat - 1`;
    each of `extras` (anomaly kinds of `extra_cases()`) adds a case per `EXTRA_MODES`."""
    unknown = [e for e in extras if e not in extra_cases()]
    if unknown:
        raise ValueError(f"unknown extra case {unknown[0]!r} (known: {', '.join(extra_cases())})")
    cases = []
    for map_ref in maps:
        for k in range(repeat):
            for detection in detections:
                for mode in MODES:
                    anomalies = MATRIX[mode] + (tuple(extras) if mode in EXTRA_MODES else ())
                    for anomaly in dict.fromkeys(anomalies):
                        cases.append(Case(map_ref, mode, detection, anomaly, seed + k, k))
    return sorted(cases, key=lambda c: (maps.index(c.map), c.repeat, not c.is_placement_run))


def scenario_for(case: Case, anomalies: list[dict], description: str = "") -> dict:
    """The scenario file of a case: any row re-runs with `python -m app run --scenario`."""
    scenario = {
        "map": case.map,
        "seed": case.seed,
        "pipeline": case.mode != "off",
        "replan": case.mode == "replan",
        "detection": case.detection,
        "anomalies": anomalies,
        "name": case.file_stem(),
    }
    if description:
        scenario["description"] = description
    return scenario


def case_anomalies(case: Case, placements: MapPlacements | None) -> tuple[list[dict] | None, str]:
    """The case's anomalies and why they are where they are; None when one could not be
    placed (the row then fails with that reason instead of running)."""
    if case.anomaly == "none":
        return [], ""
    if placements is None:
        return None, "no placement: the no-anomaly run left no path"
    anomalies = placements.for_anomaly(case.anomaly)
    if anomalies is None:
        return None, "no placement: " + "; ".join(placements.missing)
    return anomalies, placements.reasons(case.anomaly)
