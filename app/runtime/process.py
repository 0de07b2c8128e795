"""A run in a process of its own, seen by the server through the face of a `Run`.

The live server steps its run in a child process: in one interpreter the run's owner thread and
the web's threads took turns at one GIL, so each slowed the other (the run fell a third behind
its pace under load, and a trivial request waited up to ~170 ms behind a tick). `RunProcess`
builds the `Run` in a child forked from a forkserver (MuJoCo and the pipeline already
imported there, so a run starts as fast as in-process) and offers what `RunService` uses of a
`Run`: `snapshot`, `grid`, `kinds`, `finished`, `submit`, `start`, `shutdown`, `join` and
`result()`. Events arrive on the service's bus, from the link's reader thread.

One pipe carries everything, in order, so what the thread-run guarantees still holds:
- a command's answer comes after the snapshot that shows its effect;
- the run's result comes before its `run_finished` event;
- the child's ticks build and send a snapshot at most every `SNAPSHOT_PERIOD_S` of wall time
  (readers poll far slower), and always after a command, on a change of state and at the end.

The child's log records are sent to the parent and logged there, through the server's handlers.
A child that dies (killed, or MuJoCo taking the process down) ends its run in state error,
"internal error: the simulation process ...", with failure reason `internal_error`: the server
and the next run go on. A child whose parent dies sees its pipe close and exits.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
import time
from concurrent.futures import Future
from typing import Any

from app.anomalies import KindContext
from app.maps import Doorway, GridMap
from app.pipeline.events import EventBus, RunFinished, StateChanged
from app.pipeline.recovery.fmea import FmeaTable
from app.runtime.owner import RunEnded
from app.runtime.referee import FailureReason
from app.runtime.run import Run
from app.runtime.state import RunResult, RunSnapshot, RunState
from app.scenario import Scenario

log = logging.getLogger(__name__)

SNAPSHOT_PERIOD_S = 0.02
"""Least wall time between the snapshots the child's ticks build and send (the websocket
sends 8 a second, the viewer draws at most 30)."""
SWITCH_INTERVAL_S = 0.001
CHILD_NICENESS = 5
START_TIMEOUT_S = 60.0
"""How long building the run in the child may take before the start is refused."""
EXIT_TIMEOUT_S = 10.0

_CONTEXT = multiprocessing.get_context("forkserver")
# Forked from a server process that imported only this module and its dependencies: no web
# threads and no MuJoCo state are copied into a child, and a child is ready in milliseconds. As
# with any multiprocessing start but fork, a script run by path is imported again in each
# child (`python -m` modules are not): such a script must guard its top level.
_CONTEXT.set_forkserver_preload(["app.runtime.process"])


def warm_up() -> None:
    """Start the forkserver now (it imports MuJoCo and the pipeline once, ~1-2 s), so the first
    run does not wait for it."""
    import multiprocessing.forkserver

    multiprocessing.forkserver.ensure_running()


class RunProcess:
    """A `Run` stepped in a child process (see the module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        *,
        grid: GridMap,
        doorways: tuple[Doorway, ...],
        bus: EventBus,
        fmea: FmeaTable | None,
        max_anomalies: int | None = None,
    ) -> None:
        """Builds the run in a new child and waits for it: the run's own errors (a scenario
        that does not fit the map, say) are raised here, as `Run(...)` raises them."""
        self.scenario = scenario
        self.grid = grid
        self.kinds = KindContext(grid, doorways)
        self.bus = bus
        self._futures: dict[int, Future[Any]] = {}
        self._numbers = itertools.count(1)
        self._send_lock = threading.Lock()
        self._closed = False
        self._result: RunResult | None = None
        self._finished = threading.Event()
        self._reader_done = threading.Event()
        conn, child_conn = _CONTEXT.Pipe()
        self._conn = conn
        self._process = _CONTEXT.Process(
            target=_child_main,
            args=(child_conn, scenario, grid, fmea, max_anomalies, logging.getLogger().level),
            name=f"run-{grid.name}",
            daemon=True,
        )
        self._process.start()
        child_conn.close()
        first = self._first_message()
        if first[0] == "failed":
            self._process.join(EXIT_TIMEOUT_S)
            conn.close()
            raise first[1]
        self.snapshot: RunSnapshot = first[1]
        self._reader = threading.Thread(target=self._read, name="run-link", daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int | None:
        return self._process.pid

    @property
    def finished(self) -> bool:
        return self.snapshot.state in (RunState.DOCKED, RunState.ERROR)

    # -- what the service calls (any thread) -------------------------------------------------
    def start(self, speed: float | None = None) -> None:
        self._send(("start", speed))

    def submit(self, name: str, *args: Any) -> Future[Any]:
        """Send a command to the run's owner thread; the future resolves after the snapshot
        showing its effect has arrived (RunEnded once the child has ended)."""
        future: Future[Any] = Future()
        with self._send_lock:
            if not self._closed:
                number = next(self._numbers)
                self._futures[number] = future
                try:
                    self._conn.send(("cmd", number, name, args))
                    return future
                except (OSError, ValueError):
                    self._futures.pop(number, None)
        future.set_exception(RunEnded(f"the run has ended ({self.snapshot.state.value})"))
        return future

    def shutdown(self) -> None:
        """Stop stepping, wait for the child's last snapshot and result, and let it exit."""
        self._send(("shutdown",))
        if not self._reader_done.wait(EXIT_TIMEOUT_S):
            log.warning("run process %s did not end in time; killing it", self.pid)
            self._process.kill()
            self._reader_done.wait(EXIT_TIMEOUT_S)
        self._process.join(EXIT_TIMEOUT_S)

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the run to finish; returns whether it did."""
        return self._finished.wait(timeout)

    def result(self) -> RunResult:
        """The run's result: final once it has finished or been shut down (before, the last
        one the child sent, or one made from the snapshot)."""
        return self._result if self._result is not None else _result_of(self.snapshot)

    # -- the link ----------------------------------------------------------------------------
    def _send(self, message: tuple[Any, ...]) -> None:
        with self._send_lock:
            if self._closed:
                return
            try:
                self._conn.send(message)
            except (OSError, ValueError):
                pass  # the child has gone; the reader notices and ends the run

    def _first_message(self) -> tuple[Any, ...]:
        if self._conn.poll(START_TIMEOUT_S):
            try:
                return self._conn.recv()
            except (EOFError, OSError):
                pass
        self._process.kill()
        self._process.join(EXIT_TIMEOUT_S)
        return ("failed", RuntimeError(f"the run process did not start ({self._exit_text()})"))

    def _read(self) -> None:
        clean = False
        try:
            while True:
                try:
                    message = self._conn.recv()
                except (EOFError, OSError):
                    break
                kind = message[0]
                if kind == "snapshot":
                    self.snapshot = message[1]
                    if self.finished:
                        self._finished.set()
                elif kind == "event":
                    self.bus.publish(message[1])
                elif kind == "result":
                    self._result = message[1]
                elif kind == "done":
                    _, number, ok, value = message
                    future = self._futures.pop(number, None)
                    if future is not None and future.set_running_or_notify_cancel():
                        future.set_result(value) if ok else future.set_exception(value)
                elif kind == "log":
                    log_in_parent(message[1])
                elif kind == "exited":
                    clean = True
                    break
        finally:
            with self._send_lock:
                self._closed = True
                waiting, self._futures = self._futures, {}
            self._process.join(EXIT_TIMEOUT_S if clean else 1.0)
            if not clean:
                self._died()
            for future in waiting.values():
                if future.set_running_or_notify_cancel():
                    future.set_exception(RunEnded("the run's process has ended"))
            self._conn.close()
            self._finished.set()
            self._reader_done.set()

    def _exit_text(self) -> str:
        code = self._process.exitcode
        if code is None:
            return "still running"
        if code < 0:
            return f"killed by signal {-code} ({signal.Signals(-code).name})"
        return f"exit code {code}"

    def _died(self) -> None:
        """The child went away without saying goodbye: the run ends in error."""
        how = self._exit_text()
        log.error("run process %s on %s ended unexpectedly (%s)", self.pid, self.grid.name, how)
        snap = self.snapshot
        if snap.state in (RunState.DOCKED, RunState.ERROR):
            return
        detail = f"internal error: the simulation process ended ({how})"
        self.snapshot = dataclasses.replace(
            snap, state=RunState.ERROR, detail=detail, failure_reason=FailureReason.INTERNAL_ERROR
        )
        self._result = _result_of(self.snapshot)
        now = time.time()
        self.bus.publish(
            StateChanged(
                sim_time=snap.sim_time,
                wall_time=now,
                state=RunState.ERROR.value,
                previous=snap.state.value,
                detail=detail,
            )
        )
        self.bus.publish(
            RunFinished(
                sim_time=snap.sim_time,
                wall_time=now,
                success=False,
                state=RunState.ERROR.value,
                failure_reason=FailureReason.INTERNAL_ERROR.value,
                coverage=snap.coverage,
            )
        )


def _result_of(snap: RunSnapshot) -> RunResult:
    """A result from what a snapshot shows (the child never sent its own)."""
    return RunResult(
        success=False,
        state=snap.state,
        failure_reason=snap.failure_reason,
        sim_time_s=snap.sim_time,
        wall_time_s=0.0,
        coverage=snap.coverage,
        cleaned_cells=snap.cleaned_cells,
        reachable_cells=snap.reachable_cells,
        recoveries=[dataclasses.asdict(r) for r in snap.recoveries],
        interventions=[dataclasses.asdict(i) for i in snap.interventions],
        detail=snap.detail,
        blocked_cells=list(snap.blocked),
        cleanable_coverage=snap.cleanable_coverage,
    )


def log_in_parent(fields: dict[str, Any]) -> None:
    """Log a record the child sent (`LogForwarder`) through this process's handlers."""
    record = logging.makeLogRecord(fields)
    logger = logging.getLogger(record.name)
    if logger.isEnabledFor(record.levelno):
        logger.handle(record)


