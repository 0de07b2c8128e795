"""Run history: every run's scenario, events and result in one SQLite file.

`RunStore` keeps what the server has run so that it survives restarts: a row per run (what it
ran, its state, when it started and ended, its progress and its result) and every event of the
run's bus. The server reads past runs from here, and only the current run stays in memory.

Writing never blocks the caller, which is usually the run's owner thread: events go on a bounded
queue to one writer thread (when it is full they are dropped, counted and logged), and changes
to a run's row are merged in memory until the writer takes them. The writer commits at least
once a second of wall time, and at once after an urgent item (a state change, the end of a run),
so a crash loses at most the last second. WAL journal with synchronous=NORMAL: a committed
transaction survives the process being killed; a power cut may lose the last commits.

One server owns the file (SQLite's exclusive locking mode, held while the store is open). That
is what makes the rest safe: run numbers continue from the highest stored, and a run found
without an end when the file is opened was cut off by a crash, so it is marked `interrupted`.
A file that is locked, corrupt or not a run history raises `StoreError` with one sentence; it
is never reset or replaced.

The store knows nothing of the server: rows and events are plain dicts and JSON.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import logging
import math
import queue
import sqlite3
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

FILE_NAME = "runs.sqlite3"
"""The history's file name inside the data folder."""
INTERRUPTED = "interrupted"
"""The state of a run that was still going when its server died."""
APPLICATION_ID = 0x56414331
"""Marks the file as a run history (SQLite's application_id header field, "VAC1")."""
SCHEMA_VERSION = 1

COMMIT_INTERVAL_S = 1.0
QUEUE_SIZE = 10_000
_BATCH = 2_000
"""Events written per transaction at most, so a backlog cannot hold the readers' lock long."""
_DROP_LOG_INTERVAL_S = 10.0

RUN_FIELDS = (
    "number", "id", "map", "map_name", "seed", "pipeline", "replan", "planner", "speed", "state",
    "detail", "started_at", "ended_at", "sim_time", "coverage", "recoveries", "interventions",
    "events_dropped", "scenario", "result",
)  # fmt: skip
"""The columns of a run's row callers may set (`updated_at` is the store's own)."""
_JSON = ("speed", "scenario", "result")
_BOOL = ("pipeline", "replan")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    number INTEGER PRIMARY KEY,   -- creation order: lists are sorted by it, ids continue from it
    id TEXT NOT NULL UNIQUE,
    map TEXT NOT NULL,
    map_name TEXT NOT NULL,
    seed INTEGER NOT NULL,
    pipeline INTEGER NOT NULL,
    replan INTEGER NOT NULL,
    planner TEXT NOT NULL,
    speed TEXT NOT NULL,          -- JSON: a multiple of real time or "max"
    state TEXT NOT NULL,
    detail TEXT,
    started_at REAL NOT NULL,     -- Unix time
    ended_at REAL,                -- NULL while the run goes
    updated_at REAL NOT NULL,     -- Unix time of the last commit that wrote the row
    sim_time REAL NOT NULL DEFAULT 0,
    coverage REAL NOT NULL DEFAULT 0,
    recoveries INTEGER NOT NULL DEFAULT 0,
    interventions INTEGER NOT NULL DEFAULT 0,
    events_dropped INTEGER NOT NULL DEFAULT 0,
    scenario TEXT NOT NULL,       -- JSON
    result TEXT                   -- JSON, once the run has ended
);
CREATE TABLE IF NOT EXISTS events (
    run_id TEXT NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
    seq INTEGER NOT NULL,         -- 1, 2, ... per run; a gap is a dropped event
    type TEXT NOT NULL,
    sim_time REAL NOT NULL,
    wall_time REAL NOT NULL,
    data TEXT NOT NULL,           -- JSON object
    PRIMARY KEY (run_id, seq)
) WITHOUT ROWID;
"""


class StoreError(Exception):
    """The history cannot be used (locked, corrupt, not a history, not writable): one sentence."""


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
                with self._db_lock:
                    self._conn.execute("BEGIN")
                    try:
                        for run_id, fields in rows.items():
                            self._write_row(run_id, fields, now)
                        self._conn.executemany(
                            "INSERT OR IGNORE INTO events "
                            "(run_id, seq, type, sim_time, wall_time, data) VALUES (?,?,?,?,?,?)",
                            [(*e[:5], _dumps(e[5])) for e in events],
                        )
                        self._conn.execute("COMMIT")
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
            count = self._conn.execute(
                "SELECT COUNT(*) FROM events WHERE run_id = ?", (run_id,)
            ).fetchone()[0]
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


# -- helpers -----------------------------------------------------------------------------------
def _open(path: Path, lock_timeout_s: float) -> sqlite3.Connection:
    """Open, check and lock the history, mark runs a crash cut off; StoreError otherwise."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError(f"run history: cannot create the folder {path.parent}: {exc}") from None
    try:
        conn = sqlite3.connect(
            path, timeout=lock_timeout_s, isolation_level=None, check_same_thread=False
        )
    except sqlite3.Error as exc:
        raise StoreError(f"run history {path}: cannot open it: {exc}") from None
    conn.row_factory = sqlite3.Row
    try:
        # Exclusive before WAL: the lock is then held for the connection's life, and the WAL
        # index lives in this process's memory rather than in a shared file.
        conn.execute("PRAGMA locking_mode = EXCLUSIVE")
        conn.execute("PRAGMA journal_mode = WAL")
        conn.execute("PRAGMA synchronous = NORMAL")
        conn.execute("PRAGMA foreign_keys = ON")
        _check(conn, path)
        # BEGIN IMMEDIATE takes the write lock now, not at the first run; the script leaves
        # the transaction open.
        conn.executescript("BEGIN IMMEDIATE;" + _SCHEMA)
        conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        marked = _mark_interrupted(conn)
        conn.execute("COMMIT")
    except StoreError:
        conn.close()
        raise
    except sqlite3.Error as exc:
        conn.close()
        raise StoreError(_describe(path, exc)) from None
    if marked:
        log.warning("run history: %d run(s) cut off by a crash marked %s", marked, INTERRUPTED)
    return conn


