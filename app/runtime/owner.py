"""The owner thread and its command queue: the one thread that steps a run.

MuJoCo kills the process when MjData is touched mid-step, so exactly one thread steps a run:
either the caller's (headless, flat out) or an `OwnerThread` paced to speed x real time. Other
threads `submit()` a command to the `CommandQueue` and wait on the future it returns; the owner
drains the queue at the start of each tick.

An exception out of a tick (a responder's bug, the physics blowing up) ends the owner thread,
not the process: it goes to `on_error`, and the run decides what that means (see `Run`). Once
the owner has stopped, the queue is closed: a command sent then fails at once with RunEnded,
where it would otherwise wait for an answer that never comes.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

CommandHandler = Callable[..., Any]


class RunEnded(RuntimeError):
    """The run's owner thread has stopped; it carries out no more commands."""


class CommandQueue:
    """Named commands other threads submit and the owner thread runs between ticks."""

    def __init__(self) -> None:
        self._queue: queue.Queue[tuple[str, tuple[Any, ...], Future[Any]]] = queue.Queue()
        self._handlers: dict[str, CommandHandler] = {}
        self._lock = threading.Lock()
        self._closed: Callable[[], Exception] | None = None
        self.arrived = threading.Event()
        """Set when a command is queued: an owner waiting out its pace wakes to carry it out."""

    def register(self, name: str, handler: CommandHandler) -> None:
        self._handlers[name] = handler

    def submit(self, name: str, *args: Any) -> Future[Any]:
        """Queue a command; the future holds the handler's result or its exception."""
        future: Future[Any] = Future()
        if name not in self._handlers:
            future.set_exception(KeyError(f"unknown command {name!r}"))
            return future
        with self._lock:
            if self._closed is not None:
                future.set_exception(self._closed())
                return future
            self._queue.put((name, args, future))
        self.arrived.set()
        return future

    def close(self, error: Callable[[], Exception]) -> None:
        """Refuse every command from now on, and fail those still queued, with `error()` (the
        first close's error stays)."""
        with self._lock:
            if self._closed is None:
                self._closed = error
            error = self._closed
        while True:
            try:
                _, _, future = self._queue.get_nowait()
            except queue.Empty:
                return
            if future.set_running_or_notify_cancel():
                future.set_exception(error())

    def drain(self, after_each: Callable[[], None]) -> None:
        """Run every queued command (owner thread only); `after_each` runs before a command's
        future is resolved, so whoever waits on it reads the command's effect."""
        while True:
            try:
                name, args, future = self._queue.get_nowait()
            except queue.Empty:
                return
            if not future.set_running_or_notify_cancel():
                continue
            try:
                result = self._handlers[name](*args)
            except Exception as exc:  # the caller sees it through the future
                future.set_exception(exc)
                continue
            try:
                after_each()
            except Exception as exc:
                future.set_exception(exc)
                raise
            future.set_result(result)


class OwnerThread:
    """Steps a run on its own thread, paced to `speed` x real time (None = flat out)."""

    def __init__(
        self,
        tick: Callable[[], None],
        *,
        sim_time: Callable[[], float],
        done: Callable[[], bool],
        paused: Callable[[], bool],
        on_exit: Callable[[], None],
        on_error: Callable[[Exception], None] | None = None,
        wake: threading.Event | None = None,
    ) -> None:
        """`on_error(exc)` gets an exception a tick raised (the thread then stops; without
        `on_error` the exception ends the thread as any would); `on_exit` runs last on the
        thread, whichever way it stopped. Setting `wake` ends a wait between ticks early (a
        command came): the next tick runs sooner in wall time, and the pace then waits the
        longer; which tick carries the command out does not change."""
        self._tick, self._sim_time, self._done = tick, sim_time, done
        self._paused, self._on_exit, self._on_error = paused, on_exit, on_error
        self._speed: float | None = None
        self._rebase = False
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._wake = wake or threading.Event()

    @property
    def running(self) -> bool:
        return self._thread is not None

    @property
    def alive(self) -> bool:
        """Whether the thread is stepping now (false once it stopped, however it stopped)."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def speed(self) -> float | None:
        return self._speed

    @speed.setter
    def speed(self, speed: float | None) -> None:
        # Pace from the moment of the change: measured from the start, a run slowed down would
        # crawl until it gave back the lead it built, and one sped up would race to catch up.
        self._speed = speed
        self._rebase = True

    def start(self, speed: float | None) -> None:
        if self._thread is not None:
            return
        self.speed = speed
        self._stop.clear()
        self._thread = threading.Thread(target=self._main, name="run-owner", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop stepping and wait for the thread (the run stays where it is)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def _main(self) -> None:
        try:
            self._step_until_done()
        except Exception as exc:
            if self._on_error is None:
                raise
            self._on_error(exc)
        finally:
            self._on_exit()

    def _step_until_done(self) -> None:
        wall0, sim0 = time.perf_counter(), self._sim_time()
        while not self._stop.is_set() and not self._done():
            if self._rebase:
                self._rebase = False
                wall0, sim0 = time.perf_counter(), self._sim_time()
            self._tick()
            speed = self._speed
            if speed is not None and speed > 0:
                ahead = (self._sim_time() - sim0) / speed - (time.perf_counter() - wall0)
                if ahead > 0:
                    self._wait(min(ahead, 0.1))
            if self._paused():
                self._wait(0.01)
                wall0, sim0 = time.perf_counter(), self._sim_time()

    def _wait(self, seconds: float) -> None:
        self._wake.wait(seconds)
        self._wake.clear()


class RateMeter:
    """Sim seconds per wall second, over windows of `window_s` wall seconds."""

    def __init__(self, window_s: float = 0.5) -> None:
        self.window_s = window_s
        self._wall = time.perf_counter()
        self._sim = 0.0
        self.rate = 0.0

    def update(self, sim_time: float) -> float:
        now = time.perf_counter()
        if now - self._wall >= self.window_s:
            self.rate = (sim_time - self._sim) / (now - self._wall)
            self._wall, self._sim = now, sim_time
        return self.rate
