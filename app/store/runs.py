"""`RunStore`: the run history's one writer thread and its readers (see the package docstring)."""

from __future__ import annotations

import contextlib
import itertools
import json
import logging
import queue
import sqlite3
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.store.database import StoreError, _open
from app.store.rows import _checked, _column, _dumps, _run_dict

log = logging.getLogger("app.store")

COMMIT_INTERVAL_S = 1.0
QUEUE_SIZE = 10_000
_BATCH = 2_000
"""Events written per transaction at most, so a backlog cannot hold the readers' lock long."""
_DROP_LOG_INTERVAL_S = 10.0

_STOP = object()


class RunStore:
    """The run history in `path` (an SQLite file, created with its folder when missing).

    Writers (`begin_run`, `update_run`, `add_event`, `finish_run`) never block; readers
    (`list_runs`, `get_run`, `events`) see what has been committed. Thread-safe.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        queue_size: int = QUEUE_SIZE,
        commit_interval_s: float = COMMIT_INTERVAL_S,
        lock_timeout_s: float = 1.0,
    ) -> None:
        self.path = Path(path)
        self._interval = commit_interval_s
        self._conn = _open(self.path, lock_timeout_s)
        self._db_lock = threading.Lock()
        """One connection for the writer and the readers: the exclusive lock is per connection."""
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=max(1, queue_size))
        self._rows_lock = threading.Lock()
        self._rows: dict[str, dict[str, Any]] = {}
        """Row changes not yet written, merged per run id ("number" present: not inserted yet)."""
        self._watchers: dict[str, tuple[Callable[[], dict[str, Any]], dict[str, Any]]] = {}
        self._seqs: dict[str, itertools.count[int]] = {}
        self._counts_lock = threading.Lock()
        self._event_counts: dict[str, int] = {}
        """Events committed per run, once known (a new run's from its start, another's once
        counted), kept up by each commit: reading the current run's detail needs no query."""
        self._dropped_by_run: dict[str, int] = {}
        self.dropped = 0
        """Events lost because the queue was full, since the store opened."""
        self.failed_commits = 0
        self._last_drop_log = 0.0
        with self._db_lock:
            row = self._conn.execute("SELECT COALESCE(MAX(number), 0) FROM runs").fetchone()
        self._last_number = int(row[0])
        self._closed = False
        self._writer = threading.Thread(target=self._write_loop, name="run-store", daemon=True)
        self._writer.start()

    # -- numbering ---------------------------------------------------------------------------
    def last_number(self) -> int:
        """The highest run number stored when the file was opened (0 for a new history)."""
        return self._last_number

    # -- writing (never blocks) --------------------------------------------------------------
    def begin_run(self, run_id: str, number: int, **fields: Any) -> None:
        """A new run's row: `number` orders it; `fields` must name the NOT NULL columns."""
        row = _checked(fields)
        row.update(id=run_id, number=number)
        with self._rows_lock:
            self._seqs[run_id] = itertools.count(1)
            self._dropped_by_run[run_id] = 0
            self._rows[run_id] = row
        with self._counts_lock:
            self._event_counts[run_id] = 0

    def update_run(self, run_id: str, **fields: Any) -> None:
        """Change columns of a run's row (merged with changes not yet written)."""
        row = _checked(fields)
        with self._rows_lock:
            self._rows.setdefault(run_id, {}).update(row)
        if "state" in row:
            self._wake()

    def finish_run(self, run_id: str, **fields: Any) -> None:
        """The run's last row change (state, ended_at, result...): it is committed at once and
        the run takes no more events."""
        self.unwatch(run_id)
        self.update_run(run_id, **fields)
        with self._rows_lock:
            self._seqs.pop(run_id, None)
            self._dropped_by_run.pop(run_id, None)
        self._wake()

    def add_event(
        self,
        run_id: str,
        type: str,
        sim_time: float,
        wall_time: float,
        data: dict[str, Any],
        *,
        urgent: bool = False,
    ) -> int | None:
        """Queue one event of a begun run; `urgent` commits it at once. Returns its seq, or
        None when the run is unknown or has finished. A full queue drops the event (its seq
        is left as a gap)."""
        with self._rows_lock:
            counter = self._seqs.get(run_id)
            if counter is None:
                return None
            seq = next(counter)
        try:
            self._queue.put_nowait((run_id, seq, type, sim_time, wall_time, data, urgent))
        except queue.Full:
            self._count_drop(run_id)
        return seq

    def watch(self, run_id: str, progress: Callable[[], dict[str, Any]]) -> None:
        """Ask `progress()` for row changes (e.g. sim_time, coverage) before every commit, so a
        run that publishes few events still leaves its progress behind. Called on the writer
        thread: it must be quick and read only immutable state."""
        with self._rows_lock:
            self._watchers[run_id] = (progress, {})

    def unwatch(self, run_id: str) -> None:
        # Under the rows lock, as the writer polls: once this returns, no progress call can
        # land after a later update_run and undo it.
        with self._rows_lock:
            self._watchers.pop(run_id, None)

    def flush(self, timeout: float = 5.0) -> bool:
        """Wait until everything written so far is committed; False on timeout. Blocks: call
        it from request handlers, never from a run's owner thread."""
        if self._closed:
            return False
        done = threading.Event()
        try:
            self._queue.put(done, timeout=timeout)
        except queue.Full:
            return False
        return done.wait(timeout)

    def close(self) -> None:
        """Commit what is left, stop the writer and release the file."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(_STOP)
        self._writer.join()
        with self._db_lock:
            self._conn.close()

    def _wake(self) -> None:
        # A full queue means the writer is busy and will commit soon anyway.
        with contextlib.suppress(queue.Full):
            self._queue.put_nowait(None)

    def _count_drop(self, run_id: str) -> None:
        with self._rows_lock:
            self.dropped += 1
            count = self._dropped_by_run.get(run_id, 0) + 1
            self._dropped_by_run[run_id] = count
            self._rows.setdefault(run_id, {})["events_dropped"] = count
            now = time.monotonic()
            say = now - self._last_drop_log >= _DROP_LOG_INTERVAL_S
            if say:
                self._last_drop_log = now
        if say:
            log.warning(
                "run history: write queue full, events are being dropped (%d so far, %d of run "
                "%s)", self.dropped, count, run_id,
            )  # fmt: skip

    # -- the writer thread -------------------------------------------------------------------
    def _write_loop(self) -> None:
        events: list[tuple[Any, ...]] = []
        waiters: list[threading.Event] = []
        last_commit = time.monotonic()
        stopping = False
        while not stopping:
            urgent = False
            timeout = max(0.0, last_commit + self._interval - time.monotonic())
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                item = None
            # Take whatever else is waiting, so one transaction carries a whole burst.
            while True:
                if item is _STOP:
                    stopping = True
                elif isinstance(item, threading.Event):
                    waiters.append(item)
                    urgent = True
                elif item is None:
                    urgent = True  # a wake-up: a row change that should not wait
                else:
                    events.append(item[:6])
                    urgent = urgent or item[6]
                if stopping or len(events) >= _BATCH:
                    break
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
            due = time.monotonic() >= last_commit + self._interval
            if urgent or due or stopping or len(events) >= _BATCH:
                self._commit(events, waiters)
                events, waiters = [], []
                last_commit = time.monotonic()

    def _commit(self, events: list[tuple[Any, ...]], waiters: list[threading.Event]) -> None:
        # Rows are taken after the events were drained: a run's row is merged before its first
        # event is queued, so every event's run is inserted in the same transaction or before.
        with self._rows_lock:
            self._poll_watchers()
            rows, self._rows = self._rows, {}
        if rows or events:
            now = time.time()
            try:
                # Encoded before the lock is taken: readers share the connection and wait for
                # the whole transaction.
                encoded = [(*e[:5], _dumps(e[5])) for e in events]
                with self._db_lock:
                    self._conn.execute("BEGIN")
                    try:
                        for run_id, fields in rows.items():
                            self._write_row(run_id, fields, now)
                        inserted = self._conn.executemany(
                            "INSERT OR IGNORE INTO events "
                            "(run_id, seq, type, sim_time, wall_time, data) VALUES (?,?,?,?,?,?)",
                            encoded,
                        ).rowcount
                        self._conn.execute("COMMIT")
                        self._count_committed(events, inserted)
                    except BaseException:
                        self._conn.execute("ROLLBACK")
                        raise
            except (sqlite3.Error, TypeError, ValueError):
                # Keep the writer alive: the next commits may well succeed (a full disk freed).
                self.failed_commits += 1
                log.exception(
                    "run history: a commit failed; %d events and %d run changes are lost",
                    len(events), len(rows),
                )  # fmt: skip
        for waiter in waiters:
            waiter.set()

    def _count_committed(self, events: list[tuple[Any, ...]], inserted: int) -> None:
        """Keep the known runs' event counts up after a commit."""
        with self._counts_lock:
            if inserted != len(events):
                # Some were there already, of runs unknown: those runs are counted again.
                for e in events:
                    self._event_counts.pop(e[0], None)
                return
            for e in events:
                if e[0] in self._event_counts:
                    self._event_counts[e[0]] += 1

    def live_counts(self, run_id: str) -> tuple[int, int] | None:
        """(events committed, events dropped) of a run still taking events, from memory (no
        query, no wait for a commit in progress); None for any other run."""
        with self._rows_lock:
            dropped = self._dropped_by_run.get(run_id) if run_id in self._seqs else None
        with self._counts_lock:
            committed = self._event_counts.get(run_id)
        if dropped is None or committed is None:
            return None
        return committed, dropped

    def _poll_watchers(self) -> None:
        for run_id, (progress, last) in list(self._watchers.items()):
            try:
                fields = _checked(progress())
            except Exception:
                log.exception("run history: progress of run %s failed; no longer asked", run_id)
                self._watchers.pop(run_id, None)
                continue
            changed = {k: v for k, v in fields.items() if last.get(k, _STOP) != v}
            if changed:
                last.update(changed)
                self._rows.setdefault(run_id, {}).update(changed)

    def _write_row(self, run_id: str, fields: dict[str, Any], now: float) -> None:
        values = {k: _column(k, v) for k, v in fields.items() if k != "id"}
        values["updated_at"] = now
        if "number" in values:
            names = ["id", *values]
            self._conn.execute(
                f"INSERT INTO runs ({', '.join(names)}) VALUES ({', '.join('?' * len(names))})",
                [run_id, *values.values()],
            )
        else:
            assignments = ", ".join(f"{k} = ?" for k in values)
            self._conn.execute(
                f"UPDATE runs SET {assignments} WHERE id = ?", [*values.values(), run_id]
            )

    # -- reading -----------------------------------------------------------------------------
    def list_runs(
        self, *, limit: int = 100, offset: int = 0, newest_first: bool = False
    ) -> tuple[list[dict[str, Any]], int]:
        """One page of runs in creation order (oldest first unless `newest_first`), and how
        many runs there are in all."""
        order = "DESC" if newest_first else "ASC"
        with self._db_lock:
            total = self._conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            rows = self._conn.execute(
                f"SELECT * FROM runs ORDER BY number {order} LIMIT ? OFFSET ?", (limit, offset)
            ).fetchall()
        return [_run_dict(r) for r in rows], int(total)

    def get_run(self, run_id: str) -> dict[str, Any] | None:
        """A run's row with its JSON decoded and `events`, the number of events stored."""
        with self._db_lock:
            row = self._conn.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
            if row is None:
                return None
            with self._counts_lock:
                count = self._event_counts.get(run_id)
            if count is None:
                count = self._conn.execute(
                    "SELECT COUNT(*) FROM events WHERE run_id = ?", (run_id,)
                ).fetchone()[0]
                with self._counts_lock:
                    self._event_counts[run_id] = int(count)
        out = _run_dict(row)
        out["events"] = int(count)
        return out

    def events(self, run_id: str, *, after_seq: int = 0, limit: int = 500) -> list[dict[str, Any]]:
        """A run's events with seq > `after_seq`, in order, at most `limit`."""
        with self._db_lock:
            rows = self._conn.execute(
                "SELECT seq, type, sim_time, wall_time, data FROM events "
                "WHERE run_id = ? AND seq > ? ORDER BY seq LIMIT ?",
                (run_id, after_seq, limit),
            ).fetchall()
        return [
            {"seq": r["seq"], "type": r["type"], "run_id": run_id, "sim_time": r["sim_time"],
             "wall_time": r["wall_time"], "data": json.loads(r["data"])}
            for r in rows
        ]  # fmt: skip

    # -- the edited FMEA table ---------------------------------------------------------------
    def fmea(self) -> dict[str, Any] | None:
        """The FMEA table last saved by `save_fmea` (its JSON form), or None when the table has
        never been edited (the server then uses its fmea.json)."""
        with self._db_lock:
            row = self._conn.execute("SELECT data FROM fmea WHERE id = 1").fetchone()
        if row is None:
            return None
        data = json.loads(row["data"])
        return data if isinstance(data, dict) else None

    def save_fmea(self, data: dict[str, Any]) -> None:
        """Keep an edited FMEA table (committed before this returns: an edit the API confirmed
        survives a crash). Raises StoreError when it cannot be written."""
        text = json.dumps(data, separators=(",", ":"))
        self._write_fmea(
            "INSERT OR REPLACE INTO fmea (id, data, updated_at) VALUES (1, ?, ?)",
            (text, time.time()),
        )

    def forget_fmea(self) -> None:
        """Drop the edited table: from now on the server's fmea.json is the table again."""
        self._write_fmea("DELETE FROM fmea", ())

    def _write_fmea(self, sql: str, params: tuple[Any, ...]) -> None:
        if self._closed:
            raise StoreError("run history: closed, the FMEA table cannot be saved")
        try:
            with self._db_lock:
                # One statement in autocommit mode: its own transaction, between the writer's.
                self._conn.execute(sql, params)
        except sqlite3.Error as exc:
            raise StoreError(
                f"run history {self.path}: the FMEA table was not saved: {exc}"
            ) from None


# -- helpers -----------------------------------------------------------------------------------
