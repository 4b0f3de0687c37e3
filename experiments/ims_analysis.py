"""Independent Measurement System (IMS) analysis (NISTIR 7851 Appendix C).

1. Time bases: each device stamps its samples from its own unknown epoch. ``epoch_offset`` is the
   mean difference between the receiving computer's NTP time and the device stamp (App. C).
   ``align`` applies it, and ``resample`` / ``common_timebase`` give the one-to-one correspondence
   by linear interpolation. A sample is never invented across a dropout: it is NaN outside the source
   span and across gaps longer than ``max_gap``.
2. Registration:
   * ``calibrate_robot_world_hand_eye`` solves AX = ZB. A_i is the robot base→TCP pose, B_i the
     IMS→target pose, X = TCP→target and Z = base→IMS (all 4×4 homogeneous). The default method is
     Shah (2013, "Solving the robot-world/hand-eye calibration problem using the Kronecker product",
     ASME J. Mechanisms Robotics 5(3)). From R_A R_X = R_Z R_B, stacked
     ``[(R_B ⊗ R_A), -I_9] [vec R_X; vec R_Z] = 0`` gives the null vector by SVD. It is scaled so
     that det R_X = 1 and each block is projected onto SO(3) by SVD. The translations then follow
     from the linear least-squares system ``R_A t_X - t_Z = R_Z t_B - t_A``.
   * ``method="li"`` is the Li–Wang–Wu (2010, the report's ref. [10]) Kronecker formulation. It
     solves vec R_X, vec R_Z, t_X and t_Z together in one linear least-squares problem, where the
     translation rows fix the scale. It then projects onto SO(3) and re-solves the translations. Their
     dual-quaternion variant is not implemented.
   * ``fit_rigid_transform`` is the Umeyama/Kabsch least-squares rigid fit (2D or 3D, no scale).
   * ``manual_overlay_transform`` builds the hand-entered overlay from x, y, z, roll, pitch, yaw.

   The App. C robot path kept a fixed height and fixed orientation. With every R_A equal, AX = ZB is
   rank-deficient: R_X and R_Z are not separately observable, and only R_A t_X - t_Z is. The hand-eye
   solver reports this (``HandEyeResult.rank_deficient``) and raises if it is exact. For such data,
   register the matched TCP and target tracks with ``fit_rigid_transform``. The constant TCP→target
   offset is then absorbed in the translation. ``register_tracks`` does this.
3. ``registration_residuals``: mean, max and RMS point distance (m).
4. ``plot_overhead_xy``: a Fig. 16-style overhead plot on a 0.5 m grid. The colours follow the text
   of App. C: green = robot, red = IMS raw, cyan = hand-eye, purple = manual overlay. The printed
   Fig. 16 caption swaps cyan and purple.
5. ``simulate_ims_robot_logs``: synthetic robot (~53 Hz) and IMS (100 Hz) logs on different unknown
   epochs, following the App. C setup. ``detect_target_swaps`` repairs label swaps between two
   targets by continuity.

Units: SI (m, s, rad).
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import math
from pathlib import Path
from typing import Any
import warnings

import numpy as np

# ---------------------------------------------------------------------------------------------
# 1. Time bases
# ---------------------------------------------------------------------------------------------


def epoch_offset(device_stamps: Any, receive_times: Any) -> float:
    """Mean of ``receive_time - device_stamp`` (s), ignoring non-finite pairs.

    Adding the result to a device stamp puts it on the receiver's (NTP) epoch. Any constant transport
    latency is included in the offset, and only its jitter averages out.
    """
    a = np.asarray(device_stamps, dtype=float).ravel()
    b = np.asarray(receive_times, dtype=float).ravel()
    if a.shape != b.shape:
        raise ValueError("device_stamps and receive_times differ in length")
    diff = b - a
    diff = diff[np.isfinite(diff)]
    if diff.size == 0:
        raise ValueError("no finite stamp pairs")
    # Subtract a reference first so that large NTP values (~1.3e9 s) keep their precision.
    ref = diff[0]
    return float(ref + np.mean(diff - ref))


def align(stamps: Any, offset: float) -> np.ndarray:
    """Device stamps converted to the common epoch."""
    return np.asarray(stamps, dtype=float) + offset


def resample(t_src: Any, values: Any, t_dst: Any, max_gap: float | None = None) -> np.ndarray:
    """Linear interpolation of ``values(t_src)`` at ``t_dst``, without bridging dropouts.

    Args:
      t_src: source times (s), strictly increasing once non-finite rows are dropped.
      values: (N,) or (N, k). A row with any NaN is a dropout and is removed before interpolating.
      t_dst: query times (s).
      max_gap: a query falling between two valid source samples more than ``max_gap`` apart is NaN.
        The default (None) is 2.5 × the median source sample period. Use ``math.inf`` to bridge
        every gap.

    Queries outside ``[first valid, last valid]`` source time are NaN (no extrapolation).
    """
    ts = np.asarray(t_src, dtype=float).ravel()
    vals = np.asarray(values, dtype=float)
    squeeze = vals.ndim == 1
    vals = vals.reshape(ts.size, -1)
    td = np.asarray(t_dst, dtype=float)
    shape = td.shape
    td = td.ravel()
    ok = np.isfinite(ts) & np.all(np.isfinite(vals), axis=1)
    if max_gap is None:
        dts = np.diff(ts[np.isfinite(ts)])
        dts = dts[dts > 0]
        max_gap = 2.5 * float(np.median(dts)) if dts.size else math.inf
    ts, vals = ts[ok], vals[ok]
    out = np.full((td.size, vals.shape[1]), np.nan)
    if ts.size == 0:
        return out.reshape((*shape,) if squeeze else (*shape, -1))
    if np.any(np.diff(ts) <= 0):
        raise ValueError("t_src must be strictly increasing")
    if ts.size == 1:
        hit = td == ts[0]
        out[hit] = vals[0]
    else:
        inside = np.isfinite(td) & (td >= ts[0]) & (td <= ts[-1])
        q = td[inside]
        hi = np.clip(np.searchsorted(ts, q, side="right"), 1, ts.size - 1)
        lo = hi - 1
        w = (q - ts[lo]) / (ts[hi] - ts[lo])
        res = vals[lo] * (1.0 - w)[:, None] + vals[hi] * w[:, None]
        # Exact hits on a sample are always valid; otherwise the bracketing gap must be short.
        exact = (q == ts[lo]) | (q == ts[hi])
        bad = ((ts[hi] - ts[lo]) > max_gap) & ~exact
        res[bad] = np.nan
        out[inside] = res
    return out.reshape(shape) if squeeze else out.reshape((*shape, vals.shape[1]))


def common_timebase(t_a: Any, t_b: Any, rate: float) -> np.ndarray:
    """Uniform times at ``rate`` (Hz) over the overlap of two (aligned) time series; empty if none."""
    if not rate > 0:
        raise ValueError("rate must be positive")
    a = np.asarray(t_a, dtype=float)
    b = np.asarray(t_b, dtype=float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size == 0 or b.size == 0:
        return np.zeros(0)
    t0 = max(a.min(), b.min())
    t1 = min(a.max(), b.max())
    if t1 < t0:
        return np.zeros(0)
    n = math.floor((t1 - t0) * rate + 1e-9) + 1
    return t0 + np.arange(n) / rate


# ---------------------------------------------------------------------------------------------
# 2. Transforms and calibration
# ---------------------------------------------------------------------------------------------


def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): fixed-axis X-Y-Z roll-pitch-yaw (the ROS/URDF convention)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def homogeneous(R: Any, p: Any) -> np.ndarray:
    R = np.asarray(R, dtype=float)
    p = np.asarray(p, dtype=float).ravel()
    d = R.shape[0]
    T = np.eye(d + 1)
    T[:d, :d] = R
    T[:d, d] = p
    return T


def invert_transform(T: Any) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    d = T.shape[0] - 1
    R, p = T[:d, :d], T[:d, d]
    return homogeneous(R.T, -R.T @ p)


def apply_transform(T: Any, points: Any) -> np.ndarray:
    """Maps points (N, d) or (d,) by the (d+1)×(d+1) homogeneous T; NaN rows stay NaN."""
    T = np.asarray(T, dtype=float)
    P = np.asarray(points, dtype=float)
    d = T.shape[0] - 1
    return P @ T[:d, :d].T + T[:d, d]


def manual_overlay_transform(
    x: float, y: float, z: float, roll: float, pitch: float, yaw: float
) -> np.ndarray:
    """The 4×4 manual-overlay transform (IMS→robot base) from config values (m, rad)."""
    return homogeneous(rotation_rpy(roll, pitch, yaw), [x, y, z])


def project_to_rotation(M: Any) -> np.ndarray:
    """The nearest rotation (Frobenius norm) to M: U diag(1, ..., det(UVᵀ)) Vᵀ."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=float))
    D = np.eye(U.shape[0])
    D[-1, -1] = np.sign(np.linalg.det(U @ Vt)) or 1.0
    return U @ D @ Vt


