"""Rug: a small surface change, a mat about 1 cm thick with more grip on top than the floor.

The FMEA's small_surface_change: its answer is to meet the edge square on and cross slowly
(`perpendicular_alignment_and_speed`). app/sim builds it as a static slab over one cell, its
contacts taking precedence over the wheels' (MuJoCo `priority`) with friction 1.5. Measured in
docs/simulation.md: at 1 cm the robot climbs it at every approach angle from 10 to 90 degrees,
at 0.15 and 0.3 m/s, its heading pushed by at most 4 degrees: this physics never makes a
1 cm rug fail, and the pipeline-off runs say so. The floor array sees it as a step up to a flat
plateau, not a ridge (app/pipeline/detection/ridges.py).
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

RUG_HEIGHT_M = 0.010
RUG_FRICTION = 1.5
"""The floor's is 1.0: a pile grips the wheels better than a hard floor."""
MIN_RUG_HEIGHT_M = 0.005
MAX_RUG_HEIGHT_M = 0.015
"""Above the floor array's 8 mm raised rule at the default; under half a threshold."""


@dataclass(frozen=True)
class Rug:
    """A slab `height_m` thick over the whole of `cell`, friction `friction` on top."""

    kind: ClassVar[str] = "rug"

    cell: Cell
    height_m: float = RUG_HEIGHT_M
    friction: float = RUG_FRICTION

    def __post_init__(self) -> None:
        object.__setattr__(self, "cell", (int(self.cell[0]), int(self.cell[1])))


def validate_rug(grid: GridMap, spec: Rug) -> None:
    check_floor_cell(grid, spec.cell, "rug")
    if not MIN_RUG_HEIGHT_M <= spec.height_m <= MAX_RUG_HEIGHT_M:
        raise ValueError(
            f"rug: height_m must be in [{MIN_RUG_HEIGHT_M}, {MAX_RUG_HEIGHT_M}] m, "
            f"got {spec.height_m}"
        )
    if not 0.5 <= spec.friction <= 3.0:
        raise ValueError(f"rug: friction must be in [0.5, 3.0], got {spec.friction}")


class RugKind(FloorCellKind):
    """A thin mat over one floor cell; the robot crosses it square on and slowly."""

    name: ClassVar[str] = "rug"
    label: ClassVar[str] = "Rug"
    description: ClassVar[str] = "A mat about 1 cm thick with more grip than the floor"
    cause: ClassVar[str] = "small_surface_change"
    failure_label: ClassVar[str] = "stuck_on_rug"
    colour: ClassVar[str] = "#a16207"
    params: ClassVar[Mapping[str, str]] = {"height_m": "how thick it is, metres"}
    placed_on: ClassVar[str] = "rug on {cell}"
    placed_ahead: ClassVar[str] = "rug on the route {index} cells ahead, on {cell}"
    none_ahead: ClassVar[str] = (
        "type: no cell a few cells ahead on the route for a rug; give 'cell'"
    )

    def parse_params(self, value: Mapping[str, Any], where: str) -> dict[str, Any]:
        height = optional_number(value.get("height_m"), f"{where}.height_m", positive=True)
        return {} if height is None else {"height_m": height}

    def sim_spec(self, entry: AnomalyEntry, *, validate_on: GridMap | None = None) -> Rug:
        spec = Rug(self.one_cell(entry), height_m=entry.param("height_m", RUG_HEIGHT_M))
        if validate_on is not None:
            validate_rug(validate_on, spec)
        return spec

    def cells_ahead(self, ctx: KindContext, route: Sequence[Cell]) -> Iterator[tuple[Cell, int]]:
        # Where a box may stand (not the dock, the robot's cell or a doorway, where a rug's
        # edge would lie on the threshold's).
        return boxes_ahead(ctx, route)


RUG = RugKind()
