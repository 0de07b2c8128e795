"""Run history: every run's scenario, events and result in one SQLite file.

`RunStore` keeps what the server has run so that it survives restarts: a row per run (what it
ran, its state, when it started and ended, its progress and its result) and every event of the
run's bus. The server reads past runs from here, and only the current run stays in memory. It
also keeps the FMEA table once it has been edited through the API (`fmea`, `save_fmea`): the
bundled fmea.json is never written.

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

The package: `runs` (RunStore), `database` (the file, its schema and checks), `rows` (a run's
columns and their conversion).
"""

from app.store.database import APPLICATION_ID, FILE_NAME, INTERRUPTED, SCHEMA_VERSION, StoreError
from app.store.rows import RUN_FIELDS
from app.store.runs import COMMIT_INTERVAL_S, QUEUE_SIZE, RunStore

__all__ = [
    "APPLICATION_ID",
    "COMMIT_INTERVAL_S",
    "FILE_NAME",
    "INTERRUPTED",
    "QUEUE_SIZE",
    "RUN_FIELDS",
    "SCHEMA_VERSION",
    "RunStore",
    "StoreError",
]