def rotation_angle(R: Any) -> float:
    """Angle (rad) of a 3×3 rotation."""
    c = (np.trace(np.asarray(R, dtype=float)) - 1.0) / 2.0
    return float(math.acos(max(-1.0, min(1.0, c))))


def fit_rigid_transform(P: Any, Q: Any) -> np.ndarray:
    """Least-squares rigid transform T with ``Q ≈ R P + t`` (Umeyama 1991 without scale; Kabsch).

    P and Q are (N, d) with d = 2 or 3 and rows matched. Rows with NaN in either are ignored. Returns
    the (d+1)×(d+1) homogeneous matrix. At least d non-degenerate points are needed.
    """
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if P.shape != Q.shape or P.ndim != 2 or P.shape[1] not in (2, 3):
        raise ValueError(f"P and Q must both be (N, 2) or (N, 3); got {P.shape}, {Q.shape}")
    ok = np.all(np.isfinite(P), axis=1) & np.all(np.isfinite(Q), axis=1)
    P, Q = P[ok], Q[ok]
    d = P.shape[1]
    if P.shape[0] < d:
        raise ValueError(f"need at least {d} finite point pairs, got {P.shape[0]}")
    mp, mq = P.mean(axis=0), Q.mean(axis=0)
    H = (Q - mq).T @ (P - mp) / P.shape[0]  # cross-covariance Σ_qp
    U, _, Vt = np.linalg.svd(H)
    S = np.eye(d)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[-1, -1] = -1.0
    R = U @ S @ Vt
    return homogeneous(R, mq - R @ mp)


