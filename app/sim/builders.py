"""MuJoCo bodies of the anomalies: what each kind adds to the live spec, and its book-keeping.

One builder per anomaly kind (`BUILDERS`, keyed by spec type) edits the simulator's `MjSpec` (a
threshold's ridge or step, a cable's flexcomp, a box's free body, a cliff's hole in the floor;
a flip adds no body, only a torque) and returns the `AnomalyRecord` the simulator keeps of it.
Each builder validates before it edits, so a refused spec leaves the simulation unchanged. The
functions after the builders read an active anomaly back out of the live model (a cable's
vertices, a box's outline), sum the flips' torques, move a pose off the thresholds, and take an
anomaly out of the spec again.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np

from app.anomalies.base import cell_corners
from app.anomalies.box import Box, box_corners, validate_box
from app.anomalies.cable import Cable, cable_polyline, validate_cable
from app.anomalies.cliff import Cliff, validate_cliff
from app.anomalies.doorway import DoorThreshold, threshold_strip, validate_threshold
from app.anomalies.flip import Flip, validate_flip
from app.anomalies.rug import Rug, validate_rug
from app.anomalies.slippery_patch import SlipperyPatch, validate_patch
from app.maps import GridMap
from app.pipeline.robot_io import Pose2D
from app.sim import anomalies as anomaly_geometry
from app.sim import constants as names
from app.sim.anomalies import ActiveAnomaly
from app.sim.world import lay_floor


@dataclass
class AnomalyRecord:
    """Book-keeping for one active anomaly."""

    active: ActiveAnomaly
    body_names: tuple[str, ...] = ()
    mesh_names: tuple[str, ...] = ()
    flex_name: str | None = None
    frame_name: str | None = None
    flip_end_step: int | None = None
    flip_torque: np.ndarray | None = None
    box_body: str | None = None
    hole: tuple[tuple[int, int], float] | None = None
    """A cliff's (cell, depth): the floor is laid without that cell while the record lives."""


@dataclass(frozen=True)
class BuildSite:
    """What a builder works with: the live spec, the map, the robot and the clock now."""

    mjspec: mujoco.MjSpec
    grid: GridMap
    robot: Pose2D
    """The robot's true pose."""
    robot_radius: float
    robot_rotation: np.ndarray
    """The robot body's rotation matrix (3, 3)."""
    step: int
    timestep: float
    recompile: Callable[[], mujoco.MjModel]
    """Recompiles the edited spec into the live model, keeping the state; returns the model."""
    holes: Mapping[tuple[int, int], float] = field(default_factory=dict)
    """The holes already cut in the floor (cell -> depth), the other cliffs'."""

    @property
    def now(self) -> float:
        return self.step * self.timestep


def _check_clearance(site: BuildSite, points: np.ndarray, half_width: float, what: str) -> None:
    gap = anomaly_geometry.distance_to_polyline((site.robot.x, site.robot.y), points)
    if gap < site.robot_radius + half_width + 0.01:
        raise ValueError(f"{what}: the robot stands on it ({gap:.2f} m from the robot centre)")


def add_threshold(site: BuildSite, anomaly_id: int, spec: DoorThreshold) -> AnomalyRecord:
    door = validate_threshold(site.grid, spec)
    strip = threshold_strip(site.grid, door)
    _check_clearance(site, np.asarray(strip.endpoints()), spec.base_m / 2, "door threshold")
    body_name = names.THRESHOLD_BODY.format(id=anomaly_id)
    body = site.mjspec.worldbody.add_body(
        name=body_name,
        pos=[strip.x, strip.y, 0.0],
        quat=[math.cos(strip.yaw / 2), 0.0, 0.0, math.sin(strip.yaw / 2)],
    )
    common = {
        "contype": names.COLLIDE_SOLID,
        "conaffinity": names.COLLIDE_SOLID,
        "group": names.GROUP_ANOMALY,
        "rgba": [0.55, 0.35, 0.2, 1.0],
    }
    meshes: tuple[str, ...] = ()
    if spec.profile == "ridge":
        mesh_name = f"{body_name}_mesh"
        verts = anomaly_geometry.ridge_vertices(strip.length, spec.base_m, spec.height_m)
        site.mjspec.add_mesh(name=mesh_name, uservert=verts.ravel().tolist())
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_name, **common)
        meshes = (mesh_name,)
    else:
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[strip.length / 2, spec.base_m / 2, spec.height_m / 2],
            pos=[0.0, 0.0, spec.height_m / 2],
            **common,
        )
    site.recompile()
    active = ActiveAnomaly(id=anomaly_id, spec=spec, added_at=site.now, strip=strip)
    return AnomalyRecord(active=active, body_names=(body_name,), mesh_names=meshes)


