"""Flip: a knock that tips the robot over, through a roll torque about its heading."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from app.anomalies.base import AnomalyEntry, AnomalyKind, KindContext, Placement, PlacementRequest
from app.maps import GridMap


@dataclass(frozen=True)
class Flip:
    """A roll torque about the robot's heading, applied for `duration_s` from the moment it is
    added; `direction` +1 rolls to the right (clockwise seen from behind), -1 to the left.

    12 N m for 0.1 s lands the calibrated robot on its back (tilt pi) from rest; 0.25 s (the
    figure in the first design notes) spins it a full turn and back onto its wheels.
    """

    kind: ClassVar[str] = "flip"

    torque_nm: float = 12.0
    duration_s: float = 0.1
    direction: int = 1


def validate_flip(spec: Flip) -> None:
    if not spec.torque_nm > 0:
        raise ValueError(f"flip: torque_nm must be > 0, got {spec.torque_nm}")
    if not spec.duration_s > 0:
        raise ValueError(f"flip: duration_s must be > 0, got {spec.duration_s}")
    if spec.direction not in (1, -1):
        raise ValueError(f"flip: direction must be +1 or -1, got {spec.direction}")


class FlipKind(AnomalyKind):
    """A knock where the robot stands; no position."""

    name: ClassVar[str] = "flip"
    label: ClassVar[str] = "Flip robot"
    description: ClassVar[str] = "A knock that tips the robot over"
    placement: ClassVar = "none"
    cause: ClassVar[str] = "wheels_off_ground"
    failure_label: ClassVar[str] = "wheels_off_ground"
    colour: ClassVar[str] = "#dc2626"
    params: ClassVar[Mapping[str, str]] = {"direction": "+1 rolls to the right, -1 to the left"}
    ends_when_righted: ClassVar[bool] = True

    def parse_params(self, value: Mapping[str, Any], where: str) -> dict[str, Any]:
        direction = value.get("direction", 1)
        if direction not in (1, -1) or isinstance(direction, bool):
            raise ValueError(f"field '{where}.direction' must be 1 or -1")
        return {"direction": int(direction)}

    def params_to_dict(self, entry: AnomalyEntry) -> dict[str, Any]:
        direction = entry.param("direction", 1)
        return {} if direction == 1 else {"direction": direction}

    def sim_spec(self, entry: AnomalyEntry, *, validate_on: GridMap | None = None) -> Flip:
        spec = Flip(direction=int(entry.param("direction", 1)))
        validate_flip(spec)
        return spec

    def place(self, ctx: KindContext, request: PlacementRequest) -> Placement:
        return Placement(
            AnomalyEntry.make(self.name), (), "the robot is knocked over where it stands"
        )


FLIP = FlipKind()