@dc.dataclass(frozen=True)
class HandEyeResult:
    """The solution of AX = ZB."""

    X: np.ndarray  # TCP -> target (4×4)
    Z: np.ndarray  # robot base -> IMS (4×4)
    method: str
    n_poses: int
    rotation_singular_values: np.ndarray  # of the stacked rotation system, ascending
    rank_deficient: bool  # the rotation null space is (numerically) more than 1-D
    rotation_residual_deg: float  # RMS angle of (A X)⁻¹ (Z B)
    translation_residual_m: float  # RMS translation of (A X)⁻¹ (Z B)


def _rotation_system(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Rows ``[(R_B ⊗ R_A), -I_9]`` (column-major vec): R_A R_X R_Bᵀ = R_Z."""
    rows = []
    for Ai, Bi in zip(A, B, strict=True):
        rows.append(np.hstack([np.kron(Bi[:3, :3], Ai[:3, :3]), -np.eye(9)]))
    return np.vstack(rows)


def _vec_to_mat(v: np.ndarray) -> np.ndarray:
    return v.reshape(3, 3, order="F")


def _solve_translations(
    A: np.ndarray, B: np.ndarray, RX: np.ndarray, RZ: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    # R_A t_X + t_A = R_Z t_B + t_Z  ->  [R_A, -I] [t_X; t_Z] = R_Z t_B - t_A
    M = np.vstack([np.hstack([Ai[:3, :3], -np.eye(3)]) for Ai in A])
    rhs = np.concatenate([RZ @ Bi[:3, 3] - Ai[:3, 3] for Ai, Bi in zip(A, B, strict=True)])
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    return sol[:3], sol[3:]


def calibrate_robot_world_hand_eye(
    A: Any, B: Any, *, method: str = "shah", rank_tol: float = 1e-6
) -> HandEyeResult:
    """Solves A_i X = Z B_i for X (TCP→target) and Z (base→IMS).

    Args:
      A: (N, 4, 4) robot base→TCP poses.
      B: (N, 4, 4) IMS→target poses, at the same instants.
      method: "shah" (default, closed-form Kronecker rotation, then least-squares translations) or
        "li" (Li–Wang–Wu joint Kronecker least squares, then projection and translation re-solve).
      rank_tol: the rotation problem counts as rank-deficient when the second-smallest singular value
        of the stacked system, relative to the largest, is below this. It raises when that ratio is
        below 1e-12 (an exact degeneracy, e.g. every R_A equal) and warns otherwise.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.shape != B.shape or A.ndim != 3 or A.shape[1:] != (4, 4):
        raise ValueError(f"A and B must be (N, 4, 4); got {A.shape}, {B.shape}")
    ok = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(B), axis=(1, 2))
    A, B = A[ok], B[ok]
    n = A.shape[0]
    if n < 3:
        raise ValueError(f"need at least 3 finite pose pairs with distinct rotations, got {n}")
    K = _rotation_system(A, B)
    _, sv, Vt = np.linalg.svd(K, full_matrices=False)
    sv_asc = sv[::-1]
    ratio = sv_asc[1] / sv_asc[-1] if sv_asc[-1] > 0 else 0.0
    rank_def = bool(ratio < rank_tol)
    if ratio < 1e-12:
        raise ValueError(
            "AX = ZB rotation system is rank-deficient (e.g. every robot pose has the same "
            "orientation, as on the App. C path); use fit_rigid_transform on matched positions"
        )
    if rank_def:
        warnings.warn("AX = ZB is poorly conditioned; rotations may be unreliable", stacklevel=2)

    if method == "shah":
        v = Vt[-1]
        VX, VZ = _vec_to_mat(v[:9]), _vec_to_mat(v[9:])
        det = np.linalg.det(VX)
        alpha = math.copysign(abs(det) ** (-1.0 / 3.0), det)
        RX = project_to_rotation(alpha * VX)
        RZ = project_to_rotation(alpha * VZ)
        tX, tZ = _solve_translations(A, B, RX, RZ)
    elif method == "li":
        # Unknowns: vec R_X (9), vec R_Z (9), t_X (3), t_Z (3).
        I3 = np.eye(3)
        rows, rhs = [], []
        for Ai, Bi in zip(A, B, strict=True):
            RA, tA = Ai[:3, :3], Ai[:3, 3]
            RB, tB = Bi[:3, :3], Bi[:3, 3]
            # R_A R_X - R_Z R_B = 0
            rows.append(np.hstack([np.kron(I3, RA), -np.kron(RB.T, I3), np.zeros((9, 6))]))
            rhs.append(np.zeros(9))
            # R_A t_X - R_Z t_B - t_Z = -t_A
            rows.append(np.hstack([np.zeros((3, 9)), -np.kron(tB[None, :], I3), RA, -I3]))
            rhs.append(-tA)
        sol, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
        RX = project_to_rotation(_vec_to_mat(sol[:9]))
        RZ = project_to_rotation(_vec_to_mat(sol[9:18]))
        tX, tZ = _solve_translations(A, B, RX, RZ)
    else:
        raise ValueError(f"method must be 'shah' or 'li', got {method!r}")

    X = homogeneous(RX, tX)
    Z = homogeneous(RZ, tZ)
    ang, tr = [], []
    for Ai, Bi in zip(A, B, strict=True):
        E = invert_transform(Ai @ X) @ (Z @ Bi)
        ang.append(rotation_angle(E[:3, :3]))
        tr.append(float(np.linalg.norm(E[:3, 3])))
    return HandEyeResult(
        X=X,
        Z=Z,
        method=method,
        n_poses=n,
        rotation_singular_values=sv_asc,
        rank_deficient=rank_def,
        rotation_residual_deg=math.degrees(float(np.sqrt(np.mean(np.square(ang))))),
        translation_residual_m=float(np.sqrt(np.mean(np.square(tr)))),
    )


