"""Interventions: the requests for a person's help, from raising one to resuming coverage.

The recovery controller owns one `InterventionDesk`. The controller raises a request when a
response needs a person (a MANUAL solution, a cause with no responder, a plan that cannot be
made, a recovery that failed); the desk keeps the open ones (raised and not yet resumed from),
lists the unacknowledged ones most urgent first, takes their acknowledgements (by a person, or
`auto_ack_s` sim seconds after raising in headless runs), settles what the person dealt with
for good, and tells the controller when every open request is acknowledged and the robot is
upright again.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from typing import Any

from app.geometry import tilt_from_quat
from app.pipeline.detection.bank import DetectorBank
from app.pipeline.detection.base import Cause, Detection, Observation
from app.pipeline.events import InterventionAckedEvent, InterventionRaisedEvent
from app.pipeline.recovery.arbitration import DetectionQueue, same_anomaly
from app.pipeline.recovery.memory import DetectionMemory
from app.pipeline.recovery.records import (
    Intervention,
    InterventionError,
    ResponseOutcome,
    ResponseRecord,
)


def _urgency(intervention: Intervention) -> tuple[int, int, float, int]:
    return intervention.urgency


class InterventionDesk:
    """Every intervention raised, the open ones, and what acknowledging one sets in motion.

    Args:
        memory: the controller's detection memory (a settled anomaly is forgotten there).
        queue: the controller's detection queue (what waits about a settled anomaly leaves it).
        record_of: the response an intervention is about, if any.
        finish: ends a response still running when coverage resumes (a manual solution: the
            person's help was the solution).
        mark: notes a key and value on a detection's entry in the run JSON's `detections`.
        emit: publishes an event of the given type with the given fields (the controller's).
        clock: the controller's sim time (of its last tick).
        auto_ack_s, on_acknowledged, detectors, tilt_limit, settled_by_person: as given to
            `RecoveryController`.
    """

    def __init__(
        self,
        memory: DetectionMemory,
        queue: DetectionQueue,
        *,
        record_of: Callable[[Intervention], ResponseRecord | None],
        finish: Callable[[ResponseRecord], None],
        mark: Callable[[Detection, str, Any], None],
        emit: Callable[..., None],
        clock: Callable[[], float],
        auto_ack_s: float | None = None,
        on_acknowledged: Callable[[Intervention], None] | None = None,
        detectors: DetectorBank | None = None,
        tilt_limit: float = 0.4,
        settled_by_person: Collection[Cause] = (),
    ) -> None:
        self.memory = memory
        self.queue = queue
        self._record_of = record_of
        self._finish = finish
        self._mark = mark
        self._emit = emit
        self._clock = clock
        self.auto_ack_s = auto_ack_s
        self.on_acknowledged = on_acknowledged
        self.detectors = detectors
        self.tilt_limit = tilt_limit
        self.settled_by_person = frozenset(settled_by_person)
        self.interventions: list[Intervention] = []
        """Every intervention raised, oldest first."""
        self.open: list[Intervention] = []
        """Interventions raised and not yet resumed from (acknowledged or not)."""

    @property
    def pending(self) -> tuple[Intervention, ...]:
        """Every request not acknowledged yet, most urgent first (FMEA level, permanent before
        transient, then the oldest)."""
        return tuple(sorted((i for i in self.open if not i.acknowledged), key=_urgency))

    @property
    def current(self) -> Intervention | None:
        """The most urgent unacknowledged request; once all are acknowledged, the most urgent
        one the robot is still held for (until it is upright); None when nothing is open."""
        pending = self.pending
        if pending:
            return pending[0]
        return min(self.open, key=_urgency, default=None)

    def answering(self, detection: Detection) -> bool:
        """Whether an open unacknowledged request is about the same anomaly."""
        return any(
            record is not None and same_anomaly(detection, record.detection)
            for i in self.open
            if not i.acknowledged
            for record in (self._record_of(i),)
        )

    def request(self, message: str, record: ResponseRecord) -> Intervention:
        """Raise a request for a person's help about `record`'s detection."""
        intervention = Intervention(
            id=len(self.interventions) + 1,
            cause=record.detection.cause.value,
            message=message,
            raised_at=self._clock(),
            response_id=record.id,
            severity=record.row.severity,
        )
        record.intervention_id = intervention.id
        self.interventions.append(intervention)
        self.open.append(intervention)
        self._emit(
            InterventionRaisedEvent,
            intervention_id=intervention.id,
            cause=intervention.cause,
            message=message,
        )
        return intervention

    def acknowledge(
        self, intervention_id: int | None = None, *, by: str = "person"
    ) -> Intervention:
        """Acknowledge one pending intervention (see `RecoveryController.acknowledge`)."""
        waiting = self.pending
        if not waiting:
            raise InterventionError("no intervention is waiting for an acknowledgement")
        if intervention_id is None:
            pending = waiting[0]
        else:
            found = next((i for i in waiting if i.id == intervention_id), None)
            if found is None:
                raise InterventionError(
                    f"intervention {intervention_id} is not pending "
                    f"(pending: {', '.join(str(i.id) for i in waiting)})"
                )
            pending = found
        now = self._clock()
        pending.acked_at = now
        pending.acked_by = by
        self._settle(pending)
        self._emit(
            InterventionAckedEvent,
            intervention_id=pending.id,
            by=by,
            waited_s=now - pending.raised_at,
        )
        if self.on_acknowledged is not None:
            self.on_acknowledged(pending)
        return pending

    def poll(self, obs: Observation, *, replan: bool) -> bool | None:
        """Acknowledge the requests whose `auto_ack_s` is up; then, once every open request is
        acknowledged and the robot is upright, close them all and end the responses they held.
        Returns None while the robot stays held, else whether coverage resumes with a new plan
        (`replan`, or a request's own response that asked for one). Call with requests open."""
        if self.auto_ack_s is not None:
            for pending in self.pending:
                if obs.sim_time - pending.raised_at >= self.auto_ack_s - 1e-9:
                    self.acknowledge(pending.id, by="auto")
        if any(not i.acknowledged for i in self.open) or not self._upright(obs):
            return None
        for intervention in sorted(self.open, key=lambda i: i.id):
            intervention.resumed_at = obs.sim_time
            record = self._record_of(intervention)
            if record is not None and record.replan is not None:
                replan = replan or record.replan  # a request that blocked cells needs a new plan
            if record is not None and record.outcome is ResponseOutcome.RUNNING:
                self._finish(record)  # a manual solution: done
        self.open = []
        return replan

    def _upright(self, obs: Observation) -> bool:
        return tilt_from_quat(obs.imu.quat) <= self.tilt_limit and any(obs.contacts.wheels_on_floor)

    def _settle(self, intervention: Intervention) -> None:
        record = self._record_of(intervention)
        if record is None or record.detection.cause not in self.settled_by_person:
            return
        entry = self.memory.match(record.detection)
        if entry is not None:
            self.memory.forget(entry)
        # The person took it away: nothing waiting about it is left to answer.
        for waiting in self.queue.take_same(record.detection):
            self._mark(waiting, "handling", "merged")
        self._resolve(record)

    def _resolve(self, record: ResponseRecord) -> None:
        """Tell the oracle of the record's cause to stop watching its anomaly (the person took
        it away)."""
        anomaly_id = record.detection.anomaly_id
        if self.detectors is None or anomaly_id is None:
            return
        oracle = self.detectors.oracle(record.detection.cause)
        if oracle is not None:
            oracle.resolve(anomaly_id)
