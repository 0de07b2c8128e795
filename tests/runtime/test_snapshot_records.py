"""A snapshot carries the open requests and only the latest acknowledged ones and recoveries: a
run a script keeps injecting into must not send a longer snapshot to every viewer each time."""

from __future__ import annotations

from pathlib import Path

from app.runtime import Run
from app.runtime.snapshots import RECENT_RECORDS
from app.scenario import Scenario

MAP = str(Path(__file__).resolve().parents[2] / "tests" / "api" / "two_rooms.txt")


def test_the_snapshot_keeps_the_latest_records_and_counts_them_all():
    run = Run(Scenario.from_dict({"map": MAP, "pipeline": True, "auto_ack_s": 0.1}))
    asked = RECENT_RECORDS + 12
    for _ in range(asked):
        run.submit("inject_detection", "wheels_off_ground", [])
        for _ in range(40):
            run.tick()
            if all(i["acked_at"] is not None for i in run.interventions):
                break
    assert len(run.interventions) == asked and len(run.recoveries) >= asked
    # The report keeps the dicts of settled records: they must still be what the records say.
    ctl = run.recovery
    assert run.interventions == [i.to_dict() for i in ctl.interventions]
    assert run.recoveries == [r.to_dict() for r in ctl.responses]
    # One more request left open: it is listed whatever its age.
    run.submit("inject_detection", "wheels_off_ground", [])
    run.tick()
    run.tick()
    snap = run.snapshot
    assert snap.interventions_total == asked + 1 == len(run.interventions)
    assert snap.recoveries_total == len(run.recoveries)
    done = [i for i in snap.interventions if i.acknowledged]
    assert len(done) == RECENT_RECORDS
    assert [i.id for i in done] == [
        int(i["id"]) for i in run.interventions[-RECENT_RECORDS - 1 : -1]
    ]
    assert [i.id for i in snap.pending_interventions] == [int(run.interventions[-1]["id"])]
    assert len(snap.recoveries) == RECENT_RECORDS
    assert snap.recoveries[-1].id == run.recoveries[-1]["id"]
