"""The owner thread's pacing and its command queue, on a fake run (no simulator)."""

from __future__ import annotations

import threading
import time

import pytest

from app.runtime.owner import CommandQueue, OwnerThread


class FakeRun:
    """Each tick advances sim time by one 50 ms control tick."""

    def __init__(self) -> None:
        self.sim_time = 0.0
        self.lock = threading.Lock()

    def tick(self) -> None:
        with self.lock:
            self.sim_time += 0.05


def sim_advance(run: FakeRun, wall_s: float) -> float:
    start = run.sim_time
    time.sleep(wall_s)
    return run.sim_time - start


@pytest.fixture
def paced():
    run = FakeRun()
    owner = OwnerThread(
        run.tick,
        sim_time=lambda: run.sim_time,
        done=lambda: False,
        paused=lambda: False,
        on_exit=lambda: None,
    )
    yield run, owner
    owner.stop()


def test_slowing_down_paces_from_the_change_not_from_the_start(paced):
    run, owner = paced
    owner.start(20.0)
    time.sleep(0.5)  # about 10 s of sim time ahead of a 2x clock started at the same moment
    owner.speed = 2.0
    # Paced from the start, the run would stand still until wall time caught up (about 4.5 s).
    assert sim_advance(run, 0.5) >= 0.3


def test_speeding_up_does_not_race_to_catch_up(paced):
    run, owner = paced
    owner.start(2.0)
    time.sleep(0.5)
    owner.speed = 20.0
    # Paced from the start, the run would go flat out until 20x of the whole elapsed time.
    assert sim_advance(run, 0.3) <= 0.3 * 20 * 2


def test_commands_run_in_order_and_report_errors():
    queue = CommandQueue()
    seen: list[str] = []
    queue.register("note", seen.append)
    queue.register("fail", lambda: 1 / 0)
    first, bad, second = queue.submit("note", "a"), queue.submit("fail"), queue.submit("note", "b")
    unknown = queue.submit("nope")
    published: list[int] = []
    queue.drain(after_each=lambda: published.append(len(seen)))
    assert seen == ["a", "b"] and first.result() is None and second.result() is None
    assert isinstance(bad.exception(), ZeroDivisionError)
    assert isinstance(unknown.exception(), KeyError)
    # The snapshot is published after each command that ran, before its future resolves.
    assert published == [1, 2]


def test_an_exception_in_a_tick_goes_to_on_error_and_the_thread_ends_cleanly():
    ticks: list[int] = []
    failures: list[Exception] = []
    exited = threading.Event()

    def tick() -> None:
        ticks.append(1)
        if len(ticks) == 3:
            raise ZeroDivisionError("a responder's bug")

    owner = OwnerThread(
        tick,
        sim_time=lambda: 0.05 * len(ticks),
        done=lambda: False,
        paused=lambda: False,
        on_exit=exited.set,
        on_error=failures.append,
    )
    owner.start(None)
    assert exited.wait(5)
    owner.stop()
    assert len(ticks) == 3 and [type(e) for e in failures] == [ZeroDivisionError]


def test_a_closed_queue_fails_queued_and_later_commands_at_once():
    queue = CommandQueue()
    queue.register("note", lambda: "done")
    queued = queue.submit("note")
    queue.close(lambda: RuntimeError("the run has ended"))
    later = queue.submit("note")
    for future in (queued, later):
        assert "ended" in str(future.exception(timeout=0))
    queue.close(lambda: RuntimeError("closed again"))
    assert "ended" in str(queue.submit("note").exception(timeout=0))  # the first reason stays


def test_a_command_whose_snapshot_fails_reports_it_and_stops_the_drain():
    queue = CommandQueue()
    queue.register("note", lambda: "done")
    future = queue.submit("note")

    def broken_snapshot() -> None:
        raise FloatingPointError("not finite")

    with pytest.raises(FloatingPointError):
        queue.drain(after_each=broken_snapshot)
    assert isinstance(future.exception(timeout=0), FloatingPointError)
