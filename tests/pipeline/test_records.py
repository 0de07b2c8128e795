"""The run's report reuses the dicts of settled records and makes the others afresh."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from app.pipeline.recovery.records import Intervention, SettledDicts


@dataclass
class _Rec:
    id: int
    settled: bool = False
    made: list[int] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        self.made.append(self.id)
        return {"id": self.id, "settled": self.settled}


def test_a_settled_record_is_serialised_once_and_an_open_one_every_time():
    records = [_Rec(1, settled=True), _Rec(2), _Rec(3, settled=True)]
    cache = SettledDicts()
    first = cache.of(records)
    second = cache.of(records)
    assert first == second == [r.to_dict() for r in records]
    for r in records:
        r.made.clear()
    cache.of(records)
    assert [r.made for r in records] == [[], [2], []]
    # Settling out of order: the open record in the middle settles later and is then kept too.
    records[1].settled = True
    assert [d["settled"] for d in cache.of(records)] == [True, True, True]
    records[1].made.clear()
    records.append(_Rec(4))
    assert [d["id"] for d in cache.of(records)] == [1, 2, 3, 4]
    assert records[1].made == []


def test_an_intervention_settles_only_once_the_run_resumed_after_it():
    item = Intervention(id=1, cause="wheels_off_ground", message="m", raised_at=1.0)
    cache = SettledDicts()
    assert cache.of([item])[0]["acked_at"] is None
    item.acked_at, item.acked_by = 2.0, "person"
    assert cache.of([item])[0]["acked_at"] == 2.0
    assert cache.of([item])[0]["resumed_at"] is None
    item.resumed_at = 3.0
    assert cache.of([item])[0]["resumed_at"] == 3.0
