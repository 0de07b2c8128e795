"""SnapshotBuilder: the owner thread's copy of everything readers show of a run.

Built after every tick and after every command, so it must stay cheap: the cleaned set is
re-frozen only when it grew, and a tree's shape (node ids, names, types, parents, depths) is
worked out once per tree and only its statuses are read each tick.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from app.anomalies import ANOMALY_KINDS
from app.maps import Cell
from app.pipeline.recovery.fmea import Severity, SeverityKind, SeverityLevel
from app.runtime.state import (
    AnomalyState,
    InterventionState,
    RecoveryState,
    RunSnapshot,
    TreeNodeState,
)

if TYPE_CHECKING:
    from app.runtime.run import Run

RECENT_RECORDS = 50
"""A snapshot carries the open requests for help, and this many of the latest acknowledged ones
and of the latest recoveries: every snapshot goes to every viewer, and a run a script keeps
injecting into would otherwise send a longer one each time (the result and the events keep
them all)."""
ROUTE_AHEAD_CELLS = 40
"""How many cells of the route ahead a snapshot carries (the whole route is not needed to draw
the next stretch)."""


class SnapshotBuilder:
    """Builds `RunSnapshot`s of one run (owner thread only)."""

    def __init__(self, run: Run, wall_clock: Callable[[], float]) -> None:
        self._run = run
        self._wall_clock = wall_clock
        self._cleaned: frozenset[Cell] = frozenset()
        self._tree_root: Any = None
        self._tree_shape: tuple[tuple[Any, TreeNodeState], ...] = ()
        self._first_seen: dict[int, float] = {}
        # The run replaces its record lists whole when they change: rebuild only then (a run
        # with hundreds of records rebuilt them every tick, 20 times a second).
        self._records_of: tuple[Any, Any] = (None, None)
        self._records: tuple[tuple[InterventionState, ...], tuple[RecoveryState, ...]] = ((), ())

    def route_ahead(self, limit: int | None = ROUTE_AHEAD_CELLS) -> tuple[Cell, ...]:
        """The robot's cell, then the targets of the coming instructions, at most `limit` cells
        (None: the whole remaining route)."""
        run = self._run
        pose = run.sim.true_pose()
        cells: list[Cell] = [run.grid.world_to_cell(pose.x, pose.y)]
        executor = run.executor
        end = None if limit is None else executor.cursor + limit
        for instruction in executor.instructions[executor.cursor : end]:
            if instruction.cell is not None and tuple(instruction.cell) != cells[-1]:
                cells.append((int(instruction.cell[0]), int(instruction.cell[1])))
        return tuple(cells[:limit])

    def build(self) -> RunSnapshot:
        run = self._run
        sim, executor = run.sim, run.executor
        pose = sim.true_pose()
        if len(self._cleaned) != len(run.cleaned):
            self._cleaned = frozenset(run.cleaned)
        quat = sim.imu().quat
        return RunSnapshot(
            sim_time=sim.sim_time,
            wall_time=self._wall_clock(),
            state=run.state,
            detail=run.detail,
            pose=(pose.x, pose.y, pose.yaw),
            command=executor.motion.command,
            tilt=sim.tilt(),
            coverage=run.coverage,
            cleaned_cells=len(run.cleaned),
            reachable_cells=run.grid.reachable_count,
            active_tree=executor.active_tree_name,
            nodes=self._nodes(),
            carrot=executor.motion.carrot(),
            failure_reason=run.failure_reason,
            executor_mode=executor.mode.value,
            body_wxyz=(float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])),
            body_z=float(sim.position()[2]),
            cleaned=self._cleaned,
            route_ahead=() if run.finished else self.route_ahead(),
            anomalies=self._anomalies(),
            interventions=self._interventions(),
            recoveries=self._recoveries(),
            interventions_total=len(run.interventions),
            recoveries_total=len(run.recoveries),
            real_time_factor=run.real_time_factor,
            blocked=tuple(run.blocked_cells()),
            cleanable_coverage=run.cleanable_coverage,
        )

    def _nodes(self) -> tuple[TreeNodeState, ...]:
        root = self._run.executor.active_root
        if root is None or self._run.executor.active_tree_name is None:
            return ()
        if root is not self._tree_root:
            self._tree_root, self._tree_shape = root, _tree_shape(root)
        return tuple(
            TreeNodeState(s.id, s.name, s.type, node.status.value, s.parent, s.depth)
            for node, s in self._tree_shape
        )

    def _anomalies(self) -> tuple[AnomalyState, ...]:
        run = self._run
        items = run.schedule.active()
        if not items:
            return ()
        live = {a.id: a for a in run.sim.anomalies()}
        out = []
        for item in items:
            kind = ANOMALY_KINDS[item.entry.type]
            active = live.get(item.sim_id)  # type: ignore[arg-type]
            out.append(
                AnomalyState(
                    id=int(item.sim_id),  # type: ignore[arg-type]
                    type=kind.name,
                    cells=item.cells,
                    added_at=item.added_at,
                    auto_placed=item.auto_placed,
                    reason=item.reason,
                    drawing=kind.drawing(active) if active is not None else kind.drawing(None),
                )
            )
        return tuple(out)

    def _interventions(self) -> tuple[InterventionState, ...]:
        self._refresh_records()
        return self._records[0]

    def _recoveries(self) -> tuple[RecoveryState, ...]:
        self._refresh_records()
        return self._records[1]

    def _refresh_records(self) -> None:
        run = self._run
        if self._records_of[0] is run.interventions and self._records_of[1] is run.recoveries:
            return
        self._records_of = (run.interventions, run.recoveries)
        done = [i for i, item in enumerate(run.interventions) if item.get("acked_at") is not None]
        keep = set(done[-RECENT_RECORDS:])
        self._records = (
            tuple(
                self._intervention(item)
                for i, item in enumerate(run.interventions)
                if i in keep or item.get("acked_at") is None
            ),
            tuple(_recovery(r) for r in run.recoveries[-RECENT_RECORDS:]),
        )

    def _intervention(self, item: dict[str, Any]) -> InterventionState:
        key = int(item["id"])
        if key not in self._first_seen:
            self._first_seen[key] = self._wall_clock()
        return InterventionState(
            id=key,
            cause=str(item["cause"]),
            message=str(item["message"]),
            raised_at=float(item["raised_at"]),
            raised_wall=self._first_seen[key],
            acked_at=item.get("acked_at"),
            response_id=item.get("response_id"),
            severity=_severity(item.get("severity")),
        )


def _severity(item: dict[str, str] | None) -> Severity | None:
    if not item:
        return None
    return Severity(SeverityKind(item["kind"]), SeverityLevel(item["level"]))


def _recovery(item: dict[str, Any]) -> RecoveryState:
    solution = item.get("solution")
    name = item.get("tree") or (solution.get("tree") if isinstance(solution, dict) else None)
    return RecoveryState(
        id=int(item["id"]),
        cause=str(item["cause"]),
        solution=str(name or "manual"),
        started_at=float(item["started_at"]),
        finished_at=item.get("finished_at"),
        outcome=str(item.get("outcome") or "running"),
    )


def _tree_shape(root: Any) -> tuple[tuple[Any, TreeNodeState], ...]:
    """Every node of a py_trees tree with its static description, root first, depth first."""
    nodes = list(root.iterate())  # children before their parent
    ids = {id(node): f"n{index}" for index, node in enumerate(nodes)}
    children: dict[Any, list[Any]] = {}
    for node in nodes:
        children.setdefault(id(node.parent) if node.parent is not None else None, []).append(node)
    out: list[tuple[Any, TreeNodeState]] = []

    def visit(node: Any, depth: int) -> None:
        parent = ids.get(id(node.parent)) if node.parent is not None else None
        state = TreeNodeState(ids[id(node)], node.name, type(node).__name__, "", parent, depth)
        out.append((node, state))
        for child in children.get(id(node), []):
            visit(child, depth + 1)

    visit(root, 0)
    return tuple(out)
