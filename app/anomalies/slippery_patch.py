"""Slippery patch: a floor cell the wheels cannot grip (spilt oil, a wet polished tile).

The wheel encoders say the wheels turn while the pose estimate says the robot does not follow:
the wheel-slippage detector compares the two (app/pipeline/detection/slippage.py). app/sim
builds the patch as a 1 mm static slab over the cell whose contacts take precedence over the
wheels' and caster's (MuJoCo `priority`) and carry no friction at all: on it the robot keeps
whatever motion it had, cannot speed up, brake or turn, and where it stops (against a wall)
it stays, wheels spinning. Why frictionless rather than merely low friction is measured in
docs/simulation.md: with the simulator's pyramidal friction cones a friction coefficient as
low as 0.001 still gives the robot nearly all of its normal traction.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import ClassVar

from app.anomalies.base import (
    AnomalyEntry,
    FloorCellKind,
    KindContext,
    check_floor_cell,
)
from app.maps import Cell, GridMap, find_doorways

PATCH_THICKNESS_M = 0.001
"""Thinner films (0.3 and 0.5 mm measured) leave the wheels touching the floor beneath through
MuJoCo's soft contacts (they keep their grip); 1 mm is the thinnest that isolates them. Its edge
is a frictionless 1 mm step, which the robot mounts on momentum only (at 0.2 m/s and faster;
not at 0.1 m/s). Far below the 8 mm where the floor array's ridge rule starts."""


@dataclass(frozen=True)
class SlipperyPatch:
    """A frictionless film 1 mm thick covering the whole of `cell`."""

    kind: ClassVar[str] = "slippery_patch"

    cell: Cell
    thickness_m: float = PATCH_THICKNESS_M

    def __post_init__(self) -> None:
        object.__setattr__(self, "cell", (int(self.cell[0]), int(self.cell[1])))


def validate_patch(grid: GridMap, spec: SlipperyPatch) -> None:
    check_floor_cell(grid, spec.cell, "slippery patch")
    if not 0.001 <= spec.thickness_m <= 0.003:
        raise ValueError(
            f"slippery patch: thickness_m must be in [0.001, 0.003] m, got {spec.thickness_m}"
        )


class SlipperyPatchKind(FloorCellKind):
    """A frictionless film over one floor cell."""

    name: ClassVar[str] = "slippery_patch"
    label: ClassVar[str] = "Slippery patch"
    description: ClassVar[str] = "A floor cell the wheels cannot grip (oil, a wet tile)"
    cause: ClassVar[str] = "wheel_slippage"
    failure_label: ClassVar[str] = "stuck_slipping"
    colour: ClassVar[str] = "#0891b2"
    placed_on: ClassVar[str] = "slippery patch on {cell}"
    placed_ahead: ClassVar[str] = (
        "slippery patch {index} cells ahead on {cell}, where the route turns at a wall"
    )
    none_ahead: ClassVar[str] = "type: no cell ahead where the route turns at a wall; give 'cell'"

    def sim_spec(self, entry: AnomalyEntry, *, validate_on: GridMap | None = None) -> SlipperyPatch:
        spec = SlipperyPatch(self.one_cell(entry))
        if validate_on is not None:
            validate_patch(validate_on, spec)
        return spec

    def cells_ahead(self, ctx: KindContext, route: Sequence[Cell]) -> Iterator[tuple[Cell, int]]:
        return patches_ahead(ctx, route)


def patches_ahead(
    ctx: KindContext, route: Sequence[Cell], *, first: int = 3, last: int = 30
) -> Iterator[tuple[Cell, int]]:
    """Route cells between `first` and `last` ahead where the route turns and the cell beyond,
    straight on, is a wall, with floor on both sides, nearest first: where the robot meets a
    wall square on and turns, so a floor it cannot grip lets it slide on into the wall with
    both wheels on the patch (on a straight run it only glides across; in a corner it comes
    along a wall with one wheel off the patch). Never the dock, the robot's cell or a
    doorway."""
    grid = ctx.grid
    doors = ctx.doorways or tuple(find_doorways(grid))
    door_cells = {cell for door in doors for cell in door.cells}
    excluded = {tuple(grid.dock), tuple(route[0])} if route else {tuple(grid.dock)}
    for i in range(max(first, 1), min(last, len(route) - 2) + 1):
        prev, cell, nxt = (tuple(route[k]) for k in (i - 1, i, i + 1))
        step = (cell[0] - prev[0], cell[1] - prev[1])
        if (nxt[0] - cell[0], nxt[1] - cell[1]) == step:
            continue  # straight on
        beyond = (cell[0] + step[0], cell[1] + step[1])
        if grid.in_bounds(beyond) and grid.free[beyond]:
            continue
        sides = [(cell[0] + step[1], cell[1] + step[0]), (cell[0] - step[1], cell[1] - step[0])]
        if not all(grid.in_bounds(s) and grid.free[s] for s in sides):
            continue  # a corner: the robot comes along a wall, one wheel off the patch
        if cell in excluded or cell in door_cells or not grid.is_reachable(cell):
            continue
        yield (int(cell[0]), int(cell[1])), i


SLIPPERY_PATCH = SlipperyPatchKind()
