"""The FMEA table: which solution answers which failure cause.

The dissertation's detection node looked each detection up in an FMEA table (Table 4.2) of
abnormal skill, affected subsystem, cause and solution, where a solution is either a behaviour
tree to run (BT) or a message asking a person to intervene (MANUAL). `fmea.json` holds the seven
rows of the original table plus high_centred (stranded on a threshold: not a flip, so not the
flip's manual row); each also carries a Valetudo-style severity (kind transient or
permanent, level info, warning or error) so a client can present it the way vacuum apps do.

`FmeaTable.from_dict` is the pure parser and validator; `load_fmea` is its file wrapper. Tree
names are checked against the names the caller passes (`known_trees`), so the parser does not
import the tree registry. Every error is an `FmeaError` naming the row and the field. A row's
cause is a built-in `Cause` or a custom one (`CustomCause`: a lower-case identifier of the
operator's own, which only the fake-detection injector raises). `patch_row` and `changes` serve
the live edits of the API: one row changed by a partial row, and what changed between two
tables (the `fmea_changed` events).
"""

from __future__ import annotations

from collections.abc import Collection, Iterator, Mapping
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, TypeVar

from app.jsonio import read_json
from app.pipeline.detection.base import Cause, CustomCause, parse_cause
from app.quoting import QUOTE_LIMIT, quote

FMEA_VERSION = 1

_E = TypeVar("_E", bound=StrEnum)


class FmeaError(ValueError):
    """An FMEA table that cannot be used; the message names the file or row and the field.

    `row` (the index), `cause` and `field` (a dotted path inside the row, e.g.
    "solution.tree") say the same for a program, None where they do not apply.
    """

    def __init__(
        self,
        message: str,
        *,
        row: int | None = None,
        cause: str | None = None,
        field: str | None = None,
    ) -> None:
        super().__init__(message)
        self.row = row
        self.cause = cause
        self.field = field


class SolutionKind(StrEnum):
    """How a cause is answered."""

    BT = "bt"
    """Run the named behaviour tree with instructions from that solution's responder."""
    MANUAL = "manual"
    """Ask a person to intervene with the message; coverage resumes once it is acknowledged."""


class SeverityKind(StrEnum):
    """Valetudo's error kinds."""

    TRANSIENT = "transient"
    """The robot can get past it by itself (or with a recovery behaviour)."""
    PERMANENT = "permanent"
    """The robot cannot go on until someone fixes it."""


class SeverityLevel(StrEnum):
    """Valetudo's error levels, least severe first."""

    INFO = "info"
    WARNING = "warning"
    ERROR = "error"

    @property
    def rank(self) -> int:
        """0 for info .. 2 for error (the responder handles the most severe detection first)."""
        return list(SeverityLevel).index(self)


@dataclass(frozen=True)
class Solution:
    """A BT solution (`tree`) or a MANUAL one (`message`)."""

    kind: SolutionKind
    tree: str | None = None
    message: str | None = None

    @property
    def name(self) -> str:
        """The responder registry key: the tree name for BT, "manual" for MANUAL."""
        return self.tree if self.kind is SolutionKind.BT and self.tree else "manual"

    def to_dict(self) -> dict[str, str]:
        if self.kind is SolutionKind.BT:
            return {"kind": self.kind.value, "tree": str(self.tree)}
        return {"kind": self.kind.value, "message": str(self.message)}


@dataclass(frozen=True)
class Severity:
    kind: SeverityKind
    level: SeverityLevel

    def to_dict(self) -> dict[str, str]:
        return {"kind": self.kind.value, "level": self.level.value}


@dataclass(frozen=True)
class FmeaRow:
    """One failure mode: skill, subsystem, cause, solution, severity."""

    abnormal_skill: str
    affected_subsystem: str
    cause: Cause | CustomCause
    solution: Solution
    severity: Severity

    def to_dict(self) -> dict[str, Any]:
        return {
            "abnormal_skill": self.abnormal_skill,
            "affected_subsystem": self.affected_subsystem,
            "cause": self.cause.value,
            "solution": self.solution.to_dict(),
            "severity": self.severity.to_dict(),
        }


_ROW_KEYS = ("abnormal_skill", "affected_subsystem", "cause", "solution", "severity")