# ---------------------------------------------------------------------------------------------
# 3. Residuals
# ---------------------------------------------------------------------------------------------


@dc.dataclass(frozen=True)
class Residuals:
    mean: float  # m
    max: float  # m
    rms: float  # m
    n: int  # matched finite pairs

    def as_dict(self) -> dict[str, Any]:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in dc.asdict(self).items()}  # fmt: skip


def registration_residuals(robot_points: Any, ims_points_in_robot_frame: Any) -> Residuals:
    """Euclidean distances between matched rows (N, d); rows with NaN are skipped."""
    P = np.asarray(robot_points, dtype=float)
    Q = np.asarray(ims_points_in_robot_frame, dtype=float)
    if P.shape != Q.shape:
        raise ValueError(f"shape mismatch {P.shape} vs {Q.shape}")
    P = P.reshape(P.shape[0], -1) if P.ndim > 1 else P[:, None]
    Q = Q.reshape(P.shape)
    e = np.linalg.norm(P - Q, axis=1)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return Residuals(math.nan, math.nan, math.nan, 0)
    return Residuals(float(e.mean()), float(e.max()), float(np.sqrt(np.mean(e**2))), int(e.size))


# ---------------------------------------------------------------------------------------------
# 4. Plot
# ---------------------------------------------------------------------------------------------

