"""Object: something low on the floor the robot cannot push or see over (a bag, a shoe rack).

It stands below the lidar's plane, so the lidar does not see it; it is too tall to climb and
too heavy to push, so the robot drives into it, its bumper presses and its pose stops
advancing. The pipeline's progress checker names such a stall a `semi_static_object` when the
lidar sees nothing there and the floor array sees something tall just ahead: only a person can
move it, and the FMEA row asks one to ("Remove object at <cell>"); acknowledging takes it away.
app/sim builds it as a low `Box` (the box's builder: a heavy free body), so it stays put
because of the physics, not because of a flag.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from app.anomalies.base import AnomalyEntry, KindContext, optional_number
from app.anomalies.box import Box, BoxKind, validate_box
from app.maps import Cell, GridMap

OBJECT_HEIGHT_M = 0.06
"""Below the lidar, above what the front bevel rides up (a 2 cm ridge)."""
MIN_OBJECT_HEIGHT_M = 0.05
MAX_OBJECT_HEIGHT_M = 0.08
"""The lidar's beam is 0.1 m above the floor (docs/simulation.md): an object up to this is
below it with margin for the body's pitch."""


class ObjectKind(BoxKind):
    """A heavy low object on one floor cell (a low box); a person must take it away."""

    name: ClassVar[str] = "object"
    label: ClassVar[str] = "Object"
    description: ClassVar[str] = "A heavy object too low for the lidar to see; a person removes it"
    cause: ClassVar[str] = "semi_static_object"
    failure_label: ClassVar[str] = "stuck_on_object"
    colour: ClassVar[str] = "#7c3aed"
    params: ClassVar[Mapping[str, str]] = {"height_m": "how tall it stands, metres"}
    removed_by_person: ClassVar[bool] = True
    placed_on: ClassVar[str] = "object on {cell}"
    placed_ahead: ClassVar[str] = "object on the route {index} cells ahead, on {cell}"
    none_ahead: ClassVar[str] = (
        "type: no cell a few cells ahead on the route to put an object on; give 'cell'"
    )

    def parse_params(self, value: Mapping[str, Any], where: str) -> dict[str, Any]:
        height = optional_number(value.get("height_m"), f"{where}.height_m", positive=True)
        if height is None:
            return {}
        if not MIN_OBJECT_HEIGHT_M <= height <= MAX_OBJECT_HEIGHT_M:
            raise ValueError(
                f"{where}.height_m: must be in [{MIN_OBJECT_HEIGHT_M}, {MAX_OBJECT_HEIGHT_M}] m "
                f"(too tall to climb, under the lidar), got {height}"
            )
        return {"height_m": height}

    def sim_spec(self, entry: AnomalyEntry, *, validate_on: GridMap | None = None) -> Box:
        spec = Box(self.one_cell(entry), height_m=entry.param("height_m", OBJECT_HEIGHT_M))
        if validate_on is not None:
            validate_box(validate_on, spec)
        return spec

    def oracle_cells(
        self, ctx: KindContext, entry: AnomalyEntry, vertices: Any | None
    ) -> tuple[Cell, ...] | None:
        return self.current_cells(ctx, entry, vertices)


OBJECT = ObjectKind()