def add_cable(site: BuildSite, anomaly_id: int, spec: Cable) -> AnomalyRecord:
    validate_cable(site.grid, spec)
    path = cable_polyline(site.grid, spec.cells)
    _check_clearance(site, path, spec.diameter_m / 2, "cable")
    points = anomaly_geometry.resample_polyline(path, 0.1)
    vertices = np.column_stack([points, np.full(len(points), spec.diameter_m / 2 + 0.0005)])
    prefix = names.ANOMALY_PREFIX.format(id=anomaly_id)
    child = mujoco.MjSpec.from_string(anomaly_geometry.cable_xml(vertices, spec))
    frame_name = f"{prefix}frame"
    frame = site.mjspec.worldbody.add_frame(name=frame_name)
    site.mjspec.attach(child, prefix=prefix, frame=frame)
    model = site.recompile()
    # The attached flexcomp's vertex bodies are named by the compiler: read them back.
    body_names = tuple(
        model.body(i).name for i in range(model.nbody) if model.body(i).name.startswith(prefix)
    )
    active = ActiveAnomaly(id=anomaly_id, spec=spec, added_at=site.now)
    return AnomalyRecord(
        active=active,
        body_names=body_names,
        flex_name=f"{prefix}cable",
        frame_name=frame_name,
    )


def add_box(site: BuildSite, anomaly_id: int, spec: Box) -> AnomalyRecord:
    validate_box(site.grid, spec)
    x, y = site.grid.cell_to_world(spec.cell)
    half = spec.size_m / 2
    _check_clearance(site, box_corners(x, y, 0.0, half)[[0, 1, 2, 3, 0]], 0.0, "box")
    body_name = names.BOX_BODY.format(id=anomaly_id)
    body = site.mjspec.worldbody.add_body(name=body_name, pos=[x, y, spec.height_m / 2])
    body.add_freejoint(name=f"{body_name}_free")
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half, half, spec.height_m / 2],
        mass=spec.mass_kg,
        friction=[spec.friction, 0.005, 0.0001],
        contype=names.COLLIDE_SOLID,
        conaffinity=names.COLLIDE_SOLID,
        group=names.GROUP_ANOMALY,
        rgba=[0.57, 0.25, 0.05, 1.0],
    )
    site.recompile()
    active = ActiveAnomaly(id=anomaly_id, spec=spec, added_at=site.now)
    return AnomalyRecord(active=active, body_names=(body_name,), box_body=body_name)


def add_cliff(site: BuildSite, anomaly_id: int, spec: Cliff) -> AnomalyRecord:
    """Cut the cell out of the floor (`lay_floor` with one more hole)."""
    validate_cliff(site.grid, spec)
    if spec.cell in site.holes:
        raise ValueError(f"cliff: cell {list(spec.cell)} already has a hole")
    corners = cell_corners(site.grid, spec.cell)
    if _near_square(corners, site.robot.x, site.robot.y, 0.0):
        raise ValueError("cliff: the robot stands on that cell")
    _check_clearance(site, corners[[0, 1, 2, 3, 0]], 0.0, "cliff")
    lay_floor(site.mjspec, site.grid, {**site.holes, spec.cell: spec.depth_m})
    site.recompile()
    rim = np.column_stack([corners, np.zeros(4)])
    active = ActiveAnomaly(id=anomaly_id, spec=spec, added_at=site.now, vertices=rim)
    return AnomalyRecord(active=active, hole=(spec.cell, spec.depth_m))


def add_flip(site: BuildSite, anomaly_id: int, spec: Flip) -> AnomalyRecord:
    """A flip edits no spec: its record carries a torque the simulator applies until its end
    step (see `total_flip_torque`)."""
    validate_flip(spec)
    heading = site.robot_rotation[:, 0].copy()
    heading[2] = 0.0
    heading /= max(float(np.linalg.norm(heading)), 1e-9)
    # A positive torque about the heading rolls the left side up, i.e. to the right.
    torque = heading * spec.torque_nm * spec.direction
    end_step = site.step + max(1, round(spec.duration_s / site.timestep))
    active = ActiveAnomaly(id=anomaly_id, spec=spec, added_at=site.now)
    return AnomalyRecord(active=active, flip_end_step=end_step, flip_torque=torque)


