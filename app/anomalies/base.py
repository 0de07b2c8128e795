"""What every anomaly kind knows about itself, under one name.

An anomaly kind (a door threshold, a cable, a flip, ...) is one `AnomalyKind` object in
`app.anomalies.ANOMALY_KINDS`. It knows its scenario and API spec and their validation, the
simulator spec that realises it (built by app/sim, the only importer of mujoco), the FMEA cause
it raises, the failure label the referee gives a run stranded on it, where it may be placed (by
hand and ahead on the route), the cells it covers, and how the views draw it. Everything here is
pure: a map, cells and numbers in, cells and numbers out.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np

from app.maps import Cell, Doorway, GridMap

PlacementMode = Literal["cell", "straight_run", "none"]
"""How a person places the kind: click one cell, click both ends of a straight run, or nothing."""
CellsFrom = Literal["doorway_cells", "reachable"]
"""Which cells the dashboard offers while placing: the map's doorway cells, or any floor cell."""


class PlacementError(ValueError):
    """A placement that cannot be made; `field` names the request field at fault."""

    def __init__(self, message: str, field: str) -> None:
        super().__init__(message)
        self.field = field

    def __reduce__(self) -> tuple[Any, ...]:
        # Raised in a run's own process and answered in the server's: rebuilt from its fields.
        return (type(self), (self.args[0], self.field))


@dataclass(frozen=True)
class AnomalyEntry:
    """One anomaly of a scenario: its kind's name, its cells, when it appears, and the kind's
    own fields (`params`, e.g. a threshold's height), kept as sorted pairs so entries compare
    and hash."""

    type: str
    cells: tuple[Cell, ...] = ()
    at_s: float | None = None
    params: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def make(
        cls,
        kind: str,
        cells: Sequence[Sequence[int]] = (),
        *,
        at_s: float | None = None,
        **params: Any,
    ) -> AnomalyEntry:
        """An entry from plain values; params whose value is None are left out."""
        return cls(
            type=kind,
            cells=tuple((int(r), int(c)) for r, c in cells),
            at_s=at_s,
            params=tuple(sorted((k, v) for k, v in params.items() if v is not None)),
        )

    def param(self, key: str, default: Any = None) -> Any:
        return dict(self.params).get(key, default)


@dataclass(frozen=True)
class Placement:
    """Cells chosen for an anomaly, the entry to add, and a sentence saying why there."""

    entry: AnomalyEntry
    cells: tuple[Cell, ...]
    """The cells the anomaly covers as placed (a threshold: its whole doorway)."""
    reason: str


@dataclass(frozen=True)
class Drawing:
    """How the views draw an anomaly now, in world metres: straight segments (a threshold's
    line) and polylines (a cable's live shape)."""

    segments: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = ()
    polylines: tuple[tuple[tuple[float, float, float], ...], ...] = ()


@dataclass(frozen=True)
class PlacementRequest:
    """What a person gave to place an anomaly (any of it may be missing)."""

    cell: Cell | None = None
    start: Cell | None = None
    end: Cell | None = None

    def given(self) -> list[str]:
        return [name for name in ("cell", "start", "end") if getattr(self, name) is not None]


@dataclass(frozen=True)
class KindContext:
    """The map facts placement and labelling need, computed once per map."""

    grid: GridMap
    doorways: tuple[Doorway, ...] = field(default=())


