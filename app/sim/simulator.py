"""The MuJoCo simulator: one vacuum in a world built from a GridMap.

`Simulator` implements `app.pipeline.robot_io.RobotIO` (the only way the pipeline drives it) and
adds what tests, the run owner and the viewer need: stepping, wheel-speed commands, ground-truth
accessors, anomalies added and removed while running, and `right_robot()`.

Only the thread that steps a `Simulator` may call any of its methods: MuJoCo kills the process
if MjData is touched during `mj_step` (docs/architecture.md). Anomalies are inserted by editing
the live `MjSpec` and `spec.recompile(model, data)`, which keeps the state bit-for-bit.

Senses beyond MuJoCo's own sensors (the forward floor-ranging array, the brush roll's load, the
localisation error of `pose()`) are modelled in `app.sim.sensors`; the floor sweep and the pose
error are sampled here, inside `step()`, on a 20 Hz grid of sim time, each drawing its noise from
a random stream of its own, so reading them any number of times, or switching them on, leaves
the physics and every other reading bit-identical.

Each anomaly kind's bodies are built in `app.sim.builders`; the brush-jam model (a cable run
over at speed tethers the robot until `release_entanglement()`, `right_robot()` or the cable's
removal) is `app.sim.brush`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from app.anomalies.flip import Flip
from app.geometry import tilt_from_quat, wrap_angle
from app.maps import GridMap
from app.pipeline.robot_io import (
    CLIFF_SENSOR_POSITIONS,
    CLIFF_SENSOR_RANGE_M,
    CliffScan,
    Contacts,
    FloorScan,
    ImuReading,
    LidarScan,
    MotorLoads,
    Pose2D,
)
from app.sim import builders
from app.sim import constants as names
from app.sim.anomalies import ActiveAnomaly, AnomalySpec
from app.sim.brush import BRUSH_CHECK_STEPS, FAR_CHECK_STEPS, BrushJam
from app.sim.robot import VacuumParams, add_vacuum
from app.sim.sensors import (
    CliffSensors,
    FloorRanger,
    FloorRangerConfig,
    Lidar,
    PoseError,
    brush_load,
)
from app.sim.world import WallBox, add_world, lay_floor, wall_boxes

TIMESTEP = 0.002
"""Physics step, seconds (implicitfast)."""
WHEEL_TOUCH_N = 0.05
"""A wheel touch-sensor force above this (N) counts as the wheel being on the floor."""
BUMPER_TOUCH_N = 0.5
SAMPLE_STEPS = 25
"""The sample grid of the floor-ranging array and the pose error: every 50 ms of sim time
(20 Hz, one control tick), counted from step 0."""
FLOOR_SCAN_STREAM = 1
POSE_ERROR_STREAM = 2
"""Spawn keys of the random streams the floor-ranging noise and the pose error draw from: each
is seeded from the sim seed but separate from the lidar's, so switching them on or reading them
leaves every other reading bit-identical."""


@dataclass(frozen=True)
class SimSnapshot:
    """Immutable ground-truth view of the simulation after a step (for the run's snapshot)."""

    sim_time: float
    pose: Pose2D
    velocity: tuple[float, float]
    tilt: float
    wheels_on_floor: tuple[bool, bool]
    bumper: bool
    jammed: bool
    anomalies: tuple[ActiveAnomaly, ...] = field(default=())


@dataclass
class _Ids:
    """Ids and addresses resolved from names after every compile."""

    robot_body: int
    root_qpos: int
    root_dof: int
    hinge_qpos: tuple[int, int]
    hinge_dof: tuple[int, int]
    slide_qpos: tuple[int, int]
    slide_dof: tuple[int, int]
    motors: tuple[int, int]
    brush_geom: int
    brush_site: int
    lidar_site: int
    jam_eq: int
    sensor: dict[str, slice]
    robot_dofs: np.ndarray
    flexes: dict[str, int]

    @classmethod
    def resolve(cls, model: mujoco.MjModel) -> _Ids:
        joint = model.joint
        root = joint(names.ROBOT_FREEJOINT)
        hinges = [joint(names.WHEEL_HINGE.format(side=s)) for s in names.WHEEL_SIDES]
        slides = [joint(names.WHEEL_SLIDE.format(side=s)) for s in names.WHEEL_SIDES]
        sensor = {}
        for i in range(model.nsensor):
            adr, dim = int(model.sensor_adr[i]), int(model.sensor_dim[i])
            sensor[model.sensor(i).name] = slice(adr, adr + dim)
        root_dof = int(root.dofadr[0])
        dofs = [root_dof + k for k in range(6)]
        dofs += [int(j.dofadr[0]) for j in hinges + slides]
        return cls(
            robot_body=model.body(names.ROBOT_BODY).id,
            root_qpos=int(root.qposadr[0]),
            root_dof=root_dof,
            hinge_qpos=tuple(int(j.qposadr[0]) for j in hinges),
            hinge_dof=tuple(int(j.dofadr[0]) for j in hinges),
            slide_qpos=tuple(int(j.qposadr[0]) for j in slides),
            slide_dof=tuple(int(j.dofadr[0]) for j in slides),
            motors=tuple(
                model.actuator(names.WHEEL_MOTOR.format(side=s)).id for s in names.WHEEL_SIDES
            ),
            brush_geom=model.geom(names.BRUSH_GEOM).id,
            brush_site=model.site(names.BRUSH_SITE).id,
            lidar_site=model.site(names.LIDAR_SITE).id,
            jam_eq=model.equality(names.JAM_EQUALITY).id,
            sensor=sensor,
            robot_dofs=np.asarray(dofs, dtype=int),
            flexes={
                mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_FLEX, i): i for i in range(model.nflex)
            },
        )