PATCH_PRIORITY = 3
"""Above the wheels' and caster's priority 2: MuJoCo takes the patch's contact parameters."""


def add_slippery_patch(site: BuildSite, anomaly_id: int, spec: SlipperyPatch) -> AnomalyRecord:
    validate_patch(site.grid, spec)
    # No friction at all (condim 1): see app/anomalies/slippery_patch.py.
    return _add_floor_slab(
        site,
        anomaly_id,
        spec,
        names.PATCH_BODY.format(id=anomaly_id),
        "slippery patch",
        spec.thickness_m,
        {"condim": 1, "rgba": [0.55, 0.8, 0.95, 0.6]},
    )


def add_rug(site: BuildSite, anomaly_id: int, spec: Rug) -> AnomalyRecord:
    validate_rug(site.grid, spec)
    return _add_floor_slab(
        site,
        anomaly_id,
        spec,
        names.RUG_BODY.format(id=anomaly_id),
        "rug",
        spec.height_m,
        {"friction": [spec.friction, 0.005, 0.0001], "rgba": [0.75, 0.55, 0.3, 0.8]},
    )


def _add_floor_slab(
    site: BuildSite,
    anomaly_id: int,
    spec: SlipperyPatch | Rug,
    body_name: str,
    what: str,
    thickness_m: float,
    geom: dict[str, Any],
) -> AnomalyRecord:
    """A static slab `thickness_m` thick over the whole of `spec.cell`, whose contact
    parameters (`geom`) take precedence over the wheels' and caster's."""
    corners = cell_corners(site.grid, spec.cell)
    _check_clearance(site, corners[[0, 1, 2, 3, 0]], 0.0, what)
    x, y = site.grid.cell_to_world(spec.cell)
    half = site.grid.cell_size / 2
    body = site.mjspec.worldbody.add_body(name=body_name, pos=[x, y, 0.0])
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half, half, thickness_m / 2],
        pos=[0.0, 0.0, thickness_m / 2],
        priority=PATCH_PRIORITY,
        contype=names.COLLIDE_SOLID,
        conaffinity=names.COLLIDE_SOLID,
        group=names.GROUP_ANOMALY,
        **geom,
    )
    site.recompile()
    vertices = np.column_stack([corners, np.full(4, thickness_m)])
    active = ActiveAnomaly(id=anomaly_id, spec=spec, added_at=site.now, vertices=vertices)
    return AnomalyRecord(active=active, body_names=(body_name,))


BUILDERS: dict[type, Callable[[BuildSite, int, Any], AnomalyRecord]] = {
    DoorThreshold: add_threshold,
    Cable: add_cable,
    Flip: add_flip,
    Box: add_box,
    Cliff: add_cliff,
    SlipperyPatch: add_slippery_patch,
    Rug: add_rug,
}
"""The builder of each simulator spec type."""


def remove_from_spec(mjspec: mujoco.MjSpec, record: AnomalyRecord) -> bool:
    """Delete an anomaly's flex, bodies, frame and meshes from the spec. Returns whether there
    was any (a flip has none), i.e. whether the spec needs recompiling."""
    if not (record.body_names or record.mesh_names or record.flex_name):
        return False
    # The flex goes first: deleting its vertex bodies would take it along silently.
    if record.flex_name is not None:
        for equality in list(mjspec.equalities):
            # The cable's edge-length constraints name the flex.
            if equality.name1 == record.flex_name:
                mjspec.delete(equality)
        mjspec.delete(mjspec.flex(record.flex_name))
    for body_name in record.body_names:
        mjspec.delete(mjspec.body(body_name))
    if record.frame_name is not None:
        mjspec.delete(mjspec.frame(record.frame_name))
    for mesh_name in record.mesh_names:
        mjspec.delete(mjspec.mesh(mesh_name))
    return True


def live_anomaly(
    model: mujoco.MjModel, data: mujoco.MjData, flexes: Mapping[str, int], record: AnomalyRecord
) -> ActiveAnomaly:
    """The record's anomaly with its live shape: a cable's vertices, a box's outline."""
    active = record.active
    if record.flex_name is not None:
        flex = flexes[record.flex_name]
        adr, num = int(model.flex_vertadr[flex]), int(model.flex_vertnum[flex])
        vertices = data.flexvert_xpos[adr : adr + num].copy()
        return replace(active, vertices=vertices)
    if record.box_body is not None:
        return replace(active, vertices=box_outline(data, record))
    return active


