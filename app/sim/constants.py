"""MuJoCo names and collision bits of the vacuum world.

Every name the simulator looks up lives here, so the model builders and the accessors can never
disagree about a spelling. Ids are resolved from these names once per compile (see `Simulator`).
"""

from __future__ import annotations

# Bodies, joints, geoms and sites of the vacuum.
ROBOT_BODY = "vacuum"
ROBOT_FREEJOINT = "vacuum_root"
CHASSIS_GEOM = "chassis"
CASTER_GEOM = "caster"
BRUSH_GEOM = "brush"
BRUSH_SITE = "brush_point"
IMU_SITE = "imu"
LIDAR_SITE = "lidar"
BUMPER_SITE = "bumper_zone"
WHEEL_SIDES = ("left", "right")
WHEEL_BODY = "wheel_{side}"
WHEEL_GEOM = "wheel_{side}_tyre"
WHEEL_HINGE = "wheel_{side}_spin"
WHEEL_SLIDE = "wheel_{side}_suspension"
WHEEL_SITE = "wheel_{side}_contact_zone"
WHEEL_MOTOR = "wheel_{side}_motor"

# Sensors.
SENSOR_QUAT = "orientation"
SENSOR_GYRO = "gyro"
SENSOR_ACCEL = "accelerometer"
SENSOR_BUMPER = "bumper"
SENSOR_ENCODER = "wheel_{side}_encoder"
SENSOR_SUSPENSION = "wheel_{side}_travel"
SENSOR_WHEEL_TOUCH = "wheel_{side}_touch"

# The pre-allocated tether that models a jammed brush (robot to world at the brush point).
JAM_EQUALITY = "brush_jam"

# World.
FLOOR_GEOM = "floor"
FLOOR_TILE_PREFIX = "floor_tile_"
"""The floor as boxes around the holes of cliffs (see `app.sim.world.lay_floor`)."""
PIT_PREFIX = "pit_"
"""The floor of a hole, below the floor."""
WALL_BODY = "walls"
WALL_GEOM = "wall_{index}"
DOCK_GEOM = "dock_pad"

# Anomaly bodies are named from their id so each one can be found and deleted again.
ANOMALY_PREFIX = "anomaly{id}_"
THRESHOLD_BODY = "anomaly{id}_threshold"
BOX_BODY = "anomaly{id}_box"
PATCH_BODY = "anomaly{id}_slippery_patch"
RUG_BODY = "anomaly{id}_rug"
FLIP_NAME = "flip"

# Geom groups: the range sensors see only the world groups, never the robot's own geoms.
GROUP_WORLD = 0
GROUP_ANOMALY = 1
GROUP_DECOR = 2
GROUP_ROBOT = 3
LIDAR_GEOMGROUP = (1, 1, 0, 0, 0, 0)
# The floor-ranging array looks at the floor itself (group 2, with the dock decal).
FLOOR_SCAN_GEOMGROUP = (1, 1, 1, 0, 0, 0)

# Collision bits. Ordinary solids collide through bit 1; the cable also carries bit 4 so the
# sensor-only brush (contype 0, conaffinity 4) meets the cable and nothing else.
COLLIDE_SOLID = 1
COLLIDE_CABLE = 4
