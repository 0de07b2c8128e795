"""Cliff: a drop-off in the floor (a stair edge), the floor missing under one cell.

app/sim cuts a real hole in the MuJoCo floor under the cell, with the storey below `depth_m`
down: a robot that drives over the edge falls in (the referee's `fell_off_cliff`). The robot
senses it with the downward cliff sensors at its front (real vacuums carry four): a sensor over
the hole reads no floor within its range, and the pipeline answers `shear_cliff` by backing
away and marking the cell no-go.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from app.anomalies.base import (
    AnomalyEntry,
    FloorCellKind,
    KindContext,
    check_floor_cell,
    optional_number,
)
from app.anomalies.box import boxes_ahead
from app.maps import Cell, GridMap


@dataclass(frozen=True)
class Cliff:
    """The floor of `cell` missing, the floor below `depth_m` down (a stair is ~0.18 m)."""

    kind: ClassVar[str] = "cliff"

    cell: Cell
    depth_m: float = 0.25

    def __post_init__(self) -> None:
        object.__setattr__(self, "cell", (int(self.cell[0]), int(self.cell[1])))


MIN_DEPTH_M = 0.08
"""Shallower than this is a step, not a cliff: the cliff sensors' range is shorter than it."""
MAX_DEPTH_M = 1.0


def validate_cliff(grid: GridMap, spec: Cliff) -> None:
    what = "cliff"
    check_floor_cell(grid, spec.cell, what)
    if not MIN_DEPTH_M <= spec.depth_m <= MAX_DEPTH_M:
        raise ValueError(
            f"{what}: depth_m must be in [{MIN_DEPTH_M}, {MAX_DEPTH_M}] m, got {spec.depth_m}"
        )


class CliffKind(FloorCellKind):
    """A hole in the floor of one cell; the robot must never drive into it."""

    name: ClassVar[str] = "cliff"
    label: ClassVar[str] = "Cliff"
    description: ClassVar[str] = "A drop-off (a stair edge): the floor of one cell is missing"
    cause: ClassVar[str] = "shear_cliff"
    failure_label: ClassVar[str] = "fell_off_cliff"
    colour: ClassVar[str] = "#111827"
    placed_on: ClassVar[str] = "cliff (hole) at {cell}"
    placed_ahead: ClassVar[str] = "cliff (hole) on the route {index} cells ahead, at {cell}"
    none_ahead: ClassVar[str] = (
        "type: no cell a few cells ahead on the route for a cliff; give 'cell'"
    )
    params: ClassVar[Mapping[str, str]] = {"depth_m": "how far down the floor below is, metres"}

    def parse_params(self, value: Mapping[str, Any], where: str) -> dict[str, Any]:
        depth = optional_number(value.get("depth_m"), f"{where}.depth_m", positive=True)
        return {} if depth is None else {"depth_m": depth}

    def sim_spec(self, entry: AnomalyEntry, *, validate_on: GridMap | None = None) -> Cliff:
        depth = entry.param("depth_m")
        spec = (
            Cliff(self.one_cell(entry))
            if depth is None
            else Cliff(self.one_cell(entry), depth_m=depth)
        )
        if validate_on is not None:
            validate_cliff(validate_on, spec)
        return spec

    def cells_ahead(self, ctx: KindContext, route: Sequence[Cell]) -> Iterator[tuple[Cell, int]]:
        # The cells a box may stand on (not the dock, the robot's cell or a doorway: a hole in
        # a doorway would cut a room off) are the cells a hole may open in.
        return boxes_ahead(ctx, route)


CLIFF = CliffKind()
