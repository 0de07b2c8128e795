"""The brush-jam model: a cable run over at speed is drawn into the brush roll and holds the robot.

The sensor-only `brush` geom under the front of the belly detects real contacts with a cable
(margin == gap, meant to make no force; a flex contact does not get the gap, so it presses on
the cable lightly, docs/simulation.md). Such a contact while the robot drives forward at least
the simulator's `jam_min_speed` means the cable was run over and drawn under the belly, so the
brush jams: the pre-allocated `connect` equality pins the brush point to the world and the robot
cannot make progress. Pushing a cable slowly with the front bevel does not jam (the cable stays
ahead of the brush, and below that speed a real brush roll clears it). A release (a recovery
has handled the cable, a person lifted the robot, or that cable was removed) frees it; the
brush re-arms once it has been clear of every cable for `JAM_REARM_S`.

`BrushJam` is the model's state; the `Simulator` owns one and decides when it checks.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Protocol

import mujoco
import numpy as np

from app.sim.builders import AnomalyRecord

BRUSH_CHECK_STEPS = 5
"""While a cable is present the brush is checked every 10 ms (3 mm of travel at cruise)."""

NEAR_M = 0.5
"""Further than this from the robot's centre, no cable vertex can touch the brush within one
control tick (the brush lies within 0.16 m of the centre, a cable's surface within 6 cm of a
vertex, and neither moves half a metre in 50 ms): the brush goes unchecked, which leaves the
trajectory as it was (checks only read the state)."""

FAR_CHECK_STEPS = 25
"""With no cable within `NEAR_M`, the brush is looked at again after this many steps (50 ms)."""

JAM_REARM_S = 0.5
"""After a release the brush ignores cables until it has been clear of them this long."""


class BrushIds(Protocol):
    """The ids the jam model reads (the simulator's, resolved after every compile)."""

    brush_geom: int
    brush_site: int
    jam_eq: int
    flexes: dict[str, int]


class BrushJam:
    """Whether the brush is jammed, on which cable and where, and the re-arm wait after a
    release. `timestep` is the physics step the re-arm wait is counted in."""

    def __init__(self, timestep: float) -> None:
        self.timestep = timestep
        self.jammed = False
        self.anchor: np.ndarray | None = None
        """Where the brush point was pinned to the world."""
        self.cable: int | None = None
        """The id of the cable anomaly in the brush."""
        self.rearm_clear_steps: int | None = None
        """Steps the brush has been clear of every cable since a release; None when armed."""

    def watching(self, records: Mapping[int, AnomalyRecord]) -> bool:
        """Whether the brush needs checking: not jammed, and a cable is present."""
        return not self.jammed and any(r.flex_name is not None for r in records.values())

    @staticmethod
    def cable_near(
        model: mujoco.MjModel,
        data: mujoco.MjData,
        flex_ids: list[int],
        centre: np.ndarray,
        radius: float = NEAR_M,
    ) -> bool:
        """Whether any cable vertex lies within `radius` of `centre` (x, y)."""
        for flex in flex_ids:
            adr, num = int(model.flex_vertadr[flex]), int(model.flex_vertnum[flex])
            xy = data.flexvert_xpos[adr : adr + num, :2] - centre[:2]
            if float(np.min(np.einsum("ij,ij->i", xy, xy))) <= radius * radius:
                return True
        return False

    def clear_for(self, steps: int) -> None:
        """`steps` passed with no cable anywhere near the brush (the re-arm wait counts on)."""
        if self.rearm_clear_steps is not None:
            self._count_rearm(touching=False, steps=steps)

    def _count_rearm(self, *, touching: bool, steps: int) -> None:
        """Released: wait until the brush has been clear of every cable for a while."""
        assert self.rearm_clear_steps is not None
        self.rearm_clear_steps = 0 if touching else self.rearm_clear_steps + steps
        if self.rearm_clear_steps * self.timestep >= JAM_REARM_S:
            self.rearm_clear_steps = None

    def cable_under_brush(
        self, data: mujoco.MjData, ids: BrushIds, records: Mapping[int, AnomalyRecord]
    ) -> int | None:
        """The id of a cable anomaly the brush touches, or None."""
        ncon = data.ncon
        if ncon == 0:
            return None
        contact = data.contact
        geoms = contact.geom[:ncon]
        flexes = contact.flex[:ncon]
        brush = (geoms == ids.brush_geom).any(axis=1)
        if not brush.any():
            return None
        touched = set(flexes[brush].ravel().tolist())
        for anomaly_id, record in records.items():
            if record.flex_name is not None and ids.flexes[record.flex_name] in touched:
                return anomaly_id
        return None

    def check(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        ids: BrushIds,
        records: Mapping[int, AnomalyRecord],
        chunk: int,
        *,
        min_speed: float,
        forward_speed: Callable[[], float],
    ) -> None:
        """After `chunk` steps: count the re-arm wait, or jam on a cable the brush touches
        while the robot drives forward at `min_speed` or more."""
        cable = self.cable_under_brush(data, ids, records)
        touching = cable is not None
        if self.rearm_clear_steps is not None:
            self._count_rearm(touching=touching, steps=chunk)
            return
        if not touching:
            return
        if forward_speed() < min_speed:
            return
        anchor = data.site_xpos[ids.brush_site].copy()
        model.eq_data[ids.jam_eq, 3:6] = anchor
        data.eq_active[ids.jam_eq] = 1
        self.anchor = anchor
        self.jammed = True
        self.cable = cable

    def release(self, data: mujoco.MjData, ids: BrushIds) -> bool:
        """Free a jammed brush and start the re-arm wait; returns whether it was jammed."""
        was = self.jammed
        if was:
            self.jammed = False
            self.anchor = None
            self.cable = None
            data.eq_active[ids.jam_eq] = 0
            self.rearm_clear_steps = 0
        return was

    def restore(self, model: mujoco.MjModel, data: mujoco.MjData, ids: BrushIds) -> None:
        """Put the tether back into a freshly recompiled model (it lives outside the spec)."""
        if self.jammed and self.anchor is not None:
            model.eq_data[ids.jam_eq, 3:6] = self.anchor
            data.eq_active[ids.jam_eq] = 1
        else:
            data.eq_active[ids.jam_eq] = 0
