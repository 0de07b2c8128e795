"""The MuJoCo side of the anomalies: what the simulator lists, and the meshes and MJCF it builds.

The specs, their validation and their pure geometry live with their kinds in app/anomalies/;
this module holds what only the simulator needs: `ActiveAnomaly` (an anomaly present in the
world, with a cable's live vertices), the threshold ridge's mesh and the cable's MJCF.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.anomalies.box import Box
from app.anomalies.cable import Cable
from app.anomalies.cliff import Cliff
from app.anomalies.doorway import DoorThreshold, StripPlacement
from app.anomalies.flip import Flip
from app.anomalies.rug import Rug
from app.anomalies.slippery_patch import SlipperyPatch

AnomalySpec = DoorThreshold | Cable | Flip | Box | Cliff | SlipperyPatch | Rug


@dataclass(frozen=True)
class ActiveAnomaly:
    """An anomaly present in the simulation, as listed by `Simulator.anomalies()`.

    `vertices` is the shape of an anomaly now, (N, 3) world points: a cable's vertices and a
    box's four top corners as the physics moved them, a hole's rim (a viewer draws them, the
    referee labels from them); `strip` is a threshold's placement; both are None for the other
    kinds.
    """

    id: int
    spec: AnomalySpec
    added_at: float
    strip: StripPlacement | None = None
    vertices: np.ndarray | None = field(default=None, compare=False)

    @property
    def kind(self) -> str:
        return self.spec.kind


def ridge_vertices(length: float, base: float, height: float) -> np.ndarray:
    """Triangular prism along local x: base on the floor (z = 0), apex line at `height`."""
    half_l, half_b = length / 2, base / 2
    verts = []
    for x in (-half_l, half_l):
        verts += [[x, -half_b, 0.0], [x, half_b, 0.0], [x, 0.0, height]]
    return np.asarray(verts)


def resample_polyline(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points along a polyline at about `spacing`, keeping every corner."""
    out = [points[0]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        seg = float(np.linalg.norm(b - a))
        count = max(1, math.ceil(seg / spacing - 1e-9))
        for k in range(1, count + 1):
            out.append(a + (b - a) * k / count)
    return np.asarray(out)


def distance_to_polyline(point: tuple[float, float], points: np.ndarray) -> float:
    """Shortest distance from a 2-D point to a polyline."""
    p = np.asarray(point, dtype=float)
    best = math.inf
    for a, b in zip(points[:-1], points[1:], strict=True):
        ab = b - a
        t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(p - (a + t * ab))))
    return best


def cable_xml(vertices: np.ndarray, spec: Cable, *, name: str = "cable") -> str:
    """MJCF of a cable (`flexcomp type="direct" dim="1"`) through world vertices (N, 3).

    young = 0 (no bending stiffness) keeps implicitfast usable; edge equality constraints keep
    the stretch to a few percent. contype 5 = solid bit 1 + the cable bit the brush senses.
    """
    point = " ".join(f"{v:.5f}" for v in vertices.ravel())
    element = " ".join(f"{i} {i + 1}" for i in range(len(vertices) - 1))
    return f"""<mujoco>
  <worldbody>
    <flexcomp name="{name}" type="direct" dim="1" radius="{spec.diameter_m / 2:.5f}"
              mass="{spec.mass_kg}" point="{point}" element="{element}" rgba="0.15 0.2 0.75 1">
      <contact condim="3" friction="{spec.friction} 0.005 0.0001" contype="5" conaffinity="1"
               selfcollide="none"/>
      <edge equality="true" solref="0.004 1"/>
    </flexcomp>
  </worldbody>
</mujoco>"""
