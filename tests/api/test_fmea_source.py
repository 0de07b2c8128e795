"""One FMEA table: the file `VACUUM_FMEA_PATH` names is what the API lists and what runs use."""

from __future__ import annotations

import json
import time
from pathlib import Path

import httpx

from app.runtime import Run
from app.scenario import Scenario

ROOT = Path(__file__).resolve().parents[2]
MAP = str(Path(__file__).parent / "two_rooms.txt")
MESSAGE = "Lift the robot over the cliff edge"


def edited_table(tmp_path: Path) -> Path:
    """fmea.json with shear_cliff's solution switched to a manual message of our own."""
    data = json.loads((ROOT / "fmea.json").read_text())
    for row in data["rows"]:
        if row["cause"] == "shear_cliff":
            row["solution"] = {"kind": "manual", "message": MESSAGE}
    path = tmp_path / "fmea.json"
    path.write_text(json.dumps(data))
    return path


def test_a_headless_run_reads_the_table_the_environment_names(tmp_path, monkeypatch):
    monkeypatch.setenv("VACUUM_FMEA_PATH", str(edited_table(tmp_path)))
    run = Run(Scenario.from_dict({"map": MAP, "auto_ack_s": None}))
    assert run.fmea is not None and run.fmea.lookup("shear_cliff").solution.message == MESSAGE
    for _ in range(20):
        run.tick()
    run.submit("inject_detection", "shear_cliff", [[3, 3]])
    run.tick()
    (pending,) = run.snapshot.pending_interventions
    assert pending.message == MESSAGE


def test_the_api_lists_and_runs_with_the_table_of_its_settings(tmp_path, serve, settings_for_tests):
    settings = settings_for_tests(fmea_path=edited_table(tmp_path))
    with serve(settings) as base, httpx.Client(base_url=base, timeout=30) as client:
        rows = {r["cause"]: r for r in client.get("/api/fmea").json()}
        assert rows["shear_cliff"]["solution"] == {"kind": "manual", "message": MESSAGE,
                                                    "tree": None}  # fmt: skip
        assert client.post("/api/runs", json={"speed": 20}).status_code == 201
        detected = client.post("/api/runs/current/detections", json={"cause": "shear_cliff"})
        assert detected.status_code == 202, detected.text
        deadline = time.monotonic() + 20
        while not (pending := client.get("/api/runs/current").json()["pending_interventions"]):
            assert time.monotonic() < deadline, "no intervention raised"
            time.sleep(0.02)
        assert pending[0]["message"] == MESSAGE
