"""Sensor models of the simulated vacuum that need more than one MuJoCo sensor read.

The planar lidar (rays cast round the lidar site), the forward floor-ranging array (the rays
of a line-laser obstacle sensor, cast into the world geoms and the cable flexes), the cliff
sensors, the brush
roll's load (from real contact and constraint quantities) and the localisation error added to
the pose. The `Simulator` owns one of each and decides when they sample; every function here
only reads `MjData`, so sampling a sensor can never change the physics. docs/simulation.md
gives the models and the figures measured on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from app.pipeline.robot_io import CliffScan, FloorScan, LidarScan
from app.sim import constants as names


class Lidar:
    """The planar lidar: `rays` rays evenly round the lidar site, cast into the walls and the
    anomalies (`LIDAR_GEOMGROUP`) by one `mj_multiRay`; a ray that hits nothing reads
    `max_range`. Gaussian range noise comes from the generator given (the simulator's
    `default_rng(seed)`), which nothing else draws from.
    """

    def __init__(
        self, rays: int, max_range: float, noise_std: float, rng: np.random.Generator
    ) -> None:
        self.max_range = max_range
        self.noise_std = noise_std
        self._rng = rng
        angles = np.linspace(-math.pi, math.pi, rays, endpoint=False)
        self.angles = angles
        self._dirs_body = np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
        self._geomid = np.zeros(rays, dtype=np.int32)
        self._dist = np.zeros(rays, dtype=np.float64)
        self._geomgroup = np.asarray(names.LIDAR_GEOMGROUP, dtype=np.uint8)

    def cast(
        self, model: mujoco.MjModel, data: mujoco.MjData, site_id: int, sim_time: float
    ) -> LidarScan:
        origin = data.site_xpos[site_id].copy()
        rot = data.site_xmat[site_id].reshape(3, 3)
        vec = (self._dirs_body @ rot.T).ravel()
        mujoco.mj_multiRay(
            model,
            data,
            origin,
            vec,
            self._geomgroup,
            1,
            -1,
            self._geomid,
            self._dist,
            None,
            len(self.angles),
            self.max_range,
        )
        ranges = self._dist.copy()
        hit = ranges >= 0
        if self.noise_std > 0:
            ranges[hit] += self._rng.normal(0.0, self.noise_std, int(hit.sum()))
        ranges = np.where(hit, np.clip(ranges, 0.0, self.max_range), self.max_range)
        return LidarScan(
            angles=self.angles.copy(),
            ranges=ranges,
            max_range=self.max_range,
            sim_time=sim_time,
        )


@dataclass(frozen=True)
class FloorRangerConfig:
    """Geometry of the forward floor-ranging array (body frame: x forward, y left, z up).

    One emitter on the bumper's front edge projects `len(rows_ahead_m)` fans of
    `rays_per_row` rays; on a flat floor each fan lands on a straight line across the robot,
    `rows_ahead_m[k]` ahead of the bumper front, from `-half_width_m` to `+half_width_m`
    (a little wider than the robot so the wheels' tracks are covered).
    """

    emitter_height_m: float = 0.07
    rows_ahead_m: tuple[float, ...] = (0.05, 0.20, 0.35)
    rays_per_row: int = 32
    half_width_m: float = 0.19
    max_range_m: float = 1.0

    def __post_init__(self) -> None:
        if self.emitter_height_m <= 0:
            raise ValueError(f"emitter_height_m must be > 0, got {self.emitter_height_m}")
        if not self.rows_ahead_m or any(d <= 0 for d in self.rows_ahead_m):
            raise ValueError(f"rows_ahead_m must be positive distances, got {self.rows_ahead_m}")
        if self.rays_per_row < 1:
            raise ValueError(f"rays_per_row must be >= 1, got {self.rays_per_row}")
        if self.half_width_m < 0:
            raise ValueError(f"half_width_m must be >= 0, got {self.half_width_m}")
        if self.max_range_m <= 0:
            raise ValueError(f"max_range_m must be > 0, got {self.max_range_m}")

    def rays(self, bumper_x: float) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame origins (N, 3) and unit directions (N, 3), row by row, right to left."""
        emitter = np.array([bumper_x, 0.0, self.emitter_height_m])
        lateral = np.linspace(-self.half_width_m, self.half_width_m, self.rays_per_row)
        if self.rays_per_row == 1:
            lateral = np.zeros(1)
        targets = np.array(
            [[bumper_x + ahead, y, 0.0] for ahead in self.rows_ahead_m for y in lateral]
        )
        directions = targets - emitter
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        origins = np.tile(emitter, (len(directions), 1))
        return origins, directions


class FloorRanger:
    """Casts one sweep of the floor-ranging array from the robot's current kinematics.

    World geoms (walls, floor, anomalies: groups 0-2, static ones included) come from one
    `mj_multiRay`; the robot's own geoms are in group 3 and so never seen. Flexes are invisible
    to `mj_ray`/`mj_multiRay`, so each cable is cast separately with `mj_rayFlex` (edges: its
    vertices are 0.1 m apart), but only for the rays whose segment up to the geom hit passes
    through the cable's bounding box, and not at all when the cable is out of the fan's reach
    (one distance test). The nearest hit wins.
    Gaussian range noise comes from the generator given, which nothing else draws from.
    """

    def __init__(
        self,
        config: FloorRangerConfig,
        bumper_x: float,
        noise_std: float,
        rng: np.random.Generator,
    ) -> None:
        if noise_std < 0:
            raise ValueError(f"floor-scan noise std must be >= 0, got {noise_std}")
        self.config = config
        self.noise_std = noise_std
        self._rng = rng
        self.origins, self.directions = config.rays(bumper_x)
        self._origins_ro = _read_only(self.origins)
        self._directions_ro = _read_only(self.directions)
        count = len(self.directions)
        self._geomid = np.zeros(count, dtype=np.int32)
        self._dist = np.zeros(count, dtype=np.float64)
        self._geomgroup = np.asarray(names.FLOOR_SCAN_GEOMGROUP, dtype=np.uint8)
        self._vertid = np.zeros(1, dtype=np.int32)
        self._edge_model: mujoco.MjModel | None = None
        self._half_edges: dict[int, float] = {}

    def sweep(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        body_id: int,
        flex_ids: list[int],
        sim_time: float,
    ) -> FloorScan:
        cfg = self.config
        rot = data.xmat[body_id].reshape(3, 3)
        # All rays leave the one emitter, which is what mj_multiRay casts from.
        origin = data.xpos[body_id] + rot @ self.origins[0]
        dirs = self.directions @ rot.T
        mujoco.mj_multiRay(
            model,
            data,
            origin,
            dirs.ravel(),
            self._geomgroup,
            1,
            -1,
            self._geomid,
            self._dist,
            None,
            len(dirs),
            cfg.max_range_m,
        )
        dist = self._dist
        dist[dist < 0] = math.inf
        if flex_ids:
            reach = np.minimum(dist, cfg.max_range_m)
            fan_radius = float(reach.max())
            for flex in flex_ids:
                self._cast_flex(model, data, flex, origin, dirs, dist, reach, fan_radius)
        hit = dist <= cfg.max_range_m
        # One draw per ray and sweep whether it hit or not, so the stream never depends on
        # what the rays saw.
        noise = self._rng.normal(0.0, self.noise_std, len(dist)) if self.noise_std > 0 else 0.0
        ranges = np.where(hit, np.clip(dist + noise, 0.0, cfg.max_range_m), cfg.max_range_m)
        ranges.flags.writeable = False
        return FloorScan(
            origins=self._origins_ro,
            directions=self._directions_ro,
            ranges=ranges,
            max_range=cfg.max_range_m,
            sim_time=sim_time,
        )

    def _half_edge(self, model: mujoco.MjModel, flex: int) -> float:
        """Half the flex's longest rest edge, stretched by half for margin (cached per model)."""
        if model is not self._edge_model:
            self._edge_model, self._half_edges = model, {}
        if flex not in self._half_edges:
            adr, num = int(model.flex_edgeadr[flex]), int(model.flex_edgenum[flex])
            rest = model.flexedge_length0[adr : adr + num]
            self._half_edges[flex] = 0.75 * float(rest.max()) if num else 0.0
        return self._half_edges[flex]

    def _cast_flex(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        flex: int,
        origin: np.ndarray,
        dirs: np.ndarray,
        dist: np.ndarray,
        reach: np.ndarray,
        fan_radius: float,
    ) -> None:
        """Lower `dist` where a ray meets the flex before its geom hit (`reach`: the rays'
        lengths up to that hit, at most `fan_radius`)."""
        adr, num = int(model.flex_vertadr[flex]), int(model.flex_vertnum[flex])
        verts = data.flexvert_xpos[adr : adr + num]
        pad = float(model.flex_radius[flex]) + 1e-4
        # The common case, and cheap: the cable is out of the fan's reach. Every point of an
        # edge lies within half its length of a vertex.
        nearest = float(np.min(np.sum((verts - origin) ** 2, axis=1)))
        if nearest > (fan_radius + pad + self._half_edge(model, flex)) ** 2:
            return
        lo, hi = verts.min(axis=0) - pad, verts.max(axis=0) + pad
        # Slab test of every ray segment against the cable's box; a zero direction component
        # gives +-inf (inside the slab) or an empty interval (outside), as it should.
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - origin) / dirs
            t2 = (hi - origin) / dirs
        near = np.fmax.reduce(np.fmin(t1, t2), axis=1)
        far = np.fmin.reduce(np.fmax(t1, t2), axis=1)
        candidates = np.flatnonzero((near <= far) & (far >= 0.0) & (near <= reach))
        for i in candidates:
            d = mujoco.mj_rayFlex(
                model, data, 0, False, True, False, False, flex, origin, dirs[i], self._vertid
            )
            if 0.0 <= d < dist[i]:
                dist[i] = d


