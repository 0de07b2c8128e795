"""The FMEA table the API serves and edits, and every run of the service starts with.

Loaded once: the table last edited through the API when the run history holds one, else the
file of `settings.fmea_path`. An edit is validated by the FMEA parser (its errors name the row
and the field), saved to the run history before it is confirmed (an edit the API confirmed is
never lost), and handed to the live run through the service's callback.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

from app.api import schemas as s
from app.api.errors import FIELD_CHARS, InvalidInput, NotFound, WrongState
from app.config import Settings
from app.pipeline.behaviour.recovery_trees import known_tree_names
from app.pipeline.recovery.fmea import FmeaError, FmeaTable, RowChange, changes, patch_row
from app.quoting import quote
from app.runtime.build import load_run_fmea, tree_responders
from app.store import RunStore, StoreError

log = logging.getLogger(__name__)

OnChange = Callable[[FmeaTable, tuple[RowChange, ...]], None]
"""Called (under the lock) with the new table and what changed, once the edit is saved."""


class FmeaEdits:
    """GET/PUT/PATCH/DELETE /api/fmea over one table (thread-safe with the service's lock)."""

    def __init__(
        self, settings: Settings, store: RunStore, lock: threading.RLock, on_change: OnChange
    ) -> None:
        self.settings = settings
        self.store = store
        self._lock = lock
        self._on_change = on_change
        self._table: FmeaTable | None = None

    def table(self) -> FmeaTable:
        """The table, loaded on first use (the service's `start` asks first, so that a table
        that cannot be used stops the server). Raises FmeaError when unusable."""
        table = self._table  # once loaded, read without the lock (event-loop handlers call this)
        if table is not None:
            return table
        with self._lock:
            if self._table is None:
                stored = self._stored()  # a table of no rows is one too: not `or`
                self._table = (
                    stored if stored is not None else load_run_fmea(self.settings.fmea_path)
                )
            return self._table

    def _stored(self) -> FmeaTable | None:
        data = self.store.fmea()
        if data is None:
            return None
        try:
            return FmeaTable.from_dict(
                data, known_trees=known_tree_names(), where=f"the FMEA table in {self.store.path}"
            )
        except FmeaError as exc:
            # A tree the edit named may be gone from this version: the file still works, and
            # the stored table stays until the next edit replaces it.
            log.warning("%s; using %s instead", exc, self.settings.fmea_path)
            return None

    def rows(self) -> list[s.FmeaRow]:
        return [s.FmeaRow.model_validate(r.to_dict()) for r in self.table()]

    @staticmethod
    def trees() -> list[s.RecoveryTreeInfo]:
        """The trees a row's solution may name, and whether a responder plans each."""
        return [
            s.RecoveryTreeInfo(name=name, responder=planned)
            for name, planned in tree_responders().items()
        ]

    def replace(self, rows: Any) -> list[s.FmeaRow]:
        """PUT /api/fmea: the whole table, in the form GET lists it."""
        try:
            table = FmeaTable.from_dict(
                {"rows": rows}, known_trees=known_tree_names(), where="the FMEA table"
            )
        except FmeaError as exc:
            raise _invalid(exc, in_row=False) from None
        self._apply(table)
        return self.rows()

    def patch(self, cause: str, patch: Any) -> s.FmeaRow:
        """PATCH /api/fmea/{cause}: the fields of one row that the body gives."""
        with self._lock:
            try:
                table = patch_row(
                    self.table(), cause, patch, known_trees=known_tree_names(),
                    where="the FMEA table",
                )  # fmt: skip
            except KeyError:
                causes = ", ".join(r.cause.value for r in self.table())
                raise NotFound(
                    f"cause: the FMEA table has no row for {quote(cause)} (rows: {causes}); "
                    "PUT /api/fmea adds one",
                    field="cause",
                ) from None
            except FmeaError as exc:
                raise _invalid(exc, in_row=True) from None
            self._apply(table)
            row = table.lookup(cause)
            assert row is not None
            return s.FmeaRow.model_validate(row.to_dict())

    def reset(self) -> list[s.FmeaRow]:
        """DELETE /api/fmea: forget the edits, back to the file of `settings.fmea_path`."""
        with self._lock:
            try:
                table = load_run_fmea(self.settings.fmea_path)
            except FmeaError as exc:
                raise WrongState(f"the FMEA file cannot be used: {exc}") from None
            self._apply(table, save=False)
            try:
                self.store.forget_fmea()
            except StoreError as exc:
                raise WrongState(str(exc)) from None
        return self.rows()

    def _apply(self, table: FmeaTable, *, save: bool = True) -> None:
        """Make `table` the one new runs get, saved first, and hand it with what changed to
        `on_change`. Nothing happens when nothing changed."""
        with self._lock:
            changed = changes(self.table(), table)
            if not changed:
                return
            if save:
                try:
                    self.store.save_fmea(table.to_dict())
                except StoreError as exc:
                    raise WrongState(str(exc)) from None
            self._table = table
            self._on_change(table, tuple(changed))


def _invalid(exc: FmeaError, *, in_row: bool) -> InvalidInput:
    """A 422 naming the request field of an FMEA error: "3.solution.tree" in a table (the PUT
    body is the list of rows), "solution.tree" in one row (the PATCH body)."""
    if exc.row is None or in_row:
        field_name = exc.field or "body"
    else:
        field_name = ".".join(str(p) for p in (exc.row, exc.field) if p is not None)
    # The field may be a key the client made up: only its first characters.
    return InvalidInput(str(exc), field=field_name[:FIELD_CHARS])
