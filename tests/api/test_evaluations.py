"""The Results view's API: evaluations in the data folder, their files, a row run again live."""

from __future__ import annotations

import json
import time
from pathlib import Path

import httpx
import pytest

TEST_MAP = Path(__file__).parent / "two_rooms.txt"
PNG = b"\x89PNG\r\n\x1a\n" + b"\0" * 64
ROW = "two_rooms-oracle-on-doorway"


def write_evaluation(data_dir: Path, name: str = "eval-1") -> Path:
    folder = data_dir / name
    (folder / "runs").mkdir(parents=True)
    (folder / "scenarios").mkdir()
    scenario = {
        "map": str(TEST_MAP),
        "seed": 0,
        "pipeline": True,
        "replan": False,
        "anomalies": [{"type": "doorway", "cell": [3, 7]}],
        "name": ROW,
    }
    (folder / "scenarios" / f"{ROW}.json").write_text(json.dumps(scenario))
    (folder / "runs" / f"{ROW}.png").write_bytes(PNG)
    (folder / "summary.png").write_bytes(PNG)
    (folder / "tables.md").write_text("# Results\n")
    rows = [
        {"map": "two_rooms", "mode": "on", "anomaly": "doorway", "detection": "oracle",
         "success": True, "scenario": f"scenarios/{ROW}.json", "plot": f"runs/{ROW}.png"},
        {"map": "two_rooms", "mode": "off", "anomaly": "cable", "detection": "oracle",
         "success": False},
    ]  # fmt: skip
    (folder / "results.json").write_text(json.dumps(rows))
    return folder


@pytest.fixture
def results_server(tmp_path, serve, settings_for_tests):
    data_dir = tmp_path / "data"
    write_evaluation(data_dir)
    (data_dir / "not-an-eval").mkdir()
    with serve(settings_for_tests(data_dir=data_dir)) as base:
        yield base


def test_evaluations_are_listed_with_their_rows(results_server):
    with httpx.Client(base_url=results_server, timeout=30) as client:
        listed = client.get("/api/evaluations").json()
        assert [e["name"] for e in listed] == ["eval-1"]
        assert listed[0]["runs"] == 2 and listed[0]["succeeded"] == 1
        assert listed[0]["has_tables"] and listed[0]["has_summary"]
        detail = client.get("/api/evaluations/eval-1").json()
        assert [r["anomaly"] for r in detail["rows"]] == ["doorway", "cable"]
        assert client.get("/api/evaluations/nope").status_code == 404


def test_an_evaluations_files_are_served_and_nothing_else(results_server):
    with httpx.Client(base_url=results_server, timeout=30) as client:
        files = "/api/evaluations/eval-1/files"
        tables = client.get(f"{files}/tables.md")
        assert tables.status_code == 200 and tables.text == "# Results\n"
        assert tables.headers["content-type"].startswith("text/markdown")
        png = client.get(f"{files}/runs/{ROW}.png")
        assert png.status_code == 200 and png.headers["content-type"] == "image/png"
        assert client.get(f"{files}/scenarios/{ROW}.json").json()["name"] == ROW
        refused = (
            "runs.sqlite3",
            "../runs.sqlite3",
            "runs/x.png",
            "%2e%2e/%2e%2e/etc/passwd",
            "scenarios%2F..%2F..%2Fruns.sqlite3",
        )
        for path in refused:
            assert client.get(f"{files}/{path}").status_code == 404, path
        assert client.get("/api/evaluations/..%2F..%2Fetc/files/results.json").status_code == 404


def test_a_row_runs_again_live_with_its_anomalies(results_server):
    with httpx.Client(base_url=results_server, timeout=30) as client:
        started = client.post(f"/api/evaluations/eval-1/rows/{ROW}/run", json={"speed": 20})
        assert started.status_code == 201, started.text
        assert started.json()["pipeline"] is True and started.json()["replan"] is False
        deadline = time.monotonic() + 20
        while not (snap := client.get("/api/runs/current").json())["anomalies"]:
            assert time.monotonic() < deadline, "the row's threshold never appeared"
            time.sleep(0.05)
        assert [a["type"] for a in snap["anomalies"]] == ["doorway"]
        client.post("/api/runs/current/stop")
        assert client.post("/api/evaluations/eval-1/rows/nope/run").status_code == 404
        cross_site = client.post(
            f"/api/evaluations/eval-1/rows/{ROW}/run", headers={"Origin": "https://evil.example"}
        )
        assert cross_site.status_code == 403