class AnomalyKind:
    """One kind of anomaly. Subclasses set the class attributes and override what applies.

    The base class implements what is common: parsing the common scenario fields, checking the
    request fields against `placement`, and the API description.
    """

    name: ClassVar[str]
    """The one name of the kind: scenario `type`, API `type`, event `anomaly`, view key."""
    label: ClassVar[str]
    """What the dashboard's tool is called."""
    description: ClassVar[str]
    placement: ClassVar[PlacementMode]
    cells_from: ClassVar[CellsFrom | None] = None
    max_cells: ClassVar[int] = 0
    auto_place: ClassVar[bool] = False
    """Whether the server can choose where, ahead on the robot's route."""
    cause: ClassVar[str]
    """The FMEA cause its detection raises."""
    failure_label: ClassVar[str] = "stuck"
    """The referee's failure reason for a run stranded within a cell of it."""
    colour: ClassVar[str] = "#6b7280"
    params: ClassVar[Mapping[str, str]] = {}
    """Scenario fields of the kind's own (name -> what it is), beyond type and at_s."""
    cells_key: ClassVar[str | None] = None
    """The scenario field that holds its cells: "cell" (one), "cells" (a list) or None."""
    removed_by_person: ClassVar[bool] = False
    """A person who answers this anomaly's intervention takes it away."""
    ends_when_righted: ClassVar[bool] = False
    """Setting the robot upright ends it."""

    # -- scenario ----------------------------------------------------------------------------
    def parse_params(self, value: Mapping[str, Any], where: str) -> dict[str, Any]:
        """The kind's own fields from a scenario object; raises ValueError naming the field."""
        return {}

    def to_dict(self, entry: AnomalyEntry) -> dict[str, Any]:
        out: dict[str, Any] = {"type": self.name}
        if self.cells_key == "cell":
            out["cell"] = list(entry.cells[0])
        elif self.cells_key == "cells":
            out["cells"] = [list(c) for c in entry.cells]
        out.update(self.params_to_dict(entry))
        if entry.at_s is not None:
            out["at_s"] = entry.at_s
        return out

    def params_to_dict(self, entry: AnomalyEntry) -> dict[str, Any]:
        return dict(entry.params)

    def validate(self, grid: GridMap, entry: AnomalyEntry) -> None:
        """Check the entry against the map with the simulator's own rules (ValueError)."""
        self.sim_spec(entry, validate_on=grid)

    # -- simulator ---------------------------------------------------------------------------
    def sim_spec(self, entry: AnomalyEntry, *, validate_on: GridMap | None = None) -> Any:
        """The spec `Simulator.add_anomaly` builds; validated against `validate_on` if given."""
        raise NotImplementedError(f"anomaly kind {self.name!r} has no simulator spec")

    # -- cells -------------------------------------------------------------------------------
    def covered_cells(self, ctx: KindContext, entry: AnomalyEntry) -> tuple[Cell, ...]:
        """The cells the anomaly covers as placed (what the API reports and the referee and the
        oracle start from)."""
        return entry.cells

    def current_cells(
        self, ctx: KindContext, entry: AnomalyEntry, vertices: Any | None
    ) -> tuple[Cell, ...]:
        """Where the anomaly is now in the world (ground truth: for the referee's label and an
        oracle at the moment it fires). `vertices` is a deformable anomaly's live shape."""
        return self.covered_cells(ctx, entry)

    def oracle_cells(
        self, ctx: KindContext, entry: AnomalyEntry, vertices: Any | None
    ) -> tuple[Cell, ...] | None:
        """What an oracle detector is told, or None when the kind has no oracle."""
        return None

    # -- placement ---------------------------------------------------------------------------
    def place(self, ctx: KindContext, request: PlacementRequest) -> Placement:
        """A placement from what a person gave; raises PlacementError naming the field."""
        raise PlacementError(f"type: {self.name} cannot be placed by hand", field="type")

    def place_on_route(
        self, ctx: KindContext, route: Sequence[Cell], *, at_s: float | None = None
    ) -> Placement:
        """A placement where the robot will meet it soon; `route` is the remaining route,
        the robot's cell first. Raises PlacementError (field "type") when there is none."""
        raise PlacementError(
            f"type: the server cannot place a {self.name} by itself; give its position",
            field="type",
        )

    def route_candidates(
        self, ctx: KindContext, route: Sequence[Cell], *, at_s: float | None = None
    ) -> Iterator[Placement]:
        """Every placement ahead on `route`, the best first: the run takes the first whose
        covered cells no other anomaly holds, so automatic placement never stacks. A kind
        that knows only one place offers `place_on_route`'s (the default); either raises
        PlacementError (field "type") when there is none at all."""
        yield self.place_on_route(ctx, route, at_s=at_s)

    def request_field_of(self, request: PlacementRequest, cell: Cell) -> str:
        """The request field to name for `cell`, one of the cells a placement covers: the
        field that gave that cell, else the first field given, else "type"."""
        given = request.given()
        for name in given:
            if getattr(request, name) == tuple(cell):
                return name
        return given[0] if given else "type"

    def check_request(self, request: PlacementRequest) -> None:
        """Refuse request fields that do not fit the kind's placement mode."""
        allowed = {"cell": {"cell"}, "straight_run": {"start", "end"}, "none": set()}
        extra = [f for f in request.given() if f not in allowed[self.placement]]
        if extra:
            takes = {
                "cell": "one 'cell'",
                "straight_run": "'start' and 'end'",
                "none": "no position",
            }[self.placement]
            raise PlacementError(f"{extra[0]}: a {self.name} takes {takes}", field=extra[0])
        if self.placement == "straight_run" and (request.start is None) != (request.end is None):
            missing = "end" if request.end is None else "start"
            raise PlacementError(
                f"{missing}: a {self.name} needs both 'start' and 'end'", field=missing
            )

    # -- drawing -----------------------------------------------------------------------------
    def drawing(self, active: Any) -> Drawing:
        """How the views draw it now, from the simulator's `ActiveAnomaly`."""
        return Drawing()

    # -- description -------------------------------------------------------------------------
    def describe(self) -> dict[str, Any]:
        """What `GET /api/anomaly-kinds` lists for the kind."""
        return {
            "name": self.name,
            "label": self.label,
            "placement": self.placement,
            "cells_from": self.cells_from,
            "max_cells": self.max_cells,
            "auto_place": self.auto_place,
            "cause": self.cause,
            "colour": self.colour,
            "description": self.description,
        }


