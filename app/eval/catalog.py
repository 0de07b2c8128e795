"""The evaluations in a data folder, for the dashboard's Results view.

An evaluation is a folder directly inside the data folder that holds a results.json (what
`python -m app eval` writes there by default). Clients name an evaluation by its folder name
and a file by one of the few relative paths the runner writes; nothing else in the data folder
(the run store, other files) can be named, and no name can climb out of it.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
FILES = re.compile(
    r"(tables\.md|results\.json|results\.csv|summary\.png"
    r"|runs/[A-Za-z0-9][A-Za-z0-9._-]{0,150}\.png|scenarios/[A-Za-z0-9][A-Za-z0-9._-]{0,150}\.json)"
)
"""The files of an evaluation a client may read."""
MEDIA_TYPES = {
    ".md": "text/markdown; charset=utf-8",
    ".json": "application/json",
    ".csv": "text/csv; charset=utf-8",
    ".png": "image/png",
}


class EvaluationNotFound(LookupError):
    """No such evaluation, or no such file in it; the message names which."""


def evaluation_dir(data_dir: Path, name: str) -> Path:
    if not NAME.fullmatch(name) or ".." in name:
        raise EvaluationNotFound(f"no evaluation named {name[:40]!r}")
    folder = data_dir / name
    if not (folder / "results.json").is_file() or folder.resolve().parent != data_dir.resolve():
        raise EvaluationNotFound(f"no evaluation named {name!r}")
    return folder


def evaluation_file(data_dir: Path, name: str, relative: str) -> Path:
    """An evaluation's file a client may read (EvaluationNotFound otherwise)."""
    folder = evaluation_dir(data_dir, name)
    if not FILES.fullmatch(relative) or ".." in relative:
        raise EvaluationNotFound(f"no file {relative[:60]!r} in an evaluation")
    path = folder / relative
    if not path.is_file() or folder.resolve() not in path.resolve().parents:
        raise EvaluationNotFound(f"evaluation {name!r} has no file {relative!r}")
    return path


def evaluation_rows(data_dir: Path, name: str) -> list[dict[str, Any]]:
    rows = json.loads((evaluation_dir(data_dir, name) / "results.json").read_text())
    return rows if isinstance(rows, list) else []


def list_evaluations(data_dir: Path) -> list[dict[str, Any]]:
    """Every evaluation in the data folder, newest first: name, when written, runs, how many
    succeeded, the maps and the detection modes."""
    found = []
    if not data_dir.is_dir():
        return found
    for folder in data_dir.iterdir():
        if not NAME.fullmatch(folder.name) or not (folder / "results.json").is_file():
            continue
        try:
            rows = evaluation_rows(data_dir, folder.name)
        except (ValueError, OSError, EvaluationNotFound):
            continue  # being written, or not ours
        found.append(
            {
                "name": folder.name,
                "modified": (folder / "results.json").stat().st_mtime,
                "runs": len(rows),
                "succeeded": sum(bool(r.get("success")) for r in rows),
                "maps": sorted({str(r.get("map")) for r in rows}),
                "detections": sorted({str(r.get("detection")) for r in rows}),
                "has_tables": (folder / "tables.md").is_file(),
                "has_summary": (folder / "summary.png").is_file(),
            }
        )
    return sorted(found, key=lambda e: -e["modified"])
