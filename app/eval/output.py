"""The evaluation's files: results.json, results.csv and tables.md in the output folder.

Each is written to a temporary file and renamed over the old one, so a reader (or Ctrl-C)
never sees half a file.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any

from app.eval.metrics import COLUMNS


def write_json(path: Path, value: Any) -> None:
    _replace(path, json.dumps(value, indent=2) + "\n")


def results_csv(rows: list[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in COLUMNS})
    return buffer.getvalue()


def write_results(out_dir: Path, rows: list[dict[str, Any]], *, tables: bool = True) -> None:
    """results.json (every column, in `COLUMNS` order first) and results.csv; with `tables`,
    tables.md too."""
    ordered = [
        {**{k: row.get(k) for k in COLUMNS}, **{k: v for k, v in row.items() if k not in COLUMNS}}
        for row in rows
    ]
    write_json(out_dir / "results.json", ordered)
    _replace(out_dir / "results.csv", results_csv(rows))
    if tables:
        from app.eval.tables import render_tables

        _replace(out_dir / "tables.md", render_tables(rows))


def _replace(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
