"""`python -m app plan`: the JSON contract, the PNG, and the errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from app.__main__ import main

KEYS = {
    "map", "planner", "cell_size_m", "rows", "cols", "reachable_cells", "unreachable_cells",
    "moves", "overlap", "turns", "coverage", "returns_to_dock", "plan_ms", "dock", "path", "grid",
}  # fmt: skip


def test_plan_json_contract(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "custom_house", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(out) == KEYS
    assert out["map"] == "custom_house" and out["cell_size_m"] == pytest.approx(0.35)
    assert out["coverage"] == 1.0 and out["returns_to_dock"] is True
    assert out["path"][0] == out["dock"] == out["path"][-1]
    assert out["moves"] == len(out["path"]) - 1
    assert out["overlap"] == pytest.approx(out["moves"] / (out["reachable_cells"] - 1), abs=1e-4)
    assert len(out["grid"]) == out["rows"] and all(len(r) == out["cols"] for r in out["grid"])
    reachable = {
        (r, c) for r, row in enumerate(out["grid"]) for c, ch in enumerate(row) if ch == "."
    }
    assert len(reachable) == out["reachable_cells"]
    assert {tuple(c) for c in out["path"]} == reachable
    for (r0, c0), (r1, c1) in zip(out["path"], out["path"][1:], strict=False):
        assert abs(r0 - r1) + abs(c0 - c1) == 1


def test_plan_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "plan.png"
    args = ["plan", "small_house", "--planner", "dissertation", "--cell-size", "0.45"]
    assert main([*args, "--png", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["planner"] == "dissertation" and out["cell_size_m"] == pytest.approx(0.45)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # --dock moves the start: the path begins and ends at that cell.
    text = tmp_path / "g.txt"
    text.write_text("#####\n#D..#\n#...#\n#####\n")
    assert main(["plan", str(text), "--dock", "1.2,0.5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["dock"] == [2, 3] and out["path"][0] == [2, 3]


def test_plan_human_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan"]) == 0
    text = capsys.readouterr().out
    assert "map custom_house" in text and "overlap" in text and "returns to dock: yes" in text


def test_unknown_map_exits_2_listing_bundled_maps() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "app", "plan", "atlantis"], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "custom_house" in proc.stderr and "small_house" in proc.stderr
    assert "bookstore" in proc.stderr


def test_bad_dock_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "custom_house", "--dock", "0.5,0.5"]) == 2
    assert "--dock (0.5, 0.5) is inside an obstacle" in capsys.readouterr().err
    assert main(["plan", "custom_house", "--dock=-1,3"]) == 2
    assert "outside the map" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["plan", "custom_house", "--dock", "nowhere"])
    assert info.value.code == 2
    with pytest.raises(SystemExit):
        main(["plan", "custom_house", "--planner", "teleport"])
