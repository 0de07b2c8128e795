"""Which of the data folder's files the Results view may name (no server)."""

from __future__ import annotations

import json

import pytest

from app.eval.catalog import EvaluationNotFound, evaluation_file, list_evaluations


def test_only_the_runners_files_inside_an_evaluation_can_be_named(tmp_path):
    (tmp_path / "eval-a" / "runs").mkdir(parents=True)
    (tmp_path / "eval-a" / "results.json").write_text(json.dumps([{"success": True}]))
    (tmp_path / "eval-a" / "runs" / "x.png").write_bytes(b"png")
    (tmp_path / "runs.sqlite3").write_bytes(b"history")
    (tmp_path / "other").mkdir()
    assert evaluation_file(tmp_path, "eval-a", "runs/x.png").read_bytes() == b"png"
    for name, rel in [
        ("eval-a", "runs/../results.json"),
        ("eval-a", "../runs.sqlite3"),
        ("eval-a", "runs/y.png"),
        ("eval-a", "/etc/passwd"),
        ("..", "results.json"),
        ("other", "results.json"),
        ("eval-a/runs", "x.png"),
    ]:
        with pytest.raises(EvaluationNotFound):
            evaluation_file(tmp_path, name, rel)
    listed = list_evaluations(tmp_path)
    assert [e["name"] for e in listed] == ["eval-a"] and listed[0]["succeeded"] == 1
    assert list_evaluations(tmp_path / "missing") == []
