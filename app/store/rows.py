"""A run's row: the columns callers may set and their conversion to and from SQLite."""

from __future__ import annotations

import json
import math
import sqlite3
from typing import Any

RUN_FIELDS = (
    "number", "id", "map", "map_name", "seed", "pipeline", "replan", "planner", "speed", "state",
    "detail", "started_at", "ended_at", "sim_time", "coverage", "recoveries", "interventions",
    "events_dropped", "scenario", "result",
)  # fmt: skip
"""The columns of a run's row callers may set (`updated_at` is the store's own)."""
_JSON = ("speed", "scenario", "result")
_BOOL = ("pipeline", "replan")


def _checked(fields: dict[str, Any]) -> dict[str, Any]:
    unknown = set(fields) - set(RUN_FIELDS)
    if unknown:
        raise ValueError(f"unknown run columns: {', '.join(sorted(unknown))}")
    return dict(fields)


def _column(name: str, value: Any) -> Any:
    if name in _JSON:
        return None if value is None and name == "result" else _dumps(value)
    if name in _BOOL:
        return int(bool(value))
    return value


def _dumps(value: Any) -> str:
    try:
        return json.dumps(value, separators=(",", ":"), allow_nan=False, default=str)
    except ValueError:  # NaN or infinity somewhere: strict JSON has no word for them
        return json.dumps(_finite(value), separators=(",", ":"), allow_nan=False, default=str)


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def _run_dict(row: sqlite3.Row) -> dict[str, Any]:
    out = dict(row)
    for name in _JSON:
        if out.get(name) is not None:
            out[name] = json.loads(out[name])
    for name in _BOOL:
        out[name] = bool(out[name])
    return out