class Simulator:
    """A MuJoCo robot vacuum in a world built from `grid`, spawned on the dock facing +x.

    Deterministic: the same map, seed and command sequence give a bit-identical trajectory. The
    seed drives the sensor noise (lidar ranges, floor-scan ranges, optional pose error), each
    from its own random stream.

    `pose_noise_m` / `heading_noise_rad` are the stationary stds of the localisation error that
    `pose()` adds to the true pose (a Gauss-Markov process with time constant
    `pose_noise_tau_s`); 0 (the default) makes `pose()` exactly `true_pose()`.
    `floor_noise_std` is the floor-scan range noise (metres), `floor_ranger` its ray geometry;
    `floor_ranging` False switches the array off (runs whose detectors never read it skip the
    cast, about a tenth of a control tick), and `floor_scan()` then refuses to answer.
    """

    def __init__(
        self,
        grid: GridMap,
        seed: int = 0,
        *,
        params: VacuumParams | None = None,
        lidar_hz: float = 10.0,
        lidar_rays: int = 180,
        lidar_range: float = 8.0,
        lidar_noise_std: float = 0.005,
        floor_ranger: FloorRangerConfig | None = None,
        floor_noise_std: float = 0.003,
        floor_ranging: bool = True,
        pose_noise_m: float = 0.0,
        heading_noise_rad: float = 0.0,
        pose_noise_tau_s: float = 5.0,
        jam_min_speed: float = 0.2,
        wall_height: float = 0.4,
        start: Pose2D | None = None,
    ) -> None:
        if lidar_rays < 1:
            raise ValueError(f"lidar_rays must be >= 1, got {lidar_rays}")
        if lidar_hz <= 0:
            raise ValueError(f"lidar_hz must be > 0, got {lidar_hz}")
        self.grid = grid
        self.seed = seed
        self.params = params or VacuumParams()
        self.lidar_period = 1.0 / lidar_hz
        self.jam_min_speed = jam_min_speed
        self._lidar = Lidar(lidar_rays, lidar_range, lidar_noise_std, np.random.default_rng(seed))
        self.floor_ranging = floor_ranging
        self._floor_ranger = FloorRanger(
            floor_ranger or FloorRangerConfig(),
            bumper_x=self.params.radius,
            noise_std=floor_noise_std,
            rng=_stream(seed, FLOOR_SCAN_STREAM),
        )
        self._cliff = CliffSensors(CLIFF_SENSOR_POSITIONS, CLIFF_SENSOR_RANGE_M)
        self._pose_error = PoseError(
            pose_noise_m,
            heading_noise_rad,
            pose_noise_tau_s,
            dt=SAMPLE_STEPS * TIMESTEP,
            rng=_stream(seed, POSE_ERROR_STREAM),
        )

        self.walls: tuple[WallBox, ...] = tuple(wall_boxes(grid, height=wall_height))
        spec = mujoco.MjSpec()
        spec.modelname = f"vacuum_{grid.name}"
        spec.option.timestep = TIMESTEP
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        # Sleeping lets a resting cable cost almost nothing; the robot itself never sleeps.
        spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
        add_world(spec, grid, list(self.walls))
        if start is None:
            x, y = grid.cell_to_world(grid.dock)
            start = Pose2D(x, y, 0.0)
        add_vacuum(spec, self.params, (start.x, start.y, 0.0))
        robot = spec.body(names.ROBOT_BODY)
        robot.quat = [math.cos(start.yaw / 2), 0.0, 0.0, math.sin(start.yaw / 2)]
        robot.sleep = mujoco.mjtSleepPolicy.mjSLEEP_NEVER
        self._spec = spec
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._ids = _Ids.resolve(self.model)
        # Suspension starts at its rest travel so the first steps do not bounce.
        for adr in self._ids.slide_qpos:
            self.data.qpos[adr] = self.params.rest_travel
        mujoco.mj_forward(self.model, self.data)

        self._steps = 0
        self._wheel_cmd = (0.0, 0.0)
        self._encoder_zero = self._hinge_angles()
        self._records: dict[int, builders.AnomalyRecord] = {}
        self._next_id = 1
        self._brush = BrushJam(TIMESTEP)
        self._scan: LidarScan | None = None
        self._scan_step = -(10**9)
        self._floor_scan = self._sweep_floor() if floor_ranging else None

    # -- RobotIO ---------------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        return self._steps * TIMESTEP

    def pose(self) -> Pose2D:
        """The localisation pose: ground truth plus the pose error, if any (it changes only on
        the 20 Hz sample grid, however often it is read)."""
        true = self.true_pose()
        if not self._pose_error.enabled:
            return true
        dx, dy, dyaw = (float(v) for v in self._pose_error.offset)
        # Heading noise off leaves the heading exactly true (wrapping would round it).
        yaw = wrap_angle(true.yaw + dyaw) if dyaw else true.yaw
        return Pose2D(true.x + dx, true.y + dy, yaw)

    def set_body_velocity(self, v: float, w: float) -> None:
        """Forward speed v (m/s) and yaw rate w (rad/s) via the differential-drive wheel speeds."""
        b = self.params.half_track
        self.set_wheel_speeds(v - w * b, v + w * b)

    def stop(self) -> None:
        self.set_wheel_speeds(0.0, 0.0)

    def imu(self) -> ImuReading:
        s, d = self._ids.sensor, self.data.sensordata
        quat = d[s[names.SENSOR_QUAT]]
        gyro = d[s[names.SENSOR_GYRO]]
        accel = d[s[names.SENSOR_ACCEL]]
        return ImuReading(
            quat=(float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])),
            gyro=(float(gyro[0]), float(gyro[1]), float(gyro[2])),
            accel=(float(accel[0]), float(accel[1]), float(accel[2])),
        )

    def lidar(self) -> LidarScan:
        """The latest scan; a new one is cast (lazily) when the last is a lidar period old."""
        period_steps = round(self.lidar_period / TIMESTEP)
        if self._scan is None or self._steps - self._scan_step >= period_steps:
            self._scan = self._lidar.cast(
                self.model, self.data, self._ids.lidar_site, self.sim_time
            )
            self._scan_step = self._steps
        return self._scan

    def contacts(self) -> Contacts:
        return Contacts(bumper=self.bumper(), wheels_on_floor=self.wheel_contacts())

    def odometry(self) -> tuple[float, float]:
        """Accumulated wheel travel (left, right), metres, from the wheel encoders."""
        s, d = self._ids.sensor, self.data.sensordata
        r = self.params.wheel_radius
        travel = []
        for side, zero in zip(names.WHEEL_SIDES, self._encoder_zero, strict=True):
            angle = float(d[s[names.SENSOR_ENCODER.format(side=side)]][0])
            travel.append((angle - zero) * r)
        return (travel[0], travel[1])

    def floor_scan(self) -> FloorScan:
        """The latest sweep of the forward floor-ranging array, taken on the 20 Hz sample grid
        inside `step()` (reading it casts nothing and draws no noise). RuntimeError when the
        array is off."""
        if self._floor_scan is None:
            raise RuntimeError("this simulator's floor-ranging array is off (floor_ranging=False)")
        return self._floor_scan

    def wheel_drop(self) -> tuple[bool, bool]:
        """Wheel-drop switches: the suspension is (nearly) at full extension."""
        lowest = self.params.suspension_range[0] + 0.0005
        left, right = self.suspension_travel()
        return (left <= lowest, right <= lowest)

    def motor_loads(self) -> MotorLoads:
        """Drive-wheel motor torques and the brush roll's load (see `app.sim.sensors`)."""
        ids, p = self._ids, self.params
        torque = self.data.actuator_force[list(ids.motors)]
        load = brush_load(
            self.model,
            self.data,
            brush_geom=ids.brush_geom,
            jam_eq=ids.jam_eq,
            margin=p.brush_margin,
            rated_pull_n=2.0 * p.wheel_torque_limit / p.wheel_radius,
        )
        return MotorLoads(
            wheel_torque_nm=(float(torque[0]), float(torque[1])),
            wheel_torque_limit_nm=p.wheel_torque_limit,
            brush_load=load,
        )

    # -- commands and stepping -------------------------------------------------------------------
    def cliff_sensors(self) -> CliffScan:
        """The four downward cliff sensors' ranges now (cast on demand: four rays)."""
        return self._cliff.read(self.model, self.data, self._ids.robot_body)

    def set_wheel_speeds(self, left: float, right: float) -> None:
        """Tyre speeds (m/s) of the left and right wheel, clipped to the motor's range."""
        limit = self.params.max_wheel_speed
        left = float(np.clip(left, -limit, limit))
        right = float(np.clip(right, -limit, limit))
        self._wheel_cmd = (left, right)
        self._apply_controls()

    def step(self, n: int = 1) -> None:
        """Advance `n` physics steps of 2 ms."""
        if n < 0:
            raise ValueError(f"step count must be >= 0, got {n}")
        remaining = n
        while remaining > 0:
            chunk = remaining
            flip_ends = [
                rec.flip_end_step for rec in self._records.values() if rec.flip_end_step is not None
            ]
            if flip_ends:
                chunk = min(chunk, max(1, min(flip_ends) - self._steps))
            watch_brush = self._brush.watching(self._records)
            far = watch_brush and not self._brush.cable_near(
                self.model, self.data, self._flex_ids(), self.data.xpos[self._ids.robot_body]
            )
            if far:
                chunk = min(chunk, FAR_CHECK_STEPS)
            elif watch_brush:
                chunk = min(chunk, BRUSH_CHECK_STEPS)
            self._advance(chunk)
            remaining -= chunk
            if flip_ends:
                self._update_flips()
            if far:
                self._brush.clear_for(chunk)
            elif watch_brush:
                self._brush.check(
                    self.model,
                    self.data,
                    self._ids,
                    self._records,
                    chunk,
                    min_speed=self.jam_min_speed,
                    forward_speed=lambda: self.body_velocity()[0],
                )

    # -- ground truth and extra sensors ------------------------------------------------------------
    def true_pose(self) -> Pose2D:
        """Ground-truth planar pose, from the current state (not the last step's kinematics)."""
        px, py, _, w, x, y, z = self.data.qpos[
            self._ids.root_qpos : self._ids.root_qpos + 7
        ].tolist()
        # Heading of the body x axis: stays meaningful when the robot lies on its back.
        yaw = math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))
        return Pose2D(px, py, yaw)

    def position(self) -> np.ndarray:
        """World position (x, y, z) of the body origin (on the floor under the axle at rest)."""
        adr = self._ids.root_qpos
        return self.data.qpos[adr : adr + 3].copy()

    def _rotation(self) -> np.ndarray:
        adr = self._ids.root_qpos
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, self.data.qpos[adr + 3 : adr + 7])
        return mat.reshape(3, 3)

    def body_velocity(self) -> tuple[float, float]:
        """Ground-truth forward speed (m/s, along the heading) and yaw rate (rad/s)."""
        dof = self._ids.root_dof
        lin = self.data.qvel[dof : dof + 3]
        ang_local = self.data.qvel[dof + 3 : dof + 6]
        rot = self._rotation()
        heading = rot[:, 0]
        forward = float(np.dot(lin[:2], heading[:2]) / max(np.linalg.norm(heading[:2]), 1e-9))
        yaw_rate = float((rot @ ang_local)[2])
        return forward, yaw_rate

    def robot_qvel(self) -> np.ndarray:
        """All robot velocities: free joint (6), wheel spins (2), suspensions (2)."""
        return self.data.qvel[self._ids.robot_dofs].copy()

    def tilt(self) -> float:
        """Angle (rad) between the body z axis and world up: 0 upright, pi upside down."""
        quat = self.data.sensordata[self._ids.sensor[names.SENSOR_QUAT]]
        return tilt_from_quat((float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])))

    def wheel_contacts(self) -> tuple[bool, bool]:
        """Whether each wheel (left, right) touches the floor or anything under it."""
        s, d = self._ids.sensor, self.data.sensordata
        out = [
            float(d[s[names.SENSOR_WHEEL_TOUCH.format(side=side)]][0]) > WHEEL_TOUCH_N
            for side in names.WHEEL_SIDES
        ]
        return (out[0], out[1])

    def suspension_travel(self) -> tuple[float, float]:
        """Suspension position (m) of each wheel; negative is extended (wheel dropping)."""
        s, d = self._ids.sensor, self.data.sensordata
        out = [
            float(d[s[names.SENSOR_SUSPENSION.format(side=side)]][0]) for side in names.WHEEL_SIDES
        ]
        return (out[0], out[1])

    def bumper(self) -> bool:
        d = self.data.sensordata[self._ids.sensor[names.SENSOR_BUMPER]]
        return float(d[0]) > BUMPER_TOUCH_N

    def robot_contacts_with(self, anomaly_id: int) -> set[str]:
        """Ground truth: names of the robot geoms touching an anomaly (threshold or cable)."""
        record = self._records.get(anomaly_id)
        if record is None:
            raise KeyError(f"no active anomaly with id {anomaly_id}")
        return builders.robot_geoms_touching(
            self.model, self.data, record, self._ids.flexes, self._ids.robot_body
        )

    @property
    def lidar_range(self) -> float:
        return self._lidar.max_range

    @property
    def lidar_noise_std(self) -> float:
        return self._lidar.noise_std

    @property
    def jammed(self) -> bool:
        """Ground truth: the brush is jammed on a cable. The pipeline must never read this."""
        return self._brush.jammed

    def warnings(self) -> dict[str, int]:
        """MuJoCo warning counters that are non-zero, by warning name."""
        out = {}
        for i, w in enumerate(self.data.warning):
            if w.number:
                out[mujoco.mjtWarning(i).name] = int(w.number)
        return out

    def snapshot(self) -> SimSnapshot:
        return SimSnapshot(
            sim_time=self.sim_time,
            pose=self.true_pose(),
            velocity=self.body_velocity(),
            tilt=self.tilt(),
            wheels_on_floor=self.wheel_contacts(),
            bumper=self.bumper(),
            jammed=self._brush.jammed,
            anomalies=tuple(self.anomalies()),
        )

    # -- anomalies -------------------------------------------------------------------------------
    def add_anomaly(self, spec: AnomalySpec) -> int:
        """Insert an anomaly now; returns its id. Raises ValueError (sim unchanged) on bad input."""
        anomaly_id = self._next_id
        build = builders.BUILDERS.get(type(spec))
        if build is None:
            raise ValueError(f"unknown anomaly spec {spec!r}")
        site = builders.BuildSite(
            mjspec=self._spec,
            grid=self.grid,
            robot=self.true_pose(),
            robot_radius=self.params.radius,
            robot_rotation=self._rotation(),
            step=self._steps,
            timestep=TIMESTEP,
            recompile=self._recompile,
            holes=self._holes(),
        )
        record = build(site, anomaly_id, spec)
        self._next_id += 1
        self._records[anomaly_id] = record
        if record.flip_torque is not None:
            self._apply_flip_torques()
        return anomaly_id

    def remove_anomaly(self, anomaly_id: int) -> None:
        """Take an anomaly out now. A flip only stops its torque (the robot stays as it is);
        removing the cable that jams the brush takes it out of the brush too (released)."""
        record = self._records.get(anomaly_id)
        if record is None:
            raise KeyError(f"no active anomaly with id {anomaly_id}")
        del self._records[anomaly_id]
        if self._brush.jammed and self._brush.cable == anomaly_id:
            self.release_entanglement()
        if record.flip_torque is not None:
            self._apply_flip_torques()
        edited = builders.remove_from_spec(self._spec, record)
        if record.hole is not None:
            lay_floor(self._spec, self.grid, self._holes())
            edited = True
        if edited:
            self._recompile()

    def _holes(self) -> dict[tuple[int, int], float]:
        """The cliffs' holes in the floor now (cell -> depth)."""
        return {r.hole[0]: r.hole[1] for r in self._records.values() if r.hole is not None}

    def anomalies(self) -> list[ActiveAnomaly]:
        """Active anomalies; a cable comes with its current vertex positions."""
        return [
            builders.live_anomaly(self.model, self.data, self._ids.flexes, record)
            for record in self._records.values()
        ]

    def release_entanglement(self) -> bool:
        """Free a jammed brush (the cable has been dealt with); returns whether it was jammed."""
        return self._brush.release(self.data, self._ids)

    def right_robot(self) -> None:
        """What a person does when asked to help: lift the robot, set it down upright where it
        is (same x, y and heading), at rest. Lifting it also pulls any cable out of the brush
        and ends a flip. Nobody sets a robot down on a door threshold: one stranded on it (or
        lifted off it) goes down just beside it, on the side its centre was on; nor with a
        wheel on a slippery patch or over a hole: it goes down on the nearest floor cell beside
        them."""
        pose = builders.beside_thresholds(
            self._records.values(), self.true_pose(), self.params.radius
        )
        pose = builders.off_unsafe_floor(
            self._records.values(), pose, self._wheel_reach(), self.grid
        )
        ids, d = self._ids, self.data
        for anomaly_id in [k for k, r in self._records.items() if isinstance(r.active.spec, Flip)]:
            del self._records[anomaly_id]
        self._apply_flip_torques()
        self.release_entanglement()
        q = ids.root_qpos
        d.qpos[q : q + 3] = [pose.x, pose.y, 0.002]
        d.qpos[q + 3 : q + 7] = [math.cos(pose.yaw / 2), 0.0, 0.0, math.sin(pose.yaw / 2)]
        for adr in ids.slide_qpos:
            d.qpos[adr] = self.params.rest_travel
        d.qvel[ids.robot_dofs] = 0.0
        mujoco.mj_forward(self.model, d)

    # -- internals -------------------------------------------------------------------------------
    def _wheel_reach(self) -> float:
        """How far from the centre the drive wheels' outer edges are."""
        return self.params.half_track + self.params.wheel_width / 2

    def _advance(self, n: int) -> None:
        """`n` physics steps, sampling the floor scan and the pose error at each point of the
        sample grid they pass. The brush and flip checks stay on the caller's chunks, so the
        trajectory is the same as one `mj_step` of n steps."""
        while n > 0:
            k = min(n, SAMPLE_STEPS - self._steps % SAMPLE_STEPS)
            mujoco.mj_step(self.model, self.data, k)
            self._steps += k
            n -= k
            if self._steps % SAMPLE_STEPS == 0:
                if self.floor_ranging:
                    self._floor_scan = self._sweep_floor()
                self._pose_error.advance()

    def _flex_ids(self) -> list[int]:
        return [self._ids.flexes[r.flex_name] for r in self._records.values() if r.flex_name]

    def _sweep_floor(self) -> FloorScan:
        # After mj_step the kinematics (xpos, flex vertices) are those the step started from,
        # one step behind qpos; the sweep uses them throughout, as the IMU's reading does.
        return self._floor_ranger.sweep(
            self.model,
            self.data,
            self._ids.robot_body,
            self._flex_ids(),
            self.sim_time,
        )

    def _hinge_angles(self) -> tuple[float, float]:
        s, d = self._ids.sensor, self.data.sensordata
        out = [float(d[s[names.SENSOR_ENCODER.format(side=side)]][0]) for side in names.WHEEL_SIDES]
        return (out[0], out[1])

    def _apply_controls(self) -> None:
        r = self.params.wheel_radius
        for motor, speed in zip(self._ids.motors, self._wheel_cmd, strict=True):
            self.data.ctrl[motor] = speed / r

    def _recompile(self) -> mujoco.MjModel:
        """Recompile the edited spec keeping the state, then restore what lives outside it."""
        self.model, self.data = self._spec.recompile(self.model, self.data)
        self._ids = _Ids.resolve(self.model)
        self._apply_controls()
        self._apply_flip_torques()
        self._brush.restore(self.model, self.data, self._ids)
        mujoco.mj_forward(self.model, self.data)
        return self.model

    def _apply_flip_torques(self) -> None:
        total = builders.total_flip_torque(self._records.values())
        self.data.xfrc_applied[self._ids.robot_body, 3:6] = total

    def _update_flips(self) -> None:
        for record in self._records.values():
            if record.flip_end_step is not None and self._steps >= record.flip_end_step:
                record.flip_end_step = None
        self._apply_flip_torques()


def _stream(seed: int, key: int) -> np.random.Generator:
    """A random generator seeded from `seed` on its own stream `key` (independent of
    `default_rng(seed)`, the lidar's)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))