@dataclass(frozen=True)
class FmeaTable:
    """The validated table: at most one row per cause."""

    rows: tuple[FmeaRow, ...]

    def __iter__(self) -> Iterator[FmeaRow]:
        return iter(self.rows)

    def __len__(self) -> int:
        return len(self.rows)

    def index(self, cause: Cause | str) -> int | None:
        """The position of `cause`'s row, or None."""
        for i, row in enumerate(self.rows):
            if row.cause == cause:
                return i
        return None

    def lookup(self, cause: Cause | str) -> FmeaRow | None:
        """The row for `cause`, or None when the table has no answer for it."""
        for row in self.rows:
            if row.cause == cause:
                return row
        return None

    def trees(self) -> set[str]:
        """Tree names the table refers to."""
        return {r.solution.tree for r in self.rows if r.solution.tree is not None}

    def to_dict(self) -> dict[str, Any]:
        return {"version": FMEA_VERSION, "rows": [r.to_dict() for r in self.rows]}

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, known_trees: Collection[str], where: str = "fmea"
    ) -> FmeaTable:
        """Validate and build a table from its JSON form.

        `known_trees` are the behaviour trees the executor can run; a BT solution naming any
        other tree is an error naming the row. Raises FmeaError.
        """
        if not isinstance(data, Mapping):
            raise FmeaError(f"{where}: the table must be a JSON object with 'rows'")
        unknown = sorted(set(data) - {"version", "rows"})
        if unknown:
            raise FmeaError(
                f"{where}: unknown top-level field(s) {_names(unknown)}", field=unknown[0]
            )
        version = data.get("version", FMEA_VERSION)
        if version != FMEA_VERSION:
            raise FmeaError(
                f"{where}: field 'version' must be {FMEA_VERSION}, got {quote(version)}",
                field="version",
            )
        raw_rows = data.get("rows")
        if not isinstance(raw_rows, list):
            raise FmeaError(
                f"{where}: field 'rows' must be a list, got {type(raw_rows).__name__}",
                field="rows",
            )
        rows: list[FmeaRow] = []
        seen: dict[str, int] = {}
        for index, raw in enumerate(raw_rows):
            row = _parse_row(raw, index, known_trees, where)
            if row.cause.value in seen:
                raise FmeaError(
                    f"{where}: row {index} ({row.cause.value}): cause already answered by row "
                    f"{seen[row.cause.value]}",
                    row=index,
                    cause=row.cause.value,
                    field="cause",
                )
            seen[row.cause.value] = index
            rows.append(row)
        return cls(tuple(rows))


@dataclass(frozen=True)
class _Row:
    """Where a row error is: the message prefix and the row's index and cause."""

    prefix: str
    index: int
    cause: str | None = None

    def error(self, field_name: str | None, message: str) -> FmeaError:
        return FmeaError(
            f"{self.prefix}: {message}", row=self.index, cause=self.cause, field=field_name
        )


def _parse_row(raw: Any, index: int, known_trees: Collection[str], where: str) -> FmeaRow:
    at = _Row(f"{where}: row {index}", index)
    if not isinstance(raw, Mapping):
        raise at.error(None, f"must be an object, got {type(raw).__name__}")
    cause_text = raw.get("cause")
    if isinstance(cause_text, str):
        # The cause names the row in messages: a client's, so only its first characters.
        named = cause_text if len(cause_text) <= QUOTE_LIMIT else quote(cause_text)
        at = _Row(f"{at.prefix} ({named})", index, cause_text)
    missing = [k for k in _ROW_KEYS if k not in raw]
    if missing:
        raise at.error(missing[0], f"missing field(s) {missing}")
    extra = sorted(set(raw) - set(_ROW_KEYS))
    if extra:
        raise at.error(extra[0], f"unknown field(s) {_names(extra)}")
    for key in ("abnormal_skill", "affected_subsystem"):
        if not _is_text(raw[key]):
            raise at.error(key, f"field '{key}' must be a non-empty string")
    return FmeaRow(
        abnormal_skill=raw["abnormal_skill"],
        affected_subsystem=raw["affected_subsystem"],
        cause=_parse_cause(cause_text, at),
        solution=_parse_solution(raw["solution"], at, known_trees),
        severity=_parse_severity(raw["severity"], at),
    )


def _names(keys: list[str], most: int = 5) -> str:
    """Field names a client sent, as an error repeats them: a few, each cut short."""
    shown = ", ".join(quote(k) for k in keys[:most])
    return f"[{shown}{', ...' if len(keys) > most else ''}]"


def _is_text(value: Any) -> bool:
    """A non-empty string that can be written out again (JSON may carry a lone surrogate,
    which no UTF-8 answer or file can hold)."""
    if not isinstance(value, str) or not value.strip():
        return False
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _parse_cause(raw: Any, at: _Row) -> Cause | CustomCause:
    if not isinstance(raw, str) or not raw.strip():
        raise at.error("cause", "field 'cause' must be a non-empty string")
    try:
        return parse_cause(raw)
    except ValueError as exc:
        built_in = ", ".join(c.value for c in Cause)
        raise at.error(
            "cause", f"field 'cause': {exc}; the built-in causes are {built_in}"
        ) from None