FIG16_COLOURS = {
    "robot": "green",
    "ims_raw": "red",
    "hand_eye": "cyan",
    "manual": "purple",
}


def plot_overhead_xy(
    path: str | Path,
    robot_xy: Any,
    ims_raw_xy: Any | None = None,
    ims_hand_eye_xy: Any | None = None,
    ims_manual_xy: Any | None = None,
    *,
    title: str = "Overhead XY (0.5 m grid)",
    grid: float = 0.5,
) -> Path:
    """Fig. 16-style overhead plot on a ``grid``-metre grid, saved as PNG. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MultipleLocator

    series = [
        ("robot", robot_xy, "robot"),
        ("ims_raw", ims_raw_xy, "IMS original"),
        ("hand_eye", ims_hand_eye_xy, "IMS → robot (hand-eye)"),
        ("manual", ims_manual_xy, "IMS → robot (manual overlay)"),
    ]
    fig, ax = plt.subplots(figsize=(7, 7))
    for key, xy, label in series:
        if xy is None:
            continue
        xy = np.asarray(xy, dtype=float)
        lw = 3.0 if key == "robot" else 1.0  # drawn first and wide so the overlays don't hide it
        ax.plot(xy[:, 0], xy[:, 1], "-", color=FIG16_COLOURS[key], lw=lw, label=label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.xaxis.set_major_locator(MultipleLocator(grid))
    ax.yaxis.set_major_locator(MultipleLocator(grid))
    ax.grid(True, alpha=0.5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------
# 5. Synthetic logs and target swaps
# ---------------------------------------------------------------------------------------------


def box_zigzag_path(
    width: float = 2.0,
    depth: float = 1.5,
    n_zig: int = 4,
    zig_amplitude: float = 0.3,
    origin: tuple[float, float] = (0.5, -0.75),
) -> np.ndarray:
    """Closed XY waypoint polygon: a box whose last side is a zigzag (App. C robot program)."""
    x0, y0 = origin
    pts = [(x0, y0), (x0 + width, y0), (x0 + width, y0 + depth), (x0, y0 + depth)]
    # Zigzag down the x = x0 side, back to the start.
    for k in range(1, 2 * n_zig):
        y = y0 + depth - k * depth / (2 * n_zig)
        x = x0 + (zig_amplitude if k % 2 else 0.0)
        pts.append((x, y))
    pts.append((x0, y0))
    return np.asarray(pts, dtype=float)


def _path_positions(waypoints: np.ndarray, speed: float, t: np.ndarray) -> np.ndarray:
    seg = np.diff(waypoints, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    s = np.mod(speed * t, cum[-1])
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(lengths) - 1)
    w = (s - cum[k]) / lengths[k]
    return waypoints[k] + w[:, None] * seg[k]


@dc.dataclass
class SimulatedLogs:
    """Synthetic App. C logs. Device stamps are on unknown epochs, and receive times are on NTP."""

    robot_stamp: np.ndarray  # (Nr,) robot device clock (s)
    robot_receive: np.ndarray  # (Nr,) NTP receive time (s)
    robot_pose: np.ndarray  # (Nr, 4, 4) base->TCP as reported (noisy)
    ims_stamp: np.ndarray  # (Ni,) IMS device clock (s)
    ims_receive: np.ndarray  # (Ni,) NTP receive time (s)
    ims_target: np.ndarray  # (Ni, 3) robot target position in IMS frame (NaN = dropout)
    ims_target_pose: np.ndarray  # (Ni, 4, 4) IMS->robot target (NaN = dropout)
    ims_other: np.ndarray  # (Ni, 3) second (mannequin) target in IMS frame
    swapped: np.ndarray  # (Ni,) bool, samples where the two targets' labels were exchanged
    dropout: np.ndarray  # (Ni,) bool, robot-target dropouts
    X_true: np.ndarray  # TCP -> target
    Z_true: np.ndarray  # base -> IMS
    robot_epoch: float  # NTP time at robot stamp 0
    ims_epoch: float  # NTP time at IMS stamp 0
    truth_time: np.ndarray  # (Ni,) NTP time of each IMS sample (noise-free)
    truth_target_base: np.ndarray  # (Ni, 3) true target position in the robot base frame

    @property
    def robot_tcp(self) -> np.ndarray:
        return self.robot_pose[:, :3, 3]

    @property
    def robot_target_base(self) -> np.ndarray:
        """Target position in the base frame, computed from the robot log with the true X."""
        return (self.robot_pose @ self.X_true)[:, :3, 3]


def simulate_ims_robot_logs(
    *,
    seed: int = 0,
    robot_rate: float = 53.0,
    ims_rate: float = 100.0,
    robot_duration: float = 38.3,
    ims_duration: float = 53.9,
    ims_lead: float = 8.0,
    speed: float = 0.5,
    height: float = 1.0,
    robot_noise: float = 0.0005,
    ims_noise: float = 0.002,
    ims_rot_noise_deg: float = 0.1,
    latency: float = 0.004,
    latency_jitter: float = 0.002,
    n_dropouts: int = 3,
    dropout_duration: tuple[float, float] = (0.2, 1.0),
    swap_interval: tuple[float, float] | None = None,
    orientation_spread_deg: float = 0.0,
    X: Any | None = None,
    Z: Any | None = None,
    mannequin_xy: tuple[float, float] = (1.5, 1.5),
) -> SimulatedLogs:
    """Synthetic robot and IMS logs for the App. C setup.

    The robot carries a target around a box with a zigzag side at a fixed height, at ``speed``
    (0.5 m/s in App. C). The robot logs at ``robot_rate`` for ``robot_duration``. The IMS logs at
    ``ims_rate`` for ``ims_duration``, starting ``ims_lead`` seconds earlier. Each device stamps from
    its own power-on epoch, and the receiver stamps arrivals in NTP time with a latency and jitter.
    The IMS drops the target in ``n_dropouts`` random intervals. With ``swap_interval=(t0, t1)``
    (seconds after the robot log starts), the IMS reports the mannequin target as the robot's and vice
    versa. ``orientation_spread_deg > 0`` adds a smooth wrist rotation, which makes AX = ZB solvable.
    The App. C program had none.
    """
    rng = np.random.default_rng(seed)
    if X is None:
        X = homogeneous(rotation_rpy(0.05, -0.03, 0.4), [0.02, -0.01, 0.15])
    if Z is None:
        Z = homogeneous(rotation_rpy(0.01, -0.02, 0.6), [1.2, -0.4, 0.05])
    X = np.asarray(X, dtype=float)
    Z = np.asarray(Z, dtype=float)
    wp = box_zigzag_path()

    t0_ntp = 1310040000.0  # 2011-07-07 (App. C)
    robot_epoch = t0_ntp - 3600.0 - rng.uniform(0, 100)  # robot powered ~1 h earlier
    ims_epoch = t0_ntp - 900.0 - rng.uniform(0, 100)
    t_motion0 = t0_ntp  # the robot starts the path when its log starts

    def tcp_pose(t_ntp: np.ndarray) -> np.ndarray:
        tau = t_ntp - t_motion0
        xy = _path_positions(wp, speed, np.clip(tau, 0.0, None))
        T = np.repeat(np.eye(4)[None], tau.size, axis=0)
        T[:, :2, 3] = xy
        T[:, 2, 3] = height
        spread = math.radians(orientation_spread_deg)
        for k in range(tau.size):
            r = spread * math.sin(0.7 * tau[k])
            p = spread * math.sin(0.45 * tau[k] + 1.0)
            y = spread * math.sin(0.31 * tau[k] + 2.0)
            # Tool pointing down (rotation about x by pi), plus the optional wrist motion.
            T[k, :3, :3] = rotation_rpy(math.pi + r, p, y)
        return T

    # Robot log.
    nr = round(robot_duration * robot_rate) + 1
    t_robot = t0_ntp + np.arange(nr) / robot_rate
    A = tcp_pose(t_robot)
    A_rep = A.copy()
    A_rep[:, :3, 3] += rng.normal(0, robot_noise, (nr, 3))
    robot_stamp = t_robot - robot_epoch
    robot_recv = t_robot + latency + rng.uniform(-latency_jitter, latency_jitter, nr)

    # IMS log.
    ni = round(ims_duration * ims_rate) + 1
    t_ims = t0_ntp - ims_lead + np.arange(ni) / ims_rate
    A_true = tcp_pose(t_ims)
    Zinv = invert_transform(Z)
    Bt = np.einsum("ij,njk,kl->nil", Zinv, A_true, X)  # IMS -> target
    B = Bt.copy()
    for k in range(ni):
        dR = rotation_rpy(*rng.normal(0, math.radians(ims_rot_noise_deg), 3))
        B[k, :3, :3] = B[k, :3, :3] @ dR
    B[:, :3, 3] += rng.normal(0, ims_noise, (ni, 3))
    ims_stamp = t_ims - ims_epoch
    ims_recv = t_ims + latency + rng.uniform(-latency_jitter, latency_jitter, ni)
    truth_base = (A_true @ X)[:, :3, 3]

    # Mannequin target: standing near the path, swaying slightly.
    other_base = np.column_stack(
        [
            mannequin_xy[0] + 0.05 * np.sin(0.5 * (t_ims - t0_ntp)),
            mannequin_xy[1] + 0.05 * np.cos(0.3 * (t_ims - t0_ntp)),
            np.full(ni, 1.1),
        ]
    )
    other = apply_transform(Zinv, other_base) + rng.normal(0, ims_noise, (ni, 3))

    dropout = np.zeros(ni, dtype=bool)
    for _ in range(n_dropouts):
        dur = rng.uniform(*dropout_duration)
        start = rng.uniform(t_ims[0] + ims_lead, t_ims[0] + ims_lead + robot_duration - dur)
        dropout |= (t_ims >= start) & (t_ims < start + dur)
    target = B[:, :3, 3].copy()
    swapped = np.zeros(ni, dtype=bool)
    if swap_interval is not None:
        s0, s1 = swap_interval
        swapped = (t_ims >= t0_ntp + s0) & (t_ims < t0_ntp + s1) & ~dropout
        target[swapped], other[swapped] = other[swapped].copy(), target[swapped].copy()
    target[dropout] = np.nan
    B[dropout] = np.nan
    B[swapped, :3, 3] = target[swapped]
    return SimulatedLogs(
        robot_stamp=robot_stamp,
        robot_receive=robot_recv,
        robot_pose=A_rep,
        ims_stamp=ims_stamp,
        ims_receive=ims_recv,
        ims_target=target,
        ims_target_pose=B,
        ims_other=other,
        swapped=swapped,
        dropout=dropout,
        X_true=X,
        Z_true=Z,
        robot_epoch=robot_epoch,
        ims_epoch=ims_epoch,
        truth_time=t_ims,
        truth_target_base=truth_base,
    )


def detect_target_swaps(
    track_a: Any, track_b: Any, *, max_jump: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Finds and undoes label swaps between two targets by continuity.

    At each sample the assignment (keep or exchange) that is closer to the last known positions of
    the two tracks wins. If only one target is seen, it goes to the nearer last known position. A
    sample farther than ``max_jump`` (m) from both last positions is left as it is (a re-acquisition
    after a long dropout).

    Returns ``(a_corrected, b_corrected, swapped_mask)``. Each track is (N, d) and NaN marks a dropout.
    """
    a = np.array(track_a, dtype=float)
    b = np.array(track_b, dtype=float)
    if a.shape != b.shape or a.ndim != 2:
        raise ValueError("tracks must both be (N, d)")
    n = a.shape[0]
    swapped = np.zeros(n, dtype=bool)
    last_a: np.ndarray | None = None
    last_b: np.ndarray | None = None
    for k in range(n):
        fa = bool(np.all(np.isfinite(a[k])))
        fb = bool(np.all(np.isfinite(b[k])))
        swap = False
        if last_a is not None and last_b is not None:
            if fa and fb:
                keep = np.linalg.norm(a[k] - last_a) + np.linalg.norm(b[k] - last_b)
                cross = np.linalg.norm(a[k] - last_b) + np.linalg.norm(b[k] - last_a)
                swap = cross < keep
            elif fa or fb:
                p = a[k] if fa else b[k]
                own, other = (last_a, last_b) if fa else (last_b, last_a)
                swap = np.linalg.norm(p - other) < np.linalg.norm(p - own)
            if swap and max_jump is not None:
                ps = [x for x, f in ((a[k], fa), (b[k], fb)) if f]
                lasts = (last_a, last_b)
                if all(min(np.linalg.norm(p - q) for q in lasts) > max_jump for p in ps):
                    swap = False
        if swap:
            a[k], b[k] = b[k].copy(), a[k].copy()
            swapped[k] = True
            fa, fb = fb, fa
        if fa:
            last_a = a[k].copy()
        if fb:
            last_b = b[k].copy()
    return a, b, swapped


