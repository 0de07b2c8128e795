"""MuJoCo simulation of the robot vacuum: the only package that imports mujoco.

`Simulator` builds a world from a `GridMap`, implements the pipeline's `RobotIO`, and takes
anomalies (`DoorThreshold`, `Cable`, `Flip`) while running. docs/simulation.md describes the model.
"""

from app.anomalies.cable import Cable
from app.anomalies.doorway import DoorThreshold, StripPlacement
from app.anomalies.flip import Flip
from app.sim.anomalies import ActiveAnomaly, AnomalySpec
from app.sim.robot import VacuumParams
from app.sim.sensors import FloorRangerConfig
from app.sim.simulator import TIMESTEP, SimSnapshot, Simulator
from app.sim.world import WallBox

__all__ = [
    "TIMESTEP",
    "ActiveAnomaly",
    "AnomalySpec",
    "Cable",
    "DoorThreshold",
    "Flip",
    "FloorRangerConfig",
    "SimSnapshot",
    "Simulator",
    "StripPlacement",
    "VacuumParams",
    "WallBox",
]