class CliffSensors:
    """The downward cliff sensors: one ray per sensor straight down the body's -z, into the
    floor and anything on it (`FLOOR_SCAN_GEOMGROUP`); no floor within `max_range` reads
    `max_range`. A real cliff sensor is an infrared range finder with a short reach; this one
    is noise-free and reads the current kinematics whenever asked (it draws no random numbers),
    and it does not see cables (flexes), which lie on the floor and would only read nearer.
    """

    def __init__(self, positions: tuple[tuple[float, float, float], ...], max_range: float) -> None:
        self.positions = positions
        self.max_range = max_range
        self._local = np.asarray(positions, dtype=float)
        self._geomgroup = np.asarray(names.FLOOR_SCAN_GEOMGROUP, dtype=np.uint8)
        self._geomid = np.zeros(1, dtype=np.int32)

    def read(self, model: mujoco.MjModel, data: mujoco.MjData, body_id: int) -> CliffScan:
        rot = data.xmat[body_id].reshape(3, 3)
        down = -rot[:, 2].copy()
        origins = data.xpos[body_id] + self._local @ rot.T
        ranges = []
        for origin in origins:
            d = mujoco.mj_ray(model, data, origin, down, self._geomgroup, 1, -1, self._geomid)
            ranges.append(self.max_range if d < 0 or d > self.max_range else float(d))
        return CliffScan(self.positions, tuple(ranges), self.max_range)