def _parse_solution(raw: Any, at: _Row, known_trees: Collection[str]) -> Solution:
    if not isinstance(raw, Mapping):
        raise at.error("solution", "field 'solution' must be an object with 'kind'")
    kind = _enum(SolutionKind, raw.get("kind"), at, "solution.kind")
    # The API lists both keys, the other kind's as null: a listed row can be sent back as is.
    other = "message" if kind is SolutionKind.BT else "tree"
    raw = {k: v for k, v in raw.items() if not (k == other and v is None)}
    if kind is SolutionKind.BT:
        extra = sorted(set(raw) - {"kind", "tree"})
        tree = raw.get("tree")
        if extra:
            raise at.error(
                f"solution.{extra[0]}",
                f"field 'solution' of kind bt has unknown field(s) {_names(extra)}",
            )
        if not isinstance(tree, str) or not tree:
            raise at.error("solution.tree", "field 'solution.tree' must name a behaviour tree")
        if tree not in known_trees:
            known = ", ".join(sorted(known_trees)) or "none"
            raise at.error(
                "solution.tree",
                f"field 'solution.tree': unknown tree {quote(tree)} (known: {known})",
            )
        return Solution(kind, tree=tree)
    extra = sorted(set(raw) - {"kind", "message"})
    message = raw.get("message")
    if extra:
        raise at.error(
            f"solution.{extra[0]}",
            f"field 'solution' of kind manual has unknown field(s) {_names(extra)}",
        )
    if not _is_text(message):
        raise at.error("solution.message", "field 'solution.message' must be a non-empty string")
    return Solution(kind, message=message)


def _parse_severity(raw: Any, at: _Row) -> Severity:
    if not isinstance(raw, Mapping):
        raise at.error("severity", "field 'severity' must be an object with 'kind' and 'level'")
    extra = sorted(set(raw) - {"kind", "level"})
    if extra:
        raise at.error(
            f"severity.{extra[0]}", f"field 'severity' has unknown field(s) {_names(extra)}"
        )
    return Severity(
        kind=_enum(SeverityKind, raw.get("kind"), at, "severity.kind"),
        level=_enum(SeverityLevel, raw.get("level"), at, "severity.level"),
    )


def _enum(enum: type[_E], value: Any, at: _Row, field_name: str) -> _E:
    try:
        return enum(value)
    except ValueError:
        known = ", ".join(m.value for m in enum)
        raise at.error(
            field_name, f"field '{field_name}': {quote(value)} is not one of {known}"
        ) from None


def patch_row(
    table: FmeaTable,
    cause: str,
    patch: Mapping[str, Any],
    *,
    known_trees: Collection[str],
    where: str = "fmea",
) -> FmeaTable:
    """The table with `cause`'s row changed by `patch`, a partial row: each field it gives
    replaces the row's (a solution or a severity whole), and the whole table is validated
    again. Raises KeyError when the table has no row for `cause`, FmeaError otherwise (a
    patch that is not an object, that renames the cause, or a row that is then invalid)."""
    index = table.index(cause)
    if index is None:
        raise KeyError(cause)
    at = _Row(f"{where}: row {index} ({cause})", index, cause)
    if not isinstance(patch, Mapping):
        raise at.error(None, f"the change must be an object, got {type(patch).__name__}")
    extra = sorted(set(patch) - set(_ROW_KEYS))
    if extra:
        raise at.error(extra[0], f"unknown field(s) {_names(extra)}")
    if "cause" in patch and patch["cause"] != cause:
        raise at.error(
            "cause", "field 'cause' cannot be changed here: replace the table to rename a cause"
        )
    rows = [r.to_dict() for r in table.rows]
    rows[index] = {**rows[index], **patch}
    return FmeaTable.from_dict(
        {"version": FMEA_VERSION, "rows": rows}, known_trees=known_trees, where=where
    )


@dataclass(frozen=True)
class RowChange:
    """How one cause's row differs between two tables: `change` is "added", "removed" or
    "changed"; `fields` are the row fields that differ; the solutions are None where the row
    is missing."""

    cause: str
    change: str
    fields: tuple[str, ...]
    old_solution: dict[str, str] | None
    new_solution: dict[str, str] | None


def changes(old: FmeaTable, new: FmeaTable) -> list[RowChange]:
    """What differs between two tables, row by row (new rows in the new table's order, then
    the removed ones); a row that only moved is not a change."""
    before = {r.cause.value: r.to_dict() for r in old}
    after = {r.cause.value: r.to_dict() for r in new}
    out: list[RowChange] = []
    for cause, row in after.items():
        was = before.get(cause)
        if was is None:
            out.append(RowChange(cause, "added", _ROW_KEYS, None, row["solution"]))
        elif was != row:
            fields = tuple(k for k in _ROW_KEYS if was[k] != row[k])
            out.append(RowChange(cause, "changed", fields, was["solution"], row["solution"]))
    for cause, was in before.items():
        if cause not in after:
            out.append(RowChange(cause, "removed", _ROW_KEYS, was["solution"], None))
    return out


def load_fmea(path: Path | str, *, known_trees: Collection[str]) -> FmeaTable:
    """Read and validate an FMEA JSON file. Raises FmeaError naming the file."""
    path = Path(path)
    data = read_json(path, FmeaError, "the FMEA table")
    return FmeaTable.from_dict(data, known_trees=known_trees, where=str(path))