def robot_geoms_touching(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    record: AnomalyRecord,
    flexes: Mapping[str, int],
    robot_body: int,
) -> set[str]:
    """Names of the robot geoms (those under `robot_body`) in an active contact with the
    record's bodies or flex."""
    m, d = model, data
    ncon = d.ncon
    if ncon == 0:
        return set()
    geoms = d.contact.geom[:ncon]
    flex_pairs = d.contact.flex[:ncon]
    active = d.contact.exclude[:ncon] == 0
    anomaly_bodies = {m.body(name).id for name in record.body_names}
    flex_id = flexes.get(record.flex_name or "")
    out: set[str] = set()
    for k in np.flatnonzero(active):
        for side in (0, 1):
            g, other_g, other_f = geoms[k, side], geoms[k, 1 - side], flex_pairs[k, 1 - side]
            if g < 0 or m.body_rootid[m.geom_bodyid[g]] != robot_body:
                continue
            hits_flex = flex_id is not None and other_f == flex_id
            hits_body = other_g >= 0 and int(m.geom_bodyid[other_g]) in anomaly_bodies
            if hits_flex or hits_body:
                out.add(m.geom(g).name)
    return out


def box_outline(data: mujoco.MjData, record: AnomalyRecord) -> np.ndarray:
    """The box's four top corners now (it may have been nudged or turned)."""
    spec = record.active.spec
    assert isinstance(spec, Box) and record.box_body is not None
    body = data.body(record.box_body)
    yaw = math.atan2(float(body.xmat[3]), float(body.xmat[0]))
    corners = box_corners(float(body.xpos[0]), float(body.xpos[1]), yaw, spec.size_m / 2)
    return np.column_stack([corners, np.full(4, float(body.xpos[2]) + spec.height_m / 2)])


def total_flip_torque(records: Iterable[AnomalyRecord]) -> np.ndarray:
    """The sum of the torques of the flips still pushing (before their end step)."""
    total = np.zeros(3)
    for record in records:
        if record.flip_torque is not None and record.flip_end_step is not None:
            total += record.flip_torque
    return total


def beside_thresholds(
    records: Iterable[AnomalyRecord], pose: Pose2D, robot_radius: float
) -> Pose2D:
    """`pose`, moved square off any threshold strip its footprint overlaps."""
    x, y = pose.x, pose.y
    for record in records:
        strip, spec = record.active.strip, record.active.spec
        if strip is None or not isinstance(spec, DoorThreshold):
            continue
        ux, uy = math.cos(strip.yaw), math.sin(strip.yaw)
        along = (x - strip.x) * ux + (y - strip.y) * uy
        across = -(x - strip.x) * uy + (y - strip.y) * ux
        clear = robot_radius + spec.base_m / 2 + 0.02
        if abs(along) > strip.length / 2 + robot_radius or abs(across) >= clear:
            continue
        shift = math.copysign(clear, across if across else 1.0) - across
        x, y = x - shift * uy, y + shift * ux
    return Pose2D(x, y, pose.yaw)


def off_unsafe_floor(
    records: Iterable[AnomalyRecord], pose: Pose2D, wheel_reach_m: float, grid: GridMap
) -> Pose2D:
    """`pose`, or, when a wheel (within `wheel_reach_m` of the centre) stands on a slippery
    patch or over a hole, the centre of the nearest floor cell beside them, same heading: a
    person does not set a robot down where its wheels cannot grip, nor in a hole. A cell centre
    is clear of the walls (a cell is one body wide)."""
    patches = [
        r.active.spec.cell
        for r in records
        if isinstance(r.active.spec, SlipperyPatch) and r.active.vertices is not None
    ] + [r.hole[0] for r in records if r.hole is not None]
    corners = [cell_corners(grid, cell) for cell in patches]
    if not any(_near_square(c, pose.x, pose.y, wheel_reach_m) for c in corners):
        return pose
    taken = set(patches)
    beside = {(r + dr, c + dc) for r, c in patches for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))}
    free = [cell for cell in beside - taken if grid.in_bounds(cell) and grid.is_reachable(cell)]
    if not free:
        return pose
    best = min(free, key=lambda cell: math.dist(grid.cell_to_world(cell), (pose.x, pose.y)))
    x, y = grid.cell_to_world(best)
    return Pose2D(x, y, pose.yaw)


def _near_square(corners: np.ndarray, x: float, y: float, reach: float) -> bool:
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    return bool(lo[0] - reach < x < hi[0] + reach and lo[1] - reach < y < hi[1] + reach)
