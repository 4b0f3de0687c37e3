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

    _MEMO_SIZE = 8

    def __init__(self, plant: MultibodyPlant):
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._frames = [plant.GetFrameByName(robot_models.ROBOT_FRAMES[name])
                        for name in ROBOT_CIRCLE_NAMES]
        self._tcp = self._frames[0]
        # q bytes -> (TCP pose, point positions): the position reporter and the
        # robot-tracking task evaluate the same reported q once each.
        self._memo: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def _kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q, dtype=float)
        key = q.tobytes()
        hit = self._memo.get(key)
        if hit is None:
            self._plant.SetPositions(self._context, q)
            poses = [f.CalcPoseInWorld(self._context) for f in self._frames]
            X_RT = poses[0]
            hit = (np.concatenate((X_RT.translation(), RollPitchYaw(X_RT.rotation()).vector())),
                   np.array([X.translation() for X in poses]))
            if len(self._memo) >= self._MEMO_SIZE:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = hit
        return hit

    @property
    def num_positions(self) -> int:
        """Number of robot joints."""
        return self._plant.num_positions()

    def tcp_pose(self, q: np.ndarray) -> np.ndarray:
        """[x, y, z, roll, pitch, yaw] of the TCP in R for joint positions q."""
        return self._kinematics(q)[0].copy()

    def point_positions(self, q: np.ndarray) -> np.ndarray:
        """(4, 3) positions of the four robot points in R."""
        return self._kinematics(q)[1].copy()

    def point_velocities(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(4, 3) exact translational velocities of the four points in R."""
        self._plant.SetPositions(self._context, q)
        self._plant.SetVelocities(self._context, v)
        return np.array([f.CalcSpatialVelocityInWorld(self._context).translational()
                         for f in self._frames])
