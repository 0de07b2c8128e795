"""Scenario files: what one reproducible run is (map, seed, switches, anomalies and when).

A scenario is JSON::

    {"map": "small_house", "seed": 0, "pipeline": true, "replan": true, "planner": null,
     "detection": "oracle", "auto_ack_s": 30, "max_sim_s": null,
     "pose_noise_m": 0, "heading_noise_rad": 0,
     "anomalies": [{"type": "doorway", "cell": [r, c], "height_m": 0.022, "at_s": null},
                   {"type": "cable", "cells": [[r, c], ...], "at_s": null},
                   {"type": "flip", "at_s": 120}]}

Anomalies without `at_s` are there from the start. Each anomaly's fields are its kind's (see
`app.anomalies.ANOMALY_KINDS`): the parser loops over the registry, so a new kind's scenario
fields need no change here.

`pose_noise_m` and `heading_noise_rad` (>= 0, default 0) are the stds of the localisation error
the simulator adds to the pose the pipeline reads (a slowly varying, seeded error per axis:
x and y in metres, heading in radians; docs/simulation.md); at 0 the pipeline reads the true
pose.

`Scenario.from_dict` is the pure parser; `load_scenario` reads a file; `check_against_map`
validates the cells against the map. Every error is one `ScenarioError` naming the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.anomalies import ANOMALY_KINDS, AnomalyEntry
from app.anomalies.base import optional_number, parse_cell
from app.jsonio import read_json
from app.maps import GridMap

DETECTION_MODES = ("oracle", "detectors")
"""oracle: detections come from the scenario's ground truth, as the dissertation's fake-detection
publisher; detectors: only the sensor-based detectors."""
_TOP_KEYS = {
    "map",
    "seed",
    "pipeline",
    "replan",
    "planner",
    "detection",
    "auto_ack_s",
    "max_sim_s",
    "pose_noise_m",
    "heading_noise_rad",
    "anomalies",
    "name",
    "description",
}


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names the file and the field."""


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario (see the module docstring for the JSON)."""

    map: str
    seed: int = 0
    pipeline: bool = True
    replan: bool = True
    planner: str | None = None
    detection: str = "oracle"
    auto_ack_s: float | None = 30.0
    max_sim_s: float | None = None
    pose_noise_m: float = 0.0
    heading_noise_rad: float = 0.0
    anomalies: tuple[AnomalyEntry, ...] = field(default=())
    name: str = ""

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "scenario") -> Scenario:
        """Parse and type-check a scenario dict (cells are checked against the map later)."""
        if not isinstance(data, dict):
            raise ScenarioError(f"{source}: a scenario must be a JSON object")
        unknown = sorted(set(data) - _TOP_KEYS)
        if unknown:
            raise ScenarioError(
                f"{source}: unknown field '{unknown[0]}' (known: {', '.join(sorted(_TOP_KEYS))})"
            )
        if "map" not in data:
            raise ScenarioError(f"{source}: missing field 'map'")
        map_name = data["map"]
        if not isinstance(map_name, str) or not map_name:
            raise ScenarioError(f"{source}: field 'map' must be a map name or path (a string)")
        seed = _int(data.get("seed", 0), source, "seed")
        pipeline = _bool(data.get("pipeline", True), source, "pipeline")
        replan = _bool(data.get("replan", True), source, "replan")
        planner = data.get("planner")
        if planner is not None and (not isinstance(planner, str) or not planner):
            raise ScenarioError(f"{source}: field 'planner' must be a planner name or null")
        detection = data.get("detection", "oracle")
        if detection not in DETECTION_MODES:
            raise ScenarioError(
                f"{source}: field 'detection' must be one of {', '.join(DETECTION_MODES)}, "
                f"got {detection!r}"
            )
        auto_ack = _optional_number(data.get("auto_ack_s", 30.0), source, "auto_ack_s")
        max_sim = _optional_number(data.get("max_sim_s"), source, "max_sim_s", positive=True)
        pose_noise = _non_negative(data.get("pose_noise_m", 0.0), source, "pose_noise_m")
        heading_noise = _non_negative(
            data.get("heading_noise_rad", 0.0), source, "heading_noise_rad"
        )
        raw = data.get("anomalies", [])
        if not isinstance(raw, list):
            raise ScenarioError(f"{source}: field 'anomalies' must be a list")
        anomalies = tuple(_anomaly(a, source, f"anomalies[{i}]") for i, a in enumerate(raw))
        name = data.get("name", "")
        if not isinstance(name, str):
            raise ScenarioError(f"{source}: field 'name' must be a string")
        return cls(
            map=map_name,
            seed=seed,
            pipeline=pipeline,
            replan=replan,
            planner=planner,
            detection=detection,
            auto_ack_s=auto_ack,
            max_sim_s=max_sim,
            pose_noise_m=pose_noise,
            heading_noise_rad=heading_noise,
            anomalies=anomalies,
            name=name,
        )

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "map": self.map,
            "seed": self.seed,
            "pipeline": self.pipeline,
            "replan": self.replan,
            "planner": self.planner,
            "detection": self.detection,
            "auto_ack_s": self.auto_ack_s,
            "max_sim_s": self.max_sim_s,
            "anomalies": [ANOMALY_KINDS[a.type].to_dict(a) for a in self.anomalies],
        }
        # Written only when set, so a noise-free scenario's dict is what it always was.
        if self.pose_noise_m:
            out["pose_noise_m"] = self.pose_noise_m
        if self.heading_noise_rad:
            out["heading_noise_rad"] = self.heading_noise_rad
        if self.name:
            out["name"] = self.name
        return out


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario JSON file. A relative map path is taken relative to the file."""
    path = Path(path)
    data = read_json(path, ScenarioError, "scenario file")
    scenario = Scenario.from_dict(data, source=str(path))
    map_ref = Path(scenario.map)
    if map_ref.suffix and not map_ref.is_absolute() and (path.parent / map_ref).exists():
        scenario = _replace_map(scenario, str(path.parent / map_ref))
    return scenario


