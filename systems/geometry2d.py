"""Planar rigid transforms, rigid fits and ICP in the scan plane."""

import dataclasses as dc
import math

import numpy as np
from scipy.spatial import cKDTree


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


def wrap_angle(angle: float) -> float:
    """The angle wrapped to (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def fit_rigid_2d(P, Q, weights=None) -> Pose2d:
    """The least-squares rigid transform X (no scale) with Q_i ~ X.transform(P_i).

    Umeyama (1991) in the plane. With centred points p_i, q_i and
    H = sum_i w_i p_i q_i^T, the cost sum w |q - R p|^2 is minimised by
    maximising tr(R H) = cos(th) (H00 + H11) + sin(th) (H01 - H10), i.e.
    th = atan2(H01 - H10, H00 + H11); then t = q_bar - R p_bar.

    If P is measured in frame B and Q in frame A, the result is X_AB.
    Raises ValueError for mismatched shapes, bad weights, or when the points
    do not fix a rotation (fewer than 2 distinct points).
    """
    P = np.asarray(P, dtype=float).reshape(-1, 2)
    Q = np.asarray(Q, dtype=float).reshape(-1, 2)
    if P.shape != Q.shape:
        raise ValueError(f"P {P.shape} and Q {Q.shape} differ in shape")
    if weights is None:
        w = np.ones(P.shape[0])
    else:
        w = np.asarray(weights, dtype=float).ravel()
        if w.shape[0] != P.shape[0] or np.any(~np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights must be finite, >= 0 and one per point")
    if P.shape[0] < 2 or w.sum() <= 0.0:
        raise ValueError("fit_rigid_2d needs at least 2 weighted points")
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(Q))):
        raise ValueError("fit_rigid_2d got non-finite points")
    w = w / w.sum()
    p_bar = w @ P
    q_bar = w @ Q
    Pc = P - p_bar
    Qc = Q - q_bar
    H = (Pc * w[:, None]).T @ Qc
    scale = math.sqrt(float(np.sum(w * np.einsum("ij,ij->i", Pc, Pc))))
    if scale < 1e-12:
        raise ValueError("fit_rigid_2d: the points coincide, the rotation is undetermined")
    yaw = math.atan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1])
    c, s = math.cos(yaw), math.sin(yaw)
    t = q_bar - np.array([[c, -s], [s, c]]) @ p_bar
    return Pose2d(float(t[0]), float(t[1]), yaw)


def _target_normals(target: np.ndarray, tree: cKDTree, k: int = 6) -> np.ndarray:
    """Unit normals of the target points from the PCA of their k neighbours."""
    k = min(k, target.shape[0])
    _, idx = tree.query(target, k=k)
    neighbours = target[idx.reshape(target.shape[0], -1)]
    centred = neighbours - neighbours.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred)
    _, vectors = np.linalg.eigh(cov)
    return vectors[:, :, 0]  # the eigenvector of the smallest eigenvalue


def _point_to_line_step(moved: np.ndarray, matched: np.ndarray, normals: np.ndarray) -> Pose2d:
    """The small motion minimising sum (n . (R p + t - q))^2, linearised in yaw."""
    lever = normals[:, 1] * moved[:, 0] - normals[:, 0] * moved[:, 1]  # n . (J p)
    A = np.column_stack((normals, lever))
    b = -np.einsum("ij,ij->i", normals, moved - matched)
    # A tiny ridge keeps directions the lines do not constrain from drifting.
    step = np.linalg.solve(A.T @ A + 1e-9 * np.eye(3), A.T @ b)
    # Apply as a rotation about the origin followed by the translation.
    return Pose2d(float(step[0]), float(step[1]), float(step[2]))


def icp_2d(
    source_points,
    target_points,
    initial: Pose2d | None = None,
    max_iterations: int = 50,
    max_correspondence_distance: float = 0.1,
    *,
    trim_fraction: float = 1.0,
    tolerance: float = 1e-9,
    target_tree: cKDTree | None = None,
    method: str = "point_to_point",
) -> tuple[Pose2d, float, int]:
    """ICP: the X with target ~ X.transform(source).

    Each iteration pairs every transformed source point with its nearest
    target point (scipy cKDTree), keeps pairs closer than
    max_correspondence_distance (outlier threshold), then, if trim_fraction
    < 1, only that fraction of the closest pairs (trimmed ICP), and updates X
    by fit_rigid_2d on the pairs ("point_to_point") or by a linearised
    point-to-line step using target normals from local PCA
    ("point_to_line", which converges faster on walls and does not stall
    where sampled lines slide along each other). It stops after
    max_iterations or when the update moves less than tolerance (m, rad).

    Returns (X, rms_residual, n_inliers): the point-to-point distances of
    the kept pairs at the final X; (X, inf, n) if fewer than 2 pairs remain.
    """
    source = np.asarray(source_points, dtype=float).reshape(-1, 2)
    target = np.asarray(target_points, dtype=float).reshape(-1, 2)
    if not 0.0 < trim_fraction <= 1.0:
        raise ValueError(f"trim_fraction={trim_fraction} must be in (0, 1]")
    if max_correspondence_distance <= 0.0:
        raise ValueError("max_correspondence_distance must be > 0")
    if method not in ("point_to_point", "point_to_line"):
        raise ValueError(f"unknown ICP method {method!r}")
    X = Pose2d() if initial is None else Pose2d(initial.x, initial.y, initial.yaw)
    if source.shape[0] == 0 or target.shape[0] == 0:
        return X, math.inf, 0
    tree = cKDTree(target) if target_tree is None else target_tree
    normals = _target_normals(target, tree) if method == "point_to_line" else None

    def pairs(X):
        moved = X.transform(source)
        d, idx = tree.query(moved, distance_upper_bound=max_correspondence_distance)
        keep = np.flatnonzero(np.isfinite(d))
        if trim_fraction < 1.0 and keep.size:
            count = max(2, math.ceil(trim_fraction * keep.size))
            keep = keep[np.argsort(d[keep], kind="stable")[:count]]
        return moved, d, idx, keep

    for _ in range(max_iterations):
        moved, _, idx, keep = pairs(X)
        if keep.size < (3 if normals is not None else 2):
            break
        try:
            if normals is None:
                step = fit_rigid_2d(moved[keep], target[idx[keep]])
            else:
                step = _point_to_line_step(moved[keep], target[idx[keep]], normals[idx[keep]])
        except (ValueError, np.linalg.LinAlgError):
            break
        X = step.compose(X)
        if math.hypot(step.x, step.y) < tolerance and abs(step.yaw) < tolerance:
            break
    _, d, _, keep = pairs(X)
    if keep.size < 2:
        return X, math.inf, int(keep.size)
    return X, float(np.sqrt(np.mean(d[keep] ** 2))), int(keep.size)


def scan_to_points(ranges, angles, X_WS: Pose2d) -> np.ndarray:
    """The (K, 2) points p_WQ of the finite ranges (inf and NaN dropped)."""
    ranges = np.asarray(ranges, dtype=float).ravel()
    angles = np.asarray(angles, dtype=float).ravel()
    if ranges.shape != angles.shape:
        raise ValueError(f"{ranges.size} ranges but {angles.size} angles")
    ok = np.isfinite(ranges)
    p_SQ = np.column_stack((ranges[ok] * np.cos(angles[ok]), ranges[ok] * np.sin(angles[ok])))
    return X_WS.transform(p_SQ).reshape(-1, 2)


def fit_circle(
    points, radius: float | None = None, initial_center=None, max_iterations: int = 30
) -> tuple[np.ndarray, float, float]:
    """Fits a circle to (K, 2) points by Gauss-Newton on |p - c| - r.

    With radius given only the centre is estimated (K >= 2), which is the
    unbiased way to locate a pole of known size from a partial arc. The
    initial centre defaults to the algebraic (Kasa) fit when K >= 3, else to
    the centroid; with a known radius and a one-sided arc, pass an initial
    centre on the far side of the arc from the sensor to pick the right one of
    the two solutions.

    Returns (center (2,), radius, rms_residual).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    need = 2 if radius is not None else 3
    if points.shape[0] < need:
        raise ValueError(f"fit_circle needs at least {need} points, got {points.shape[0]}")
    if initial_center is not None:
        center = np.asarray(initial_center, dtype=float).reshape(2).copy()
    elif points.shape[0] >= 3:
        A = np.column_stack((2.0 * points, np.ones(points.shape[0])))
        b = np.einsum("ij,ij->i", points, points)
        sol, *_ = np.linalg.lstsq(A, b, rcond=None)
        center = sol[:2]
        if not np.all(np.isfinite(center)):
            center = points.mean(axis=0)
    else:
        center = points.mean(axis=0)
    r = (
        float(radius)
        if radius is not None
        else float(np.mean(np.linalg.norm(points - center, axis=1)))
    )
    for _ in range(max_iterations):
        diff = center - points
        dist = np.linalg.norm(diff, axis=1)
        dist = np.maximum(dist, 1e-12)
        residual = dist - r
        J = diff / dist[:, None]
        if radius is None:
            J = np.column_stack((J, -np.ones(points.shape[0])))
        step, *_ = np.linalg.lstsq(J, -residual, rcond=None)
        center = center + step[:2]
        if radius is None:
            r = float(r + step[2])
        if np.linalg.norm(step) < 1e-12:
            break
    residual = np.linalg.norm(points - center, axis=1) - r
    return center, float(abs(r)), float(np.sqrt(np.mean(residual**2)))
