"""The robot vacuum model: chassis, sprung drive wheels, caster, brush, sensors.

`VacuumParams` holds every physical figure of the vacuum, with defaults that reproduce the
calibration recorded in docs/simulation.md (measured with mujoco 4.0.1): a 0.35 m, 3.5 kg disc
with a bevelled 8 cm chassis 1 cm off the floor, two wheels on sprung suspension with 7.5 mm of
drop left at rest, and a low-friction caster. `add_vacuum` adds it to an `MjSpec`.

The body frame has its origin on the floor under the wheel axle midpoint when the robot rests on
a flat floor, x forward, y to the left, z up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from app.geometry import ROBOT_RADIUS_M
from app.sim import constants as names


@dataclass(frozen=True)
class VacuumParams:
    """Physical figures of the vacuum (SI units: metres, kilograms, newtons, seconds)."""

    radius: float = ROBOT_RADIUS_M
    chassis_mass: float = 3.2
    # Centre of mass ahead of the axle so the caster carries about 4 N at rest.
    com_x: float = 0.018
    com_z: float = 0.05
    belly_clearance: float = 0.010
    # The bevel: the belly disc (radius bevel_bottom_radius) widens to the full radius at
    # bevel_top_z, which is what lets the front ride up a ridge instead of butting into it.
    bevel_bottom_radius: float = 0.14
    bevel_top_z: float = 0.035
    chassis_top_z: float = 0.09
    chassis_friction: float = 0.5

    wheel_radius: float = 0.036
    wheel_width: float = 0.02
    wheel_mass: float = 0.15
    # Half the wheel track: sets where the ridge passes under the belly between the wheels
    # (high-centring) rather than under a wheel; 0.10 m puts the boundary at 50-55 degrees.
    half_track: float = 0.10
    wheel_friction: float = 1.2
    wheel_torque_limit: float = 0.6
    wheel_kv: float = 1.0
    max_wheel_speed: float = 0.5  # m/s at the tyre

    # Suspension: a slide per wheel, spring pushing the wheel down with preload at q = 0.
    suspension_stiffness: float = 600.0
    suspension_preload: float = 15.0
    suspension_damping: float = 10.0
    suspension_range: tuple[float, float] = (-0.010, 0.003)

    caster_radius: float = 0.02
    caster_x: float = 0.13
    caster_friction: float = 0.02

    # Sensor-only brush box under the front half of the belly (half sizes).
    brush_center_x: float = 0.065
    brush_half_size: tuple[float, float, float] = (0.055, 0.10, 0.0055)
    brush_bottom_z: float = 0.006
    brush_margin: float = 0.003

    lidar_height: float = 0.10

    @property
    def suspension_springref(self) -> float:
        """Spring rest position: the spring force at q = 0 equals the preload."""
        return -self.suspension_preload / self.suspension_stiffness

    @property
    def rest_travel(self) -> float:
        """Suspension position on a flat floor, from the static load on each wheel."""
        g = 9.81
        chassis_weight = self.chassis_mass * g
        # Moments about the axle: caster carries chassis_weight * com_x / caster_x.
        caster_load = chassis_weight * self.com_x / self.caster_x
        wheel_load = (chassis_weight - caster_load) / 2.0
        return self.suspension_springref + wheel_load / self.suspension_stiffness

    @property
    def wheel_anchor_z(self) -> float:
        """Height of the wheel joint anchor in the body frame (wheel centre at q = 0)."""
        return self.wheel_radius - self.rest_travel

    @property
    def total_mass(self) -> float:
        return self.chassis_mass + 2.0 * self.wheel_mass


def chassis_vertices(params: VacuumParams, segments: int = 32) -> np.ndarray:
    """Vertices of the bevelled chassis: belly disc, bevel ring, top ring (convex hull)."""
    angles = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
    rings = (
        (params.bevel_bottom_radius, params.belly_clearance),
        (params.radius, params.bevel_top_z),
        (params.radius, params.chassis_top_z),
    )
    verts = [
        np.column_stack([r * np.cos(angles), r * np.sin(angles), np.full(segments, z)])
        for r, z in rings
    ]
    return np.concatenate(verts)


def add_vacuum(spec: mujoco.MjSpec, params: VacuumParams, pos: tuple[float, float, float]) -> None:
    """Add the vacuum, its actuators, sensors and the (inactive) brush-jam tether to `spec`."""
    robot_group = names.GROUP_ROBOT
    spec.add_mesh(name="chassis_mesh", uservert=chassis_vertices(params).ravel().tolist())

    body = spec.worldbody.add_body(name=names.ROBOT_BODY, pos=list(pos))
    body.add_freejoint(name=names.ROBOT_FREEJOINT)
    body.explicitinertial = True
    body.mass = params.chassis_mass
    body.ipos = [params.com_x, 0.0, params.com_z]
    height = params.chassis_top_z - params.belly_clearance
    ixx = params.chassis_mass * (3 * params.radius**2 + height**2) / 12.0
    izz = params.chassis_mass * params.radius**2 / 2.0
    body.inertia = [ixx, ixx, izz]

    body.add_geom(
        name=names.CHASSIS_GEOM,
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname="chassis_mesh",
        mass=0.0,
        friction=[params.chassis_friction, 0.005, 0.0001],
        contype=names.COLLIDE_SOLID,
        conaffinity=names.COLLIDE_SOLID,
        group=robot_group,
        rgba=[0.2, 0.22, 0.25, 1.0],
    )
    body.add_geom(
        name=names.CASTER_GEOM,
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[params.caster_radius, 0, 0],
        pos=[params.caster_x, 0.0, params.caster_radius],
        mass=0.0,
        friction=[params.caster_friction, 0.005, 0.0001],
        priority=2,
        contype=names.COLLIDE_SOLID,
        conaffinity=names.COLLIDE_SOLID,
        group=robot_group,
        rgba=[0.6, 0.6, 0.6, 1.0],
    )
    hx, hy, hz = params.brush_half_size
    body.add_geom(
        name=names.BRUSH_GEOM,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[hx, hy, hz],
        pos=[params.brush_center_x, 0.0, params.brush_bottom_z + hz],
        mass=0.0,
        contype=0,
        conaffinity=names.COLLIDE_CABLE,
        # margin == gap: contacts detected within the margin, meant to make no force. A flex
        # contact does not get the gap in mujoco 4.0.1, so the brush presses on a cable lightly
        # (~0.2 N, docs/simulation.md); changing it would change every cable run.
        margin=params.brush_margin,
        gap=params.brush_margin,
        group=robot_group,
        rgba=[0.9, 0.5, 0.1, 0.4],
    )
    body.add_site(name=names.BRUSH_SITE, pos=[params.brush_center_x, 0.0, params.brush_bottom_z])
    body.add_site(name=names.IMU_SITE, pos=[0.0, 0.0, 0.05])
    body.add_site(name=names.LIDAR_SITE, pos=[0.0, 0.0, params.lidar_height])
    # The bumper zone covers the upper front half of the shell: wall hits, not ridges or cables.
    body.add_site(
        name=names.BUMPER_SITE,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[params.radius / 2 + 0.01, params.radius + 0.01, 0.03],
        pos=[params.radius / 2, 0.0, params.chassis_top_z - 0.025],
        group=robot_group,
        rgba=[1, 0, 0, 0],
    )

    lo, hi = params.suspension_range
    for side, sign in zip(names.WHEEL_SIDES, (1.0, -1.0), strict=True):
        wheel = body.add_body(
            name=names.WHEEL_BODY.format(side=side),
            pos=[0.0, sign * params.half_track, params.wheel_anchor_z],
        )
        wheel.add_joint(
            name=names.WHEEL_SLIDE.format(side=side),
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0, 0, 1],
            stiffness=params.suspension_stiffness,
            springref=params.suspension_springref,
            damping=params.suspension_damping,
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            range=[lo, hi],
            armature=0.01,
        )
        wheel.add_joint(
            name=names.WHEEL_HINGE.format(side=side),
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 1, 0],
            damping=0.001,
            armature=0.0005,
        )
        wheel.add_geom(
            name=names.WHEEL_GEOM.format(side=side),
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[params.wheel_radius, params.wheel_width / 2, 0],
            quat=[math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0],
            mass=params.wheel_mass,
            friction=[params.wheel_friction, 0.005, 0.0001],
            priority=2,
            contype=names.COLLIDE_SOLID,
            conaffinity=names.COLLIDE_SOLID,
            group=robot_group,
            rgba=[0.05, 0.05, 0.05, 1.0],
        )
        wheel.add_site(
            name=names.WHEEL_SITE.format(side=side),
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[params.wheel_radius + 0.004, 0, 0],
            group=robot_group,
            rgba=[0, 1, 0, 0],
        )
        motor = spec.add_actuator(
            name=names.WHEEL_MOTOR.format(side=side),
            target=names.WHEEL_HINGE.format(side=side),
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
        )
        max_speed = params.max_wheel_speed / params.wheel_radius
        motor.set_to_velocity(kv=params.wheel_kv)
        motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.ctrlrange = [-max_speed, max_speed]
        motor.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.forcerange = [-params.wheel_torque_limit, params.wheel_torque_limit]

        spec.add_sensor(
            name=names.SENSOR_ENCODER.format(side=side),
            type=mujoco.mjtSensor.mjSENS_JOINTPOS,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
            objname=names.WHEEL_HINGE.format(side=side),
        )
        spec.add_sensor(
            name=names.SENSOR_SUSPENSION.format(side=side),
            type=mujoco.mjtSensor.mjSENS_JOINTPOS,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
            objname=names.WHEEL_SLIDE.format(side=side),
        )
        spec.add_sensor(
            name=names.SENSOR_WHEEL_TOUCH.format(side=side),
            type=mujoco.mjtSensor.mjSENS_TOUCH,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=names.WHEEL_SITE.format(side=side),
        )

    spec.add_sensor(
        name=names.SENSOR_QUAT,
        type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        objname=names.ROBOT_BODY,
    )
    spec.add_sensor(
        name=names.SENSOR_GYRO,
        type=mujoco.mjtSensor.mjSENS_GYRO,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=names.IMU_SITE,
    )
    spec.add_sensor(
        name=names.SENSOR_ACCEL,
        type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=names.IMU_SITE,
    )
    spec.add_sensor(
        name=names.SENSOR_BUMPER,
        type=mujoco.mjtSensor.mjSENS_TOUCH,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=names.BUMPER_SITE,
    )

    # Pre-allocated and inactive: activating it pins the brush point to the world (the second
    # anchor is rewritten to the brush point's world position at the moment of the jam).
    jam = spec.add_equality(
        name=names.JAM_EQUALITY,
        type=mujoco.mjtEq.mjEQ_CONNECT,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1=names.ROBOT_BODY,
        name2="world",
        active=False,
    )
    jam.data[0:3] = [params.brush_center_x, 0.0, params.brush_bottom_z]
