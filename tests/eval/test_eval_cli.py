"""`python -m app eval` end to end on a one-room map, a subset of the matrix (MuJoCo runs)."""

from __future__ import annotations

import csv
import importlib.util
import json

import pytest

from app.__main__ import main
from app.eval.metrics import COLUMNS
from app.scenario import load_scenario
from app.store import FILE_NAME, RunStore

ONE_ROOM = """
########
#......#
#......#
#.D....#
########
"""
SUBSET = "off:none,on:none,on:doorway"
"""Two runs, and a doorway row the map has no door for (a row with its reason, not a crash)."""


@pytest.fixture(scope="module")
def evaluation(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    map_path = root / "one_room.txt"
    map_path.write_text(ONE_ROOM)
    out = root / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("VACUUM_DATA_DIR", str(root / "data"))
        argv = ["eval", "--maps", str(map_path), "--out", str(out), "--jobs", "2", "--only", SUBSET]
        code = main(argv)
    return code, out, root / "data"


def test_every_row_is_written_with_the_issues_columns(evaluation):
    code, out, _ = evaluation
    assert code == 0
    rows = json.loads((out / "results.json").read_text())
    assert sorted((r["mode"], r["anomaly"]) for r in rows) == [
        ("off", "none"),
        ("on", "doorway"),
        ("on", "none"),
    ]
    for r in rows:
        assert set(COLUMNS) <= set(r)
    by = {(r["mode"], r["anomaly"]): r for r in rows}
    assert by[("off", "none")]["success"] and by[("off", "none")]["coverage"] == 1.0
    assert by[("on", "none")]["success"]
    door = by[("on", "doorway")]
    assert not door["success"] and "no doorway" in door["failure_reason"]
    with (out / "results.csv").open() as f:
        table = list(csv.DictReader(f))
    assert list(table[0]) == list(COLUMNS) and len(table) == 3


def test_each_run_has_a_scenario_file_that_reruns_and_a_png(evaluation):
    _, out, _ = evaluation
    rows = json.loads((out / "results.json").read_text())
    ran = [r for r in rows if r["sim_time_s"] is not None]
    assert len(ran) == 2
    for r in ran:
        scenario = load_scenario(out / r["scenario"])
        assert scenario.pipeline == (r["mode"] != "off")
        assert (out / r["plot"]).stat().st_size > 1000
    text = (out / "tables.md").read_text()
    assert "Table 6.1" in text and "Table 6.4" in text
    assert (out / "summary.png").stat().st_size > 1000


def test_the_runs_are_in_the_run_store(evaluation):
    _, _, data = evaluation
    store = RunStore(data / FILE_NAME)
    try:
        runs, total = store.list_runs(limit=10)
    finally:
        store.close()
    assert total == 2
    assert all(r["state"] == "docked" and r["result"]["eval"]["mode"] for r in runs)


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed")
def test_ray_and_process_backends_give_the_same_rows(tmp_path):
    map_path = tmp_path / "one_room.txt"
    map_path.write_text(ONE_ROOM)
    rows = {}
    for backend in ("process", "ray"):
        out = tmp_path / backend
        argv = ["eval", "--maps", str(map_path), "--out", str(out), "--jobs", "1",
                "--backend", backend, "--only", "off:none", "--no-store", "--no-plots"]  # fmt: skip
        assert main(argv) == 0
        rows[backend] = json.loads((out / "results.json").read_text())
    strip = ("wall_time_s", "real_time_factor")
    assert [{k: v for k, v in r.items() if k not in strip} for r in rows["process"]] == [
        {k: v for k, v in r.items() if k not in strip} for r in rows["ray"]
    ]


ROOM = """
##########
#........#
#........#
#........#
#.D......#
##########
"""


def test_an_extra_case_runs_with_the_pipeline_off_and_on_and_gets_its_table(tmp_path):
    map_path = tmp_path / "room.txt"
    map_path.write_text(ROOM)
    out = tmp_path / "out"
    argv = ["eval", "--maps", str(map_path), "--out", str(out), "--jobs", "2", "--no-store",
            "--no-plots", "--extra-cases", "cliff", "--only", "off:cliff,on:cliff"]  # fmt: skip
    assert main(argv) == 0
    rows = {r["mode"]: r for r in json.loads((out / "results.json").read_text()) if r["anomaly"]}
    off, on = rows["off"], rows["on"]
    assert off["anomaly"] == on["anomaly"] == "cliff"
    assert not off["success"] and off["failure_reason"] == "fell_off_cliff"
    assert on["success"] and on["cleanable_coverage"] == 1.0 and on["blocked_cells"] == 1
    scenario = load_scenario(out / on["scenario"])
    (cliff,) = scenario.anomalies
    assert cliff.type == "cliff" and scenario.pipeline
    tables = (out / "tables.md").read_text()
    assert "Beyond the dissertation" in tables and "fell_off_cliff" in tables


def test_an_unknown_extra_case_is_refused(tmp_path, capsys):
    argv = ["eval", "--maps", "custom_house", "--out", str(tmp_path), "--extra-cases", "lava"]
    assert main(argv) == 2
    assert "unknown extra case 'lava' (known: box, cliff" in capsys.readouterr().err