def _replace_map(scenario: Scenario, map_name: str) -> Scenario:
    from dataclasses import replace

    return replace(scenario, map=map_name)


def check_against_map(scenario: Scenario, grid: GridMap, *, source: str = "scenario") -> None:
    """Check every anomaly's cells against the map (the simulator's own validation rules)."""
    for i, entry in enumerate(scenario.anomalies):
        kind = ANOMALY_KINDS[entry.type]
        try:
            kind.validate(grid, entry)
        except ValueError as exc:
            field_name = kind.cells_key or "type"
            raise ScenarioError(f"{source}: anomalies[{i}].{field_name}: {exc}") from None
    if scenario.planner is not None:
        from app.pipeline.planning.coverage import PLANNERS

        if scenario.planner not in PLANNERS:
            raise ScenarioError(
                f"{source}: field 'planner': unknown planner {scenario.planner!r} "
                f"(known: {', '.join(sorted(PLANNERS))})"
            )


# -- field parsers ----------------------------------------------------------------------------


def _int(value: Any, source: str, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"{source}: field '{name}' must be an integer, got {value!r}")
    return value


def _bool(value: Any, source: str, name: str) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(f"{source}: field '{name}' must be true or false, got {value!r}")
    return value


def _optional_number(value: Any, source: str, name: str, *, positive: bool = False) -> float | None:
    try:
        return optional_number(value, name, positive=positive)
    except ValueError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def _non_negative(value: Any, source: str, name: str) -> float:
    number = _optional_number(value, source, name)
    if number is None:
        raise ScenarioError(f"{source}: field '{name}' must be a number >= 0, got null")
    return number


def _anomaly(value: Any, source: str, where: str) -> AnomalyEntry:
    if not isinstance(value, dict):
        raise ScenarioError(f"{source}: field '{where}' must be an object")
    kind = ANOMALY_KINDS.get(value.get("type"))  # type: ignore[arg-type]
    if kind is None:
        raise ScenarioError(
            f"{source}: field '{where}.type' must be one of {', '.join(ANOMALY_KINDS)}, "
            f"got {value.get('type')!r}"
        )
    keys = {"type", "at_s", *kind.params, *([kind.cells_key] if kind.cells_key else [])}
    unknown = sorted(set(value) - keys)
    if unknown:
        raise ScenarioError(f"{source}: unknown field '{where}.{unknown[0]}' for a {kind.name}")
    at_s = _optional_number(value.get("at_s"), source, f"{where}.at_s")
    try:
        cells = _cells(kind.cells_key, value, where)
        params = kind.parse_params(value, where)
    except ValueError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    return AnomalyEntry.make(kind.name, cells, at_s=at_s, **params)


def _cells(key: str | None, value: dict[str, Any], where: str) -> list[tuple[int, int]]:
    if key is None:
        return []
    if key not in value:
        raise ValueError(f"missing field '{where}.{key}'")
    if key == "cell":
        return [parse_cell(value["cell"], f"{where}.cell")]
    cells = value[key]
    if not isinstance(cells, list) or not cells:
        raise ValueError(f"field '{where}.{key}' must be a list of [row, col]")
    return [parse_cell(c, f"{where}.{key}[{j}]") for j, c in enumerate(cells)]