class FloorCellKind(AnomalyKind):
    """A kind that lies on one floor cell (a box, a hole, a slippery patch): placed by clicking
    the cell, or by the server on a cell ahead on the route that `cells_ahead` offers, drawn as
    the outline of its live vertices. Subclasses give the sentences a placement reports."""

    placement: ClassVar[PlacementMode] = "cell"
    cells_from: ClassVar[CellsFrom | None] = "reachable"
    max_cells: ClassVar[int] = 1
    auto_place: ClassVar[bool] = True
    cells_key: ClassVar[str | None] = "cell"
    placed_on: ClassVar[str]
    """Why a cell a person chose, with {cell}: "box on {cell}"."""
    placed_ahead: ClassVar[str]
    """Why a cell ahead on the route, with {index} and {cell}."""
    none_ahead: ClassVar[str]
    """The refusal when the route offers no cell."""

    def cells_ahead(self, ctx: KindContext, route: Sequence[Cell]) -> Iterator[tuple[Cell, int]]:
        """(cell, index along `route`) where the kind may go, the best first."""
        raise NotImplementedError

    def one_cell(self, entry: AnomalyEntry) -> Cell:
        """The entry's one cell; ValueError when it has another number of cells."""
        if len(entry.cells) != 1:
            raise ValueError(
                f"{self.label.lower()}: needs exactly one cell, got {len(entry.cells)}"
            )
        return entry.cells[0]

    def oracle_cells(
        self, ctx: KindContext, entry: AnomalyEntry, vertices: Any | None
    ) -> tuple[Cell, ...] | None:
        # Its oracle (the kind's cause's) is told the cell it lies on.
        return entry.cells

    def place(self, ctx: KindContext, request: PlacementRequest) -> Placement:
        assert request.cell is not None
        cell = check_request_cell(ctx.grid, request.cell, "cell")
        why = self.placed_on.format(cell=list(cell))
        return Placement(AnomalyEntry.make(self.name, [cell]), (cell,), why)

    def place_on_route(
        self, ctx: KindContext, route: Sequence[Cell], *, at_s: float | None = None
    ) -> Placement:
        return next(iter(self.route_candidates(ctx, route, at_s=at_s)))

    def route_candidates(
        self, ctx: KindContext, route: Sequence[Cell], *, at_s: float | None = None
    ) -> Iterator[Placement]:
        found = False
        for cell, index in self.cells_ahead(ctx, route):
            found = True
            yield Placement(
                AnomalyEntry.make(self.name, [cell], at_s=at_s),
                (cell,),
                self.placed_ahead.format(index=index, cell=list(cell)),
            )
        if not found:
            raise PlacementError(self.none_ahead, field="type")

    def drawing(self, active: Any) -> Drawing:
        return outline_drawing(active)


