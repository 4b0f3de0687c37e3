"""Planar rigid transforms in the scan plane."""

import dataclasses as dc
import math

import numpy as np


@dc.dataclass
class Pose2d:
    """A planar rigid transform X_AB: frame B's origin (x, y) in A and its yaw (rad)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def rotation(self) -> np.ndarray:
        """The 2x2 rotation R_AB."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s], [s, c]])

    def translation(self) -> np.ndarray:
        """p_AB, the origin of B in A."""
        return np.array([self.x, self.y])

    def matrix(self) -> np.ndarray:
        """The 3x3 homogeneous matrix."""
        out = np.eye(3)
        out[:2, :2] = self.rotation()
        out[:2, 2] = self.translation()
        return out

    def transform(self, p_B: np.ndarray) -> np.ndarray:
        """Maps points p_B (N, 2) or (2,) measured in B to A."""
        p_B = np.asarray(p_B, dtype=float)
        return p_B @ self.rotation().T + self.translation()

    def rotate(self, v_B: np.ndarray) -> np.ndarray:
        """Maps free vectors (velocities) v_B (N, 2) or (2,) to A."""
        return np.asarray(v_B, dtype=float) @ self.rotation().T

    def inverse(self) -> "Pose2d":
        """X_BA."""
        R = self.rotation()
        p = -R.T @ self.translation()
        return Pose2d(float(p[0]), float(p[1]), -self.yaw)

    def compose(self, X_BC: "Pose2d") -> "Pose2d":
        """X_AC = X_AB * X_BC."""
        p = self.transform(X_BC.translation())
        yaw = math.atan2(math.sin(self.yaw + X_BC.yaw), math.cos(self.yaw + X_BC.yaw))
        return Pose2d(float(p[0]), float(p[1]), yaw)
