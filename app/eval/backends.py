"""Where the evaluation's runs execute: a pool of local processes, or Ray tasks.

Both take the same job dicts and give back `run_case`'s result dicts in the order they finish,
so for the same seed both give the same results (wall times aside). A backend is submitted to,
polled with `next_done`, and closed; `terminate` stops the runs still going (Ctrl-C).
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import signal
from typing import Any, Protocol

from app.eval.execute import run_case


class BackendError(RuntimeError):
    """A backend that cannot start (Ray not installed, no cluster at RAY_ADDRESS)."""


class Backend(Protocol):
    def submit(self, job: dict[str, Any]) -> None: ...

    def next_done(self, timeout: float) -> dict[str, Any] | None:
        """The next finished result, or None when none finished within `timeout`."""
        ...

    def close(self) -> None: ...

    def terminate(self) -> None: ...


def default_jobs() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)


def _ignore_sigint() -> None:
    # Ctrl-C is the parent's to handle: it keeps the finished rows and terminates the pool.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class ProcessBackend:
    """`jobs` worker processes (spawned: the parent may hold threads and plotting state)."""

    def __init__(self, jobs: int) -> None:
        context = multiprocessing.get_context("spawn")
        self._pool = context.Pool(max(1, jobs), initializer=_ignore_sigint)
        self._done: queue.Queue[dict[str, Any]] = queue.Queue()

    def submit(self, job: dict[str, Any]) -> None:
        def failed(exc: BaseException) -> None:
            self._done.put({"key": job["key"], "result": None, "error": repr(exc), "path": []})

        self._pool.apply_async(run_case, (job,), callback=self._done.put, error_callback=failed)

    def next_done(self, timeout: float) -> dict[str, Any] | None:
        try:
            return self._done.get(timeout=timeout)
        except queue.Empty:
            return None

    def close(self) -> None:
        self._pool.close()
        self._pool.join()

    def terminate(self) -> None:
        self._pool.terminate()
        self._pool.join()


class RayBackend:
    """Each run a Ray task: `ray.init()` starts Ray locally, or joins the cluster at
    RAY_ADDRESS. `jobs` bounds the runs in flight (one CPU each)."""

    def __init__(self, jobs: int) -> None:
        try:
            import ray
        except ImportError:
            raise BackendError(
                "--backend ray needs Ray: pip install 'vacuum-recovery[ray]' (or pip install ray)"
            ) from None
        self._ray = ray
        if not ray.is_initialized():
            address = os.environ.get("RAY_ADDRESS")
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        self._task = ray.remote(num_cpus=1)(run_case)
        self._jobs = max(1, jobs)
        self._waiting: list[dict[str, Any]] = []
        self._running: list[Any] = []

    def submit(self, job: dict[str, Any]) -> None:
        self._waiting.append(job)
        self._fill()

    def _fill(self) -> None:
        while self._waiting and len(self._running) < self._jobs:
            self._running.append(self._task.remote(self._waiting.pop(0)))

    def next_done(self, timeout: float) -> dict[str, Any] | None:
        if not self._running:
            return None
        ready, self._running = self._ray.wait(self._running, num_returns=1, timeout=timeout)
        self._fill()
        return self._ray.get(ready[0]) if ready else None

    def close(self) -> None:
        self._waiting.clear()

    def terminate(self) -> None:
        for ref in self._running:
            self._ray.cancel(ref, force=True)
        self._running.clear()
        self._waiting.clear()


def make_backend(name: str, jobs: int) -> Backend:
    if name == "process":
        return ProcessBackend(jobs)
    if name == "ray":
        return RayBackend(jobs)
    raise BackendError(f"unknown backend {name!r} (process or ray)")