def cell_corners(grid: GridMap, cell: Cell) -> np.ndarray:
    """(4, 2) world corners of a cell's square, counter-clockwise from (+x, +y)."""
    x, y = grid.cell_to_world(cell)
    h = grid.cell_size / 2
    return np.array([[x + h, y + h], [x - h, y + h], [x - h, y - h], [x + h, y - h]])


def outline_drawing(active: Any) -> Drawing:
    """An anomaly drawn as the closed outline through its live `vertices` (a box's top, a
    hole's rim); nothing while it has none."""
    vertices = getattr(active, "vertices", None)
    if vertices is None or len(vertices) < 2:
        return Drawing()
    points = [(float(x), float(y)) for x, y, *_ in vertices]
    return Drawing(segments=tuple(zip(points, points[1:] + points[:1], strict=True)))


def check_floor_cell(grid: GridMap, cell: Cell, what: str) -> None:
    """Raise ValueError unless `cell` is a free, non-dock cell of the map."""
    if not grid.in_bounds(cell):
        raise ValueError(f"{what}: cell {cell} is outside the map ({grid.rows}x{grid.cols} cells)")
    if not grid.free[cell]:
        raise ValueError(f"{what}: cell {cell} is inside a wall")
    if tuple(cell) == tuple(grid.dock):
        raise ValueError(f"{what}: cell {cell} is the dock")


def check_request_cell(grid: GridMap, cell: Sequence[int], field: str) -> Cell:
    """A floor cell a person may put something on: inside the map, not a wall, reachable, not
    the dock. Raises PlacementError naming `field`."""
    r, c = int(cell[0]), int(cell[1])
    if not grid.in_bounds((r, c)):
        raise PlacementError(
            f"{field}: cell [{r}, {c}] is outside the map ({grid.rows} rows x {grid.cols} cols)",
            field=field,
        )
    if not grid.free[r, c]:
        raise PlacementError(f"{field}: cell [{r}, {c}] is inside a wall", field=field)
    if not grid.reachable[r, c]:
        raise PlacementError(
            f"{field}: cell [{r}, {c}] cannot be reached from the dock", field=field
        )
    if (r, c) == tuple(grid.dock):
        raise PlacementError(f"{field}: cell [{r}, {c}] is the dock", field=field)
    return (r, c)


def optional_number(value: Any, where: str, *, positive: bool = False) -> float | None:
    """A scenario number or null; raises ValueError naming `where`."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"field '{where}' must be a number or null, got {value!r}")
    if value < 0 or (positive and value == 0):
        bound = "> 0" if positive else ">= 0"
        raise ValueError(f"field '{where}' must be {bound}, got {value}")
    return float(value)


def parse_cell(value: Any, where: str) -> Cell:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    ):
        raise ValueError(f"field '{where}' must be a [row, col] pair of integers")
    return int(value[0]), int(value[1])