def _read_only(array: np.ndarray) -> np.ndarray:
    out = array.copy()
    out.flags.writeable = False
    return out


def brush_load(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    *,
    brush_geom: int,
    jam_eq: int,
    margin: float,
    rated_pull_n: float,
) -> float:
    """The brush roll's load from the current contacts and constraint forces (read only).

    Two parts, in units of the roll's rated stall:
    - drag: each contact of the brush with a cable flex adds `BRUSH_DRAG_PER_CONTACT` times how
      far the cable has come into the brush's sensing margin (0 at the margin's edge, 1 when
      touching, up to 2 pressed in), the bristles combing over a cable at the roll's lip;
    - tension: while the jam tether is active, the horizontal force it carries (the cable wound
      into the roll being pulled) over `rated_pull_n`, the tension the roll is rated to stall
      at, so the drive pulling with both wheels at their torque limit reads 1.
    The sum is capped at `BRUSH_LOAD_MAX` (the motor driver's current limit): the tether's
    impact in the step it engages would otherwise read far above stall for one sample.
    """
    drag = 0.0
    ncon = data.ncon
    if ncon:
        geoms = data.contact.geom[:ncon]
        flexes = data.contact.flex[:ncon]
        on_cable = (geoms == brush_geom).any(axis=1) & (flexes >= 0).any(axis=1)
        if on_cable.any():
            engaged = (margin - data.contact.dist[:ncon][on_cable]) / margin
            drag = BRUSH_DRAG_PER_CONTACT * float(np.clip(engaged, 0.0, 2.0).sum())
    tension = 0.0
    if data.eq_active[jam_eq]:
        nefc = data.nefc
        rows = np.flatnonzero(
            (data.efc_type[:nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
            & (data.efc_id[:nefc] == jam_eq)
        )
        # A connect has three rows, the world x, y and z components of its force.
        if len(rows) == 3:
            fx, fy = float(data.efc_force[rows[0]]), float(data.efc_force[rows[1]])
            tension = math.hypot(fx, fy) / rated_pull_n
    return min(BRUSH_LOAD_MAX, drag + tension)


BRUSH_DRAG_PER_CONTACT = 0.1
"""Brush load per brush-cable contact at touching depth (a cable combed at the roll's lip)."""
BRUSH_LOAD_MAX = 2.0
"""The load reading saturates here, twice the rated stall."""


class PoseError:
    """The localisation error: a first-order Gauss-Markov process per axis.

    x and y (world metres, std `std_m` each) and heading (radians, std `std_rad`) are
    independent; each relaxes towards 0 with time constant `tau_s` while white noise keeps its
    stationary std. It starts from the stationary distribution and advances only through
    `advance()` (the simulator calls it on its sample grid in sim time), so how often the pose
    is read never matters.
    """

    def __init__(
        self, std_m: float, std_rad: float, tau_s: float, dt: float, rng: np.random.Generator
    ) -> None:
        if std_m < 0 or std_rad < 0:
            raise ValueError(f"pose noise stds must be >= 0, got {std_m} m, {std_rad} rad")
        if tau_s <= 0:
            raise ValueError(f"pose noise time constant must be > 0, got {tau_s}")
        self.std = np.array([std_m, std_m, std_rad])
        self.enabled = bool(self.std.any())
        self._decay = math.exp(-dt / tau_s)
        self._drive = math.sqrt(1.0 - self._decay**2)
        self._rng = rng
        self.offset = self._rng.normal(0.0, 1.0, 3) * self.std if self.enabled else np.zeros(3)

    def advance(self) -> None:
        if self.enabled:
            kick = self._rng.normal(0.0, 1.0, 3) * self.std
            self.offset = self._decay * self.offset + self._drive * kick