# -- the child ---------------------------------------------------------------------------------
class _Link:
    """The child's end of the pipe: one lock, and the last snapshot sent."""

    def __init__(self, conn: multiprocessing.connection.Connection) -> None:
        self.conn = conn
        self.lock = threading.Lock()
        self.sent: RunSnapshot | None = None
        self.sent_at = 0.0

    def send(self, message: tuple[Any, ...]) -> None:
        with self.lock:
            self._send(message)

    def snapshot(self, snap: RunSnapshot, *, then: tuple[Any, ...] | None = None) -> None:
        """Send `snap` unless it went already, then `then` (in that order, atomically)."""
        with self.lock:
            if snap is not self.sent:
                self._send(("snapshot", snap))
                self.sent, self.sent_at = snap, time.monotonic()
            if then is not None:
                self._send(then)

    def _send(self, message: tuple[Any, ...]) -> None:
        try:
            self.conn.send(message)
        except (OSError, ValueError):
            os._exit(0)  # the parent has gone: nobody is left to run for
        except Exception as exc:  # an answer that does not pickle: send what it was
            if message[0] != "done":
                raise
            error = RuntimeError(f"{type(exc).__name__} sending the answer: {exc}")
            self.conn.send(("done", message[1], False, error))


class LogForwarder(logging.Handler):
    """The child's one log handler: each record goes to the parent, message formatted and
    traceback as text (neither the arguments nor the traceback objects need pickle)."""

    def __init__(self, link: Any) -> None:
        """`link.send(message)` carries ("log", fields) to the parent."""
        super().__init__()
        self.link = link

    def emit(self, record: logging.LogRecord) -> None:
        try:
            fields = dict(record.__dict__)
            fields["msg"], fields["args"] = record.getMessage(), None
            if record.exc_info:
                fields["exc_text"] = logging.Formatter().formatException(record.exc_info)
            fields["exc_info"] = None
            self.link.send(("log", fields))
        except Exception:
            self.handleError(record)


