"""The oracle detector: fires on the anomalies a scenario injected, as the route nears them.

It stands in for the doorway-boundary and cable detectors the dissertation did not build (it
triggered those by hand; autonomous detection is future work). It reads the anomalies the
scenario injected, as they lie now, from its `feed` at every `detect` (or is given them with
`set_anomalies`), and fires when the robot's planned route is about to take it onto
an anomaly: one of the next `lookahead` planned cells (the cell next to the anomaly, then the
anomaly) is an anomaly cell. It reports the anomaly's cells.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

from app.maps import Cell
from app.pipeline.detection.base import Cause, Detection, DetectionSource, Observation


@dataclass(frozen=True)
class InjectedAnomaly:
    """An anomaly the scenario put in the world, as the oracle is told about it.

    The runtime builds these from the simulator's anomaly list: a threshold's cells are the
    doorway's cells, a cable's are the cells its vertices lie in (`cells_along`), refreshed when
    the cable moves.
    """

    anomaly_id: str
    cause: Cause
    cells: frozenset[Cell]

    def __post_init__(self) -> None:
        object.__setattr__(self, "cells", frozenset((int(r), int(c)) for r, c in self.cells))


@dataclass
class _Watch:
    anomaly: InjectedAnomaly
    armed: bool = True
    resolved: bool = False
    fired_cells: frozenset[Cell] | None = None
    """The anomaly's cells when this watch last fired."""


class OracleDetector:
    """Fires when the planned route is about to take the robot onto an injected anomaly.

    "About to" means one of the next `lookahead` planned cells is an anomaly cell while the
    robot is not on one: with the default 2 the robot is about to enter the cell next to the
    anomaly on a route that goes onto it. A route that only passes alongside does not fire, so
    a doorway is crossed by the recovery exactly as often as the coverage route crosses it.

    Per anomaly it fires once per episode and re-arms when neither the robot's cell nor its next
    `lookahead` planned cells touch the anomaly, or when the anomaly lies in other cells than
    when it last fired (a pushed cable): then it fires even with the robot standing on it, as
    the route goes on over it (a sweep ends beside or on the cable's new place, and its dragged
    tail lay along the next route). `resolve` stops watching an anomaly for good (a person took
    it away).
    """

    def __init__(
        self, cause: Cause, anomalies: Iterable[InjectedAnomaly] = (), *, lookahead: int = 2
    ) -> None:
        if lookahead < 1:
            raise ValueError(f"lookahead must be >= 1, got {lookahead}")
        self.cause = cause
        self.lookahead = lookahead
        self._watches: dict[str, _Watch] = {}
        self.feed: Callable[[], Iterable[InjectedAnomaly]] | None = None
        """Where the anomalies lie now, read at each `detect` (the runtime's ground-truth
        feed); None keeps the list last given to `set_anomalies`."""
        self._fed: object = None
        self.set_anomalies(anomalies)

    @property
    def anomalies(self) -> list[InjectedAnomaly]:
        """The anomalies of this detector's cause still watched (not resolved)."""
        return [w.anomaly for w in self._watches.values() if not w.resolved]

    def set_anomalies(self, anomalies: Iterable[InjectedAnomaly]) -> None:
        """Replace the anomaly list (injected, removed or moved); other causes are ignored.

        Episode and resolved state are kept for ids that stay.
        """
        watches: dict[str, _Watch] = {}
        for anomaly in anomalies:
            if anomaly.cause != self.cause:
                continue
            old = self._watches.get(anomaly.anomaly_id)
            if old is None:
                watches[anomaly.anomaly_id] = _Watch(anomaly)
            else:
                watches[anomaly.anomaly_id] = _Watch(
                    anomaly, old.armed, old.resolved, old.fired_cells
                )
        self._watches = watches

    def resolve(self, anomaly_id: str) -> None:
        """Stop watching an anomaly (unknown ids are ignored: it may have been removed)."""
        watch = self._watches.get(anomaly_id)
        if watch is not None:
            watch.resolved = True

    def detect(self, obs: Observation) -> Detection | None:
        if self.feed is not None:
            fed = self.feed()
            if fed is not self._fed:  # the feed hands back the same list until it changes
                self.set_anomalies(fed)
                self._fed = fed
        ahead = obs.planned_cells[: self.lookahead]
        fired: Detection | None = None
        for watch in self._watches.values():
            if watch.resolved:
                continue
            cells = watch.anomaly.cells
            entering = next((c for c in ahead if c in cells), None)
            on_it = obs.cell in cells
            if entering is None and not on_it:
                watch.armed = True
                continue
            moved = watch.fired_cells is not None and cells != watch.fired_cells
            if moved:
                watch.armed = True
            if fired is not None or not watch.armed or entering is None or (on_it and not moved):
                continue
            watch.armed = False
            watch.fired_cells = cells
            fired = Detection(
                cause=self.cause,
                cells=tuple(sorted(cells)),
                evidence={"entering": list(entering), "cells_ahead": ahead.index(entering) + 1},
                sim_time=obs.sim_time,
                tick=obs.tick,
                robot_cell=obs.cell,
                anomaly_id=watch.anomaly.anomaly_id,
                source=DetectionSource.ORACLE,
            )
        return fired

    def reset(self) -> None:
        for watch in self._watches.values():
            watch.armed = True
            watch.resolved = False
