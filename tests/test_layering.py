"""Import layering: the robot's brain and the anomaly kinds load without the simulator, the
server or the viewer.

Each check runs in a fresh interpreter, because this test process has long since imported
mujoco, fastapi and viser for other tests.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

FORBIDDEN = ("mujoco", "fastapi", "viser")
"""Top-level packages the pipeline, the anomaly kinds, scenarios, the map and the geometry must
not load."""

IMPORT_EVERY_PIPELINE_MODULE = f"""
import importlib, json, pkgutil, sys

forbidden = {FORBIDDEN!r}


def loaded():
    return {{k.split(".")[0] for k in sys.modules}} & set(forbidden)


pulled_in = {{}}
for name in ["app.maps", "app.geometry", "app.pipeline", "app.anomalies", "app.scenario"]:
    before = loaded()
    importlib.import_module(name)
    if loaded() - before:
        pulled_in[name] = sorted(loaded() - before)

# walk_packages imports every subpackage to look inside it, so it may load one itself.
names = []
for package in ("app.pipeline", "app.anomalies"):
    before = loaded()
    path = sys.modules[package].__path__
    names += sorted(m.name for m in pkgutil.walk_packages(path, package + "."))
    if loaded() - before:
        pulled_in[f"(a subpackage of {{package}}, while walking)"] = sorted(loaded() - before)
for name in names:
    before = loaded()
    importlib.import_module(name)
    if loaded() - before:
        pulled_in[name] = sorted(loaded() - before)
print(json.dumps({{"modules": names, "loaded": sorted(loaded()), "pulled_in": pulled_in}}))
"""


def _run(code: str) -> Any:
    """The JSON a fresh interpreter prints last after running `code` from the repo root."""
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_pipeline_anomalies_maps_and_geometry_import_no_sim_server_or_viewer():
    result = _run(IMPORT_EVERY_PIPELINE_MODULE)
    # The walk found the pipeline (an empty walk would pass vacuously).
    assert {
        "app.pipeline.behaviour.executor",
        "app.pipeline.detection.bank",
        "app.pipeline.recovery.controller",
        "app.pipeline.planning.coverage",
        "app.anomalies.cable",
        "app.anomalies.doorway",
    } <= set(result["modules"])
    assert result["loaded"] == [], result["pulled_in"]  # who loaded which forbidden package


def test_geometry_imports_nothing_from_app():
    code = (
        "import json, sys; import app.geometry; "
        "print(json.dumps(sorted(k for k in sys.modules if k.split('.')[0] == 'app')))"
    )
    assert _run(code) == ["app", "app.geometry"]
