"""The history file: opening it (exclusive lock, WAL), its schema, checking what it is, and
marking runs cut off by a crash."""

from __future__ import annotations

import logging
import sqlite3
from pathlib import Path

log = logging.getLogger("app.store")


FILE_NAME = "runs.sqlite3"
"""The history's file name inside the data folder."""
INTERRUPTED = "interrupted"
"""The state of a run that was still going when its server died."""
APPLICATION_ID = 0x56414331
"""Marks the file as a run history (SQLite's application_id header field, "VAC1")."""
SCHEMA_VERSION = 1
"""Adding a table (the edited FMEA table's) kept it at 1: an older server neither reads nor
minds it."""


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
CREATE TABLE IF NOT EXISTS fmea (
    id INTEGER PRIMARY KEY CHECK (id = 1),  -- one edited FMEA table per history
    data TEXT NOT NULL,           -- JSON: {"version": 1, "rows": [...]}, as fmea.json
    updated_at REAL NOT NULL      -- Unix time of the last edit
);
"""


class StoreError(Exception):
    """The history cannot be used (locked, corrupt, not a history, not writable): one sentence."""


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
