"""The FMEA table: which solution answers which failure cause.

The dissertation's detection node looked each detection up in an FMEA table (Table 4.2) of
abnormal skill, affected subsystem, cause and solution, where a solution is either a behaviour
tree to run (BT) or a message asking a person to intervene (MANUAL). `fmea.json` holds the seven
rows of the original table plus high_centred (stranded on a threshold: not a flip, so not the
flip's manual row); each also carries a Valetudo-style severity (kind transient or
permanent, level info, warning or error) so a client can present it the way vacuum apps do.

`FmeaTable.from_dict` is the pure parser and validator; `load_fmea` is its file wrapper. Tree
names are checked against the names the caller passes (`known_trees`), so the parser does not
import the tree registry. Every error is an `FmeaError` naming the row and the field.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator, Mapping
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, TypeVar

from app.jsonio import read_json
from app.pipeline.detection.base import Cause

FMEA_VERSION = 1

_E = TypeVar("_E", bound=StrEnum)


class FmeaError(ValueError):
    """An FMEA table that cannot be used; the message names the file or row and the field."""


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
    cause: Cause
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
        unknown = set(data) - {"version", "rows"}
        if unknown:
            raise FmeaError(f"{where}: unknown top-level field(s) {sorted(unknown)}")
        version = data.get("version", FMEA_VERSION)
        if version != FMEA_VERSION:
            raise FmeaError(f"{where}: field 'version' must be {FMEA_VERSION}, got {version!r}")
        raw_rows = data.get("rows")
        if not isinstance(raw_rows, list):
            raise FmeaError(f"{where}: field 'rows' must be a list, got {type(raw_rows).__name__}")
        rows: list[FmeaRow] = []
        seen: dict[Cause, int] = {}
        for index, raw in enumerate(raw_rows):
            row = _parse_row(raw, index, known_trees, where)
            if row.cause in seen:
                raise FmeaError(
                    f"{where}: row {index} ({row.cause}): cause already answered by row "
                    f"{seen[row.cause]}"
                )
            seen[row.cause] = index
            rows.append(row)
        return cls(tuple(rows))


def _parse_row(raw: Any, index: int, known_trees: Collection[str], where: str) -> FmeaRow:
    at = f"{where}: row {index}"
    if not isinstance(raw, Mapping):
        raise FmeaError(f"{at}: must be an object, got {type(raw).__name__}")
    cause_text = raw.get("cause")
    if isinstance(cause_text, str):
        at = f"{at} ({cause_text})"
    missing = [k for k in _ROW_KEYS if k not in raw]
    if missing:
        raise FmeaError(f"{at}: missing field(s) {missing}")
    extra = sorted(set(raw) - set(_ROW_KEYS))
    if extra:
        raise FmeaError(f"{at}: unknown field(s) {extra}")
    for key in ("abnormal_skill", "affected_subsystem"):
        if not isinstance(raw[key], str) or not raw[key].strip():
            raise FmeaError(f"{at}: field '{key}' must be a non-empty string")
    cause = _enum(Cause, cause_text, at, "cause")
    return FmeaRow(
        abnormal_skill=raw["abnormal_skill"],
        affected_subsystem=raw["affected_subsystem"],
        cause=cause,
        solution=_parse_solution(raw["solution"], at, known_trees),
        severity=_parse_severity(raw["severity"], at),
    )


def _parse_solution(raw: Any, at: str, known_trees: Collection[str]) -> Solution:
    if not isinstance(raw, Mapping):
        raise FmeaError(f"{at}: field 'solution' must be an object with 'kind'")
    kind = _enum(SolutionKind, raw.get("kind"), at, "solution.kind")
    if kind is SolutionKind.BT:
        extra = sorted(set(raw) - {"kind", "tree"})
        tree = raw.get("tree")
        if extra:
            raise FmeaError(f"{at}: field 'solution' of kind bt has unknown field(s) {extra}")
        if not isinstance(tree, str) or not tree:
            raise FmeaError(f"{at}: field 'solution.tree' must name a behaviour tree")
        if tree not in known_trees:
            known = ", ".join(sorted(known_trees)) or "none"
            raise FmeaError(f"{at}: field 'solution.tree': unknown tree {tree!r} (known: {known})")
        return Solution(kind, tree=tree)
    extra = sorted(set(raw) - {"kind", "message"})
    message = raw.get("message")
    if extra:
        raise FmeaError(f"{at}: field 'solution' of kind manual has unknown field(s) {extra}")
    if not isinstance(message, str) or not message.strip():
        raise FmeaError(f"{at}: field 'solution.message' must be a non-empty string")
    return Solution(kind, message=message)


def _parse_severity(raw: Any, at: str) -> Severity:
    if not isinstance(raw, Mapping):
        raise FmeaError(f"{at}: field 'severity' must be an object with 'kind' and 'level'")
    extra = sorted(set(raw) - {"kind", "level"})
    if extra:
        raise FmeaError(f"{at}: field 'severity' has unknown field(s) {extra}")
    return Severity(
        kind=_enum(SeverityKind, raw.get("kind"), at, "severity.kind"),
        level=_enum(SeverityLevel, raw.get("level"), at, "severity.level"),
    )


def _enum(enum: type[_E], value: Any, at: str, field_name: str) -> _E:
    try:
        return enum(value)
    except ValueError:
        known = ", ".join(m.value for m in enum)
        raise FmeaError(f"{at}: field '{field_name}': {value!r} is not one of {known}") from None


def load_fmea(path: Path | str, *, known_trees: Collection[str]) -> FmeaTable:
    """Read and validate an FMEA JSON file. Raises FmeaError naming the file."""
    path = Path(path)
    data = read_json(path, FmeaError, "the FMEA table")
    return FmeaTable.from_dict(data, known_trees=known_trees, where=str(path))