def _child_main(
    conn: multiprocessing.connection.Connection,
    scenario: Scenario,
    grid: GridMap,
    fmea: FmeaTable | None,
    max_anomalies: int | None,
    log_level: int,
) -> None:
    # Ctrl-C reaches the whole process group; the server decides when its run stops.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # The owner thread is busy; a command arriving on this thread waits for the lock at most
    # this long, not the default 5 ms, before it is queued.
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    # The simulation yields the processor to the web side: a request never waits for a
    # core behind a tick. A paced run has slack to catch up in; a run at max speed takes
    # what is left.
    os.nice(CHILD_NICENESS)
    link = _Link(conn)
    root = logging.getLogger()
    root.handlers[:] = [LogForwarder(link)]
    root.setLevel(log_level)
    bus = EventBus(history=0)
    try:
        run = Run(scenario, grid=grid, bus=bus, fmea=fmea, max_anomalies=max_anomalies)
    except Exception as exc:
        link.send(("failed", exc))
        return

    def forward(event: Any) -> None:
        if isinstance(event, RunFinished):
            # On the owner thread the result is safe to read; readers of the event want it.
            link.send(("result", run.result()))
        link.send(("event", event))

    def answer(number: int, future: Future[Any]) -> None:
        exc = future.exception()
        reply = ("done", number, False, exc) if exc else ("done", number, True, future.result())
        link.snapshot(run.snapshot, then=reply)

    bus.subscribe(forward)
    link.send(("ready", run.snapshot))
    link.sent = run.snapshot
    run.snapshot_period_s = SNAPSHOT_PERIOD_S
    run.on_snapshot = link.snapshot
    started = False
    while not (started and not run.stepping):
        try:
            if not conn.poll(0.05):
                continue
            message = conn.recv()
        except (EOFError, OSError):
            break  # the parent has gone
        if message[0] == "start":
            run.start(message[1])
            started = True
        elif message[0] == "cmd":
            _, number, name, args = message
            run.submit(name, *args).add_done_callback(lambda f, n=number: answer(n, f))
        elif message[0] == "shutdown":
            break
    run.shutdown()
    link.snapshot(run.snapshot, then=("result", run.result()))
    link.send(("exited",))
    conn.close()