# ---------------------------------------------------------------------------------------------
# Pipeline and demo
# ---------------------------------------------------------------------------------------------


def register_tracks(
    robot_t: Any,
    robot_xyz: Any,
    ims_t: Any,
    ims_xyz: Any,
    *,
    rate: float = 100.0,
    max_gap: float | None = None,
    dims: int = 3,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Resamples two aligned tracks onto a common time base and rigid-fits IMS → robot.

    Returns ``(T_robot_ims, t_common, robot_on_common, ims_on_common)``. ``dims=2`` fits in XY only
    and returns a 3×3 transform.
    """
    tc = common_timebase(robot_t, ims_t, rate)
    r = resample(robot_t, np.asarray(robot_xyz)[:, :dims], tc, max_gap)
    m = resample(ims_t, np.asarray(ims_xyz)[:, :dims], tc, max_gap)
    T = fit_rigid_transform(m, r)
    return T, tc, r, m


def run_demo(out: str | Path, *, seed: int = 0) -> dict[str, Any]:
    """Simulated App. C experiment: align, de-swap, register and plot; returns the residuals."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    logs = simulate_ims_robot_logs(seed=seed, swap_interval=(10.0, 11.5))
    t_r = align(logs.robot_stamp, epoch_offset(logs.robot_stamp, logs.robot_receive))
    t_i = align(logs.ims_stamp, epoch_offset(logs.ims_stamp, logs.ims_receive))
    tgt, _, swapped = detect_target_swaps(logs.ims_target, logs.ims_other)
    # Hand-eye: App. C's orientation is constant, so register the target track directly. The TCP→
    # target offset is constant in the base frame and is absorbed in the translation.
    T_he, _, r_c, m_c = register_tracks(t_r, logs.robot_tcp, t_i, tgt)
    manual = manual_overlay_transform(1.2, -0.4, 0.0, 0.0, 0.0, 0.6)  # as if read off a config
    he_xyz = apply_transform(T_he, m_c)
    man_xyz = apply_transform(manual, m_c)
    res = {
        "hand_eye": registration_residuals(r_c, he_xyz).as_dict(),
        "manual_overlay_xy": registration_residuals(r_c[:, :2], man_xyz[:, :2]).as_dict(),
        "swaps_flagged": int(swapped.sum()),
        "swaps_true": int(logs.swapped.sum()),
        "robot_points": int(logs.robot_stamp.size),
        "ims_points": int(logs.ims_stamp.size),
    }
    plot_overhead_xy(out / "ims_overhead_xy.png", r_c[:, :2], m_c[:, :2], he_xyz[:, :2],
                     man_xyz[:, :2], title="Simulated App. C: overhead XY, 0.5 m grid")  # fmt: skip
    (out / "ims_residuals.json").write_text(json.dumps(res, indent=2) + "\n")
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="NISTIR 7851 App. C IMS analysis (simulated demo).")
    ap.add_argument("--out", default="results/ims", help="output directory")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    res = run_demo(args.out, seed=args.seed)
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
