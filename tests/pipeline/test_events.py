"""Event bus: typed events with both clocks, subscribers, history, a bad reader dropped; every
event type defined in the one events module."""

from __future__ import annotations

import importlib
import pkgutil
import threading

import app.pipeline
from app.pipeline.events import Event, EventBus, RunFinished, StateChanged


def test_publish_reaches_subscribers_and_history():
    bus = EventBus(history=3)
    got = []
    unsubscribe = bus.subscribe(got.append)
    for i in range(4):
        bus.publish(
            StateChanged(sim_time=i, wall_time=100.0 + i, state="cleaning", previous="idle")
        )
    assert [e.sim_time for e in got] == [0, 1, 2, 3]
    assert [e.sim_time for e in bus.history()] == [1, 2, 3]
    unsubscribe()
    bus.publish(
        RunFinished(
            sim_time=9,
            wall_time=1,
            success=True,
            state="docked",
            failure_reason="none",
            coverage=1.0,
        )
    )
    assert len(got) == 4 and bus.history("run_finished")[0].success


def test_to_dict_is_json_ready():
    event = StateChanged(sim_time=1.5, wall_time=2.0, state="error", previous="cleaning")
    assert event.to_dict() == {
        "kind": "state_changed",
        "sim_time": 1.5,
        "wall_time": 2.0,
        "state": "error",
        "previous": "cleaning",
        "detail": "",
    }


def test_a_raising_subscriber_is_dropped_and_others_still_hear():
    bus = EventBus()
    got = []

    def bad(event):
        raise RuntimeError("boom")

    bus.subscribe(bad)
    bus.subscribe(got.append)
    for _ in range(2):
        bus.publish(StateChanged(sim_time=0, wall_time=0, state="a", previous="b"))
    assert len(got) == 2


def test_publish_from_threads():
    bus = EventBus(history=10_000)
    threads = [
        threading.Thread(
            target=lambda: [
                bus.publish(StateChanged(sim_time=0, wall_time=0, state="a", previous="b"))
                for _ in range(500)
            ]
        )
        for _ in range(4)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(bus.history()) == 2000


def _subclasses(cls: type) -> set[type]:
    out = set()
    for sub in cls.__subclasses__():
        out |= {sub, *_subclasses(sub)}
    return out


def test_every_event_type_is_defined_in_the_events_module():
    for module in pkgutil.walk_packages(app.pipeline.__path__, "app.pipeline."):
        importlib.import_module(module.name)
    elsewhere = {
        f"{cls.__module__}.{cls.__qualname__}"
        for cls in _subclasses(Event)
        if cls.__module__ != "app.pipeline.events" and not cls.__module__.startswith("tests")
    }
    assert elsewhere == set()
    kinds = [cls.kind for cls in _subclasses(Event)]
    assert len(kinds) == len(set(kinds))  # a kind names one event type in JSON
