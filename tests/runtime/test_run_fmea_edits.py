"""A run's FMEA table swapped live (the `set_fmea` command): the next detection uses it, each
change is an fmea_changed event, and a custom cause's BT solution runs its tree."""

from __future__ import annotations

from pathlib import Path

from app.pipeline.behaviour.recovery_trees import known_tree_names
from app.pipeline.recovery.fmea import FmeaTable, changes, load_fmea
from app.runtime import Run
from app.scenario import Scenario

ROOT = Path(__file__).resolve().parents[2]
MAP = str(ROOT / "tests" / "api" / "two_rooms.txt")
TREES = known_tree_names()
DOORWAY_TREE = "perpendicular_alignment_to_doorway"


def test_a_swapped_table_answers_the_next_detection_and_a_custom_cause_runs_its_tree():
    bundled = load_fmea(ROOT / "fmea.json", known_trees=TREES)
    data = bundled.to_dict()
    data["rows"].append(
        {
            "abnormal_skill": "navigate",
            "affected_subsystem": "environment issue",
            "cause": "rug_tassels",
            "solution": {"kind": "bt", "tree": DOORWAY_TREE},
            "severity": {"kind": "transient", "level": "warning"},
        }
    )
    edited = FmeaTable.from_dict(data, known_trees=TREES)
    run = Run(Scenario.from_dict({"map": MAP, "auto_ack_s": None}), fmea=bundled)
    for _ in range(10):
        run.tick()
    refused = run.submit("inject_detection", "rug_tassels", [[3, 4]])
    run.tick()
    assert isinstance(refused.exception(), ValueError)  # not in the table yet

    swapped = run.submit("set_fmea", edited, tuple(changes(bundled, edited)))
    fired = run.submit("inject_detection", "rug_tassels", [[3, 4]])
    run.tick()
    assert swapped.result() == 1 and fired.exception() is None
    assert run.fmea is edited and run.recovery is not None and run.recovery.fmea is edited
    (changed,) = run.bus.history("fmea_changed")
    assert (changed.cause, changed.change, changed.new_solution) == (
        "rug_tassels",
        "added",
        {"kind": "bt", "tree": DOORWAY_TREE},
    )
    run.tick()
    (detected,) = [d for d in run.detections if d["cause"] == "rug_tassels"]
    assert detected["source"] == "injected"
    assert detected["fmea_row"] == {"cause": "rug_tassels", "solution": changed.new_solution}
    (record,) = run.recoveries
    assert record["cause"] == "rug_tassels" and record["solution"] == changed.new_solution
    assert record["tree"] == DOORWAY_TREE
    (match,) = run.bus.history("fmea_match")
    assert (match.cause, match.solution) == ("rug_tassels", DOORWAY_TREE)
