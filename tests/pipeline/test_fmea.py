"""FMEA table: the bundled rows load (the original seven, then high_centred); every kind of bad
input is an error naming the row."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from app.pipeline.behaviour.recovery_trees import known_tree_names
from app.pipeline.detection.base import Cause, CustomCause, parse_cause
from app.pipeline.recovery.fmea import (
    FmeaError,
    FmeaTable,
    RowChange,
    SeverityKind,
    SeverityLevel,
    SolutionKind,
    changes,
    load_fmea,
    patch_row,
)

FMEA_JSON = Path(__file__).resolve().parents[2] / "fmea.json"
TREES = known_tree_names()


def _bundled() -> dict:
    return json.loads(FMEA_JSON.read_text())


def test_bundled_table_has_the_seven_causes_of_the_original_high_centred_and_no_progress():
    table = load_fmea(FMEA_JSON, known_trees=TREES)
    assert [row.cause for row in table] == [
        Cause.DOORWAY_BOUNDARY,
        Cause.CABLE,
        Cause.WHEELS_OFF_GROUND,
        Cause.SHEAR_CLIFF,
        Cause.SMALL_SURFACE_CHANGE,
        Cause.WHEEL_SLIPPAGE,
        Cause.SEMI_STATIC_OBJECT,
        Cause.HIGH_CENTRED,
        Cause.NO_PROGRESS,
    ]
    doorway = table.lookup("doorway_boundary")
    assert doorway is not None and doorway.solution.tree == "perpendicular_alignment_to_doorway"
    cable = table.lookup(Cause.CABLE)
    assert cable is not None and cable.solution.name == "move_cable"
    flip = table.lookup(Cause.WHEELS_OFF_GROUND)
    assert flip is not None
    assert flip.solution.kind is SolutionKind.MANUAL
    assert flip.solution.message == "Place robot upright"
    assert flip.solution.name == "manual"
    assert flip.severity.kind is SeverityKind.PERMANENT
    assert flip.severity.level is SeverityLevel.ERROR
    # Stranded on its belly is not a flip: its own tree, never the upright request.
    stranded = table.lookup(Cause.HIGH_CENTRED)
    assert stranded is not None and stranded.solution.kind is SolutionKind.BT
    assert stranded.solution.tree == "back_off_and_cross_perpendicularly"
    assert stranded.affected_subsystem == "drive issue"
    assert stranded.severity.kind is SeverityKind.TRANSIENT
    assert stranded.severity.level is SeverityLevel.ERROR
    slippage = table.lookup(Cause.WHEEL_SLIPPAGE)
    assert slippage is not None and slippage.abnormal_skill == "check_progress"


def test_round_trip_through_to_dict():
    table = load_fmea(FMEA_JSON, known_trees=TREES)
    again = FmeaTable.from_dict(table.to_dict(), known_trees=TREES)
    assert again == table
    assert table.to_dict()["rows"] == _bundled()["rows"]


def test_unknown_tree_names_the_row():
    data = _bundled()
    data["rows"][1]["solution"]["tree"] = "wiggle_free"
    with pytest.raises(FmeaError, match=r"row 1 \(cable\).*unknown tree 'wiggle_free'"):
        FmeaTable.from_dict(data, known_trees=TREES)


def test_tree_names_are_checked_against_what_the_caller_knows():
    with pytest.raises(FmeaError, match=r"row 0 \(doorway_boundary\)"):
        FmeaTable.from_dict(_bundled(), known_trees={"move_cable"})


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["rows"][2].update(cause="Gremlins!"), r"row 2.*'cause'.*Gremlins!"),
        (lambda d: d["rows"][2].update(cause=""), r"row 2.*'cause' must be a non-empty"),
        (lambda d: d["rows"][3].pop("severity"), r"row 3 \(shear_cliff\): missing field"),
        (lambda d: d["rows"][0].update(colour="red"), r"row 0.*unknown field.*colour"),
        (lambda d: d["rows"][4]["severity"].update(level="fatal"), r"row 4.*severity.level"),
        (lambda d: d["rows"][5]["severity"].update(kind="sometimes"), r"row 5.*severity.kind"),
        (lambda d: d["rows"][6]["solution"].update(message=" "), r"row 6.*solution.message"),
        (lambda d: d["rows"][0]["solution"].update(kind="pray"), r"row 0.*solution.kind"),
        (lambda d: d["rows"][1]["solution"].pop("tree"), r"row 1.*solution.tree"),
        (lambda d: d["rows"][0].update(abnormal_skill=""), r"row 0.*abnormal_skill"),
        (lambda d: d["rows"].append(copy.deepcopy(d["rows"][0])), r"row 9.*already.*row 0"),
        (lambda d: d.update(rows={}), r"'rows' must be a list"),
        (lambda d: d.update(version=2), r"'version'"),
        (lambda d: d["rows"].__setitem__(2, "oops"), r"row 2: must be an object"),
    ],
)
def test_bad_tables_are_rejected_with_the_row_and_field(edit, message):
    data = _bundled()
    edit(data)
    with pytest.raises(FmeaError, match=message):
        FmeaTable.from_dict(data, known_trees=TREES)


def test_file_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.json"
    with pytest.raises(FmeaError, match="nope.json: cannot read"):
        load_fmea(missing, known_trees=TREES)
    broken = tmp_path / "broken.json"
    broken.write_text('{"rows": [')
    with pytest.raises(FmeaError, match="broken.json: not valid JSON"):
        load_fmea(broken, known_trees=TREES)


def test_lookup_of_a_cause_without_a_row_is_none():
    data = _bundled()
    data["rows"] = data["rows"][:2]
    table = FmeaTable.from_dict(data, known_trees=TREES)
    assert table.lookup(Cause.WHEELS_OFF_GROUND) is None
    assert table.trees() == {"perpendicular_alignment_to_doorway", "move_cable"}


def test_errors_carry_the_row_the_cause_and_the_field():
    data = _bundled()
    data["rows"][1]["solution"]["tree"] = "wiggle_free"
    with pytest.raises(FmeaError) as caught:
        FmeaTable.from_dict(data, known_trees=TREES)
    assert (caught.value.row, caught.value.cause, caught.value.field) == (
        1,
        "cable",
        "solution.tree",
    )
    data = _bundled()
    duplicate = len(data["rows"])
    data["rows"].append(copy.deepcopy(data["rows"][2]))
    with pytest.raises(FmeaError) as caught:
        FmeaTable.from_dict(data, known_trees=TREES)
    assert (caught.value.row, caught.value.cause, caught.value.field) == (
        duplicate,
        "wheels_off_ground",
        "cause",
    )


def test_a_cause_of_the_operators_own_is_a_row_like_any_other():
    data = _bundled()
    sock = copy.deepcopy(data["rows"][6])
    sock["cause"] = "sock_under_sofa"
    data["rows"].append(sock)
    table = FmeaTable.from_dict(data, known_trees=TREES)
    row = table.lookup("sock_under_sofa")
    assert row is not None and isinstance(row.cause, CustomCause)
    # One object per name, so the pipeline's identity checks between causes hold.
    assert row.cause is parse_cause("sock_under_sofa") and row.cause.value == "sock_under_sofa"
    assert parse_cause("cable") is Cause.CABLE
    assert table.to_dict()["rows"][-1] == sock
    for name in ("Sock", "sock under sofa", "_sock", "x" * 65):
        with pytest.raises(ValueError, match="not a cause name"):
            parse_cause(name)


def test_a_listed_row_with_the_other_kinds_key_null_is_accepted():
    data = _bundled()
    data["rows"][0]["solution"]["message"] = None
    data["rows"][2]["solution"]["tree"] = None
    assert FmeaTable.from_dict(data, known_trees=TREES) == load_fmea(FMEA_JSON, known_trees=TREES)


def test_patch_row_replaces_the_fields_it_gives_and_validates_the_table():
    table = load_fmea(FMEA_JSON, known_trees=TREES)
    manual = {"kind": "manual", "message": "Carry it down"}
    patched = patch_row(table, "shear_cliff", {"solution": manual}, known_trees=TREES)
    row = patched.lookup(Cause.SHEAR_CLIFF)
    assert row is not None and row.solution.to_dict() == manual
    assert row.severity == table.lookup(Cause.SHEAR_CLIFF).severity
    assert patched.index("shear_cliff") == table.index("shear_cliff") == 3
    assert table.lookup(Cause.SHEAR_CLIFF).solution.kind is SolutionKind.BT  # unchanged
    with pytest.raises(KeyError):
        patch_row(table, "lava", {"solution": manual}, known_trees=TREES)
    with pytest.raises(FmeaError, match=r"row 3 \(shear_cliff\).*unknown tree") as caught:
        patch_row(
            table, "shear_cliff", {"solution": {"kind": "bt", "tree": "x"}}, known_trees=TREES
        )
    assert caught.value.field == "solution.tree"
    with pytest.raises(FmeaError, match="cannot be changed") as caught:
        patch_row(table, "cable", {"cause": "rope"}, known_trees=TREES)
    assert caught.value.field == "cause"
    with pytest.raises(FmeaError, match="unknown field") as caught:
        patch_row(table, "cable", {"colour": "red"}, known_trees=TREES)
    assert caught.value.field == "colour"


def test_changes_between_two_tables_row_by_row():
    table = load_fmea(FMEA_JSON, known_trees=TREES)
    manual = {"kind": "manual", "message": "Carry it down"}
    edited = patch_row(table, "shear_cliff", {"solution": manual}, known_trees=TREES)
    data = edited.to_dict()
    sock = {**data["rows"][0], "cause": "sock_under_sofa"}
    data["rows"] = [sock, *reversed(data["rows"][1:])]  # doorway_boundary removed, rest moved
    new = FmeaTable.from_dict(data, known_trees=TREES)
    doorway = {"kind": "bt", "tree": "perpendicular_alignment_to_doorway"}
    assert changes(table, new) == [
        RowChange("sock_under_sofa", "added", tuple(sock), None, doorway),
        RowChange(
            "shear_cliff",
            "changed",
            ("solution",),
            {"kind": "bt", "tree": "retreat_and_navigate_around"},
            manual,
        ),
        RowChange("doorway_boundary", "removed", tuple(sock), doorway, None),
    ]
    assert changes(table, table) == []


def test_text_that_could_not_be_written_out_again_is_refused():
    data = _bundled()
    data["rows"][2]["solution"]["message"] = "Place robot \ud800upright"
    with pytest.raises(FmeaError, match=r"row 2.*solution.message"):
        FmeaTable.from_dict(data, known_trees=TREES)