def _check(conn: sqlite3.Connection, path: Path) -> None:
    tables = conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()[0]
    app_id = conn.execute("PRAGMA application_id").fetchone()[0]
    version = conn.execute("PRAGMA user_version").fetchone()[0]
    if tables and app_id != APPLICATION_ID:
        raise StoreError(
            f"run history {path} is an SQLite file of something else; "
            "point VACUUM_DATA_DIR at another folder"
        )
    if version > SCHEMA_VERSION:
        raise StoreError(
            f"run history {path} was written by a newer version (schema {version}, this one "
            f"reads {SCHEMA_VERSION})"
        )
    problems = [r[0] for r in conn.execute("PRAGMA quick_check(3)").fetchall()]
    if problems != ["ok"]:
        raise StoreError(
            f"run history {path} is corrupt ({problems[0]}); move it aside to start a new one"
        )


def _mark_interrupted(conn: sqlite3.Connection) -> int:
    # The file was locked by its last owner, so a run without an end outlived its server.
    cursor = conn.execute(
        "UPDATE runs SET "
        "  detail = 'the server stopped while the run was ' || state, "
        "  state = ?, "
        "  ended_at = updated_at, "
        "  sim_time = MAX(sim_time, COALESCE("
        "    (SELECT MAX(e.sim_time) FROM events e WHERE e.run_id = runs.id), 0)) "
        "WHERE ended_at IS NULL",
        (INTERRUPTED,),
    )
    return cursor.rowcount


def _describe(path: Path, exc: sqlite3.Error) -> str:
    name = getattr(exc, "sqlite_errorname", "")
    if name in ("SQLITE_BUSY", "SQLITE_LOCKED"):
        return (
            f"run history {path} is locked by another process (another server with the same "
            "VACUUM_DATA_DIR?)"
        )
    if name in ("SQLITE_NOTADB", "SQLITE_CORRUPT"):
        return f"run history {path} is not a readable database ({exc}); move it aside"
    return f"run history {path}: {exc}"


def _checked(fields: dict[str, Any]) -> dict[str, Any]:
    unknown = set(fields) - set(RUN_FIELDS)
    if unknown:
        raise ValueError(f"unknown run columns: {', '.join(sorted(unknown))}")
    return dict(fields)


def _column(name: str, value: Any) -> Any:
    if name in _JSON:
        return None if value is None and name == "result" else _dumps(value)
    if name in _BOOL:
        return int(bool(value))
    return value


def _dumps(value: Any) -> str:
    try:
        return json.dumps(value, separators=(",", ":"), allow_nan=False, default=str)
    except ValueError:  # NaN or infinity somewhere: strict JSON has no word for them
        return json.dumps(_finite(value), separators=(",", ":"), allow_nan=False, default=str)


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def _run_dict(row: sqlite3.Row) -> dict[str, Any]:
    out = dict(row)
    for name in _JSON:
        if out.get(name) is not None:
            out[name] = json.loads(out[name])
    for name in _BOOL:
        out[name] = bool(out[name])
    return out
