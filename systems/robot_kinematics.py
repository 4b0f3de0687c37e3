"""Forward kinematics of the testbed robot for the four points of §4."""

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant

import robot_models
from systems.formats import ROBOT_CIRCLE_NAMES


class RobotKinematics:
    """Positions and velocities of the TCP, forearm, elbow and base points.

    Holds its own context of a robot-only plant (pure kinematics; nothing in it
    is simulation state).
    """

    def __init__(self, plant: MultibodyPlant):
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._frames = [
            plant.GetFrameByName(robot_models.ROBOT_FRAMES[name]) for name in ROBOT_CIRCLE_NAMES
        ]
        self._tcp = self._frames[0]

    @property
    def num_positions(self) -> int:
        """Number of robot joints."""
        return self._plant.num_positions()

    def tcp_pose(self, q: np.ndarray) -> np.ndarray:
        """[x, y, z, roll, pitch, yaw] of the TCP in R for joint positions q."""
        self._plant.SetPositions(self._context, q)
        X_RT = self._tcp.CalcPoseInWorld(self._context)
        return np.concatenate((X_RT.translation(), RollPitchYaw(X_RT.rotation()).vector()))

    def point_positions(self, q: np.ndarray) -> np.ndarray:
        """(4, 3) positions of the four robot points in R."""
        self._plant.SetPositions(self._context, q)
        return np.array([f.CalcPoseInWorld(self._context).translation() for f in self._frames])

    def point_velocities(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(4, 3) exact translational velocities of the four points in R."""
        self._plant.SetPositions(self._context, q)
        self._plant.SetVelocities(self._context, v)
        return np.array(
            [f.CalcSpatialVelocityInWorld(self._context).translational() for f in self._frames]
        )
