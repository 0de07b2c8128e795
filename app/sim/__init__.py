"""MuJoCo simulation of the robot vacuum: the only package that imports mujoco.

`Simulator` builds a world from a `GridMap`, implements the pipeline's `RobotIO`, and takes
anomalies (`DoorThreshold`, `Cable`, `Flip`) while running. See app/sim/README.md for the model.
"""

from app.sim.anomalies import ActiveAnomaly, AnomalySpec, Cable, DoorThreshold, Flip, StripPlacement
from app.sim.robot import VacuumParams
from app.sim.simulator import TIMESTEP, SimSnapshot, Simulator
from app.sim.world import WallBox

__all__ = [
    "TIMESTEP",
    "ActiveAnomaly",
    "AnomalySpec",
    "Cable",
    "DoorThreshold",
    "Flip",
    "SimSnapshot",
    "Simulator",
    "StripPlacement",
    "VacuumParams",
    "WallBox",
]
