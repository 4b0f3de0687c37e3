"""Calibration experiments for the laser tracker (NISTIR 7851 §3).

The report calibrated by hand on a display: the operator dragged one
scanner's view of an object over the other's, then aligned a 10 cm tube held
by the robot at three widely spaced positions with the robot's reported TCP.
These are the same two steps as experiments a user runs:

(a) ``scanners``: scanner-to-scanner registration X_AB (the pose of scanner B
    in scanner A's frame) from background scans of a static scene seen by
    both, by a coarse global search plus ICP, then refined on the centres of
    calibration poles (thin round targets of known radius placed in the
    overlap). Pole centres fitted with a known radius are the same physical
    point from both sides; the surfaces of the columns and conveyor legs are
    not (each scanner sees different faces), so without poles the result is
    only as good as ICP on those faces (a few cm).
(b) ``robot``: tracker-to-robot registration X_RT from pairs (tube centre
    measured by the tracker in its frame T, robot-reported TCP XY in R) at
    >= 3 widely spaced, non-collinear positions, by least squares.

Frames: A, B the scanner frames; T the tracker frame, anchored to scanner a's
configured mount (X_TA := the configured X_WA, so T = W if a is mounted as
configured); R the robot frame. Results go out as YAML in the scenario
config format (the LaserTracker's ``registration.<name>`` = X_TS and
``tracker_to_robot`` = X_RT, {x, y, yaw} in m and rad) plus a JSON report.

``main`` runs both on a built-in synthetic cell simulated by
systems.laser_scanner with a known truth.
"""

import dataclasses as dc
import json
import math
import pathlib

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
import yaml

from experiments import cli
from systems.geometry2d import Pose2d, fit_circle, fit_rigid_2d, icp_2d, scan_to_points, wrap_angle
from systems.laser_scanner import LaserScannerParams, beam_angles, scan_rng, simulate_scan


class CalibrationError(ValueError):
    """A calibration cannot be trusted; the message says why and what to do."""


@dc.dataclass
class RegistrationResult:
    """The outcome of one registration.

    X is X_AB for register_scanners and X_RT for register_tracker_to_robot.
    rms_residual (m) is over the correspondences that fixed X (pole centres,
    tube/TCP pairs, or ICP inliers); residuals lists them one by one;
    inlier_fraction is the share of (downsampled) scan points, or of pairs,
    that agree within the inlier distance.
    """

    X: Pose2d
    rms_residual: float
    inlier_fraction: float
    n_inliers: int
    residuals: list[float]
    method: str
    warnings: list[str] = dc.field(default_factory=list)
    details: dict = dc.field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "X": pose_dict(self.X),
            "rms_residual": self.rms_residual,
            "inlier_fraction": self.inlier_fraction,
            "n_inliers": self.n_inliers,
            "residuals": list(self.residuals),
            "method": self.method,
            "warnings": list(self.warnings),
            "details": self.details,
        }


def pose_dict(X: Pose2d, digits: int = 6) -> dict:
    """{x, y, yaw} rounded to a micrometre / microradian."""
    return {
        "x": round(float(X.x), digits),
        "y": round(float(X.y), digits),
        "yaw": round(float(wrap_angle(X.yaw)), digits),
    }


def pose_error(X_est: Pose2d, X_true: Pose2d) -> dict:
    """Translation (m) and yaw (deg) errors of an estimate."""
    return {
        "translation_m": float(math.hypot(X_est.x - X_true.x, X_est.y - X_true.y)),
        "yaw_deg": float(abs(math.degrees(wrap_angle(X_est.yaw - X_true.yaw)))),
    }


# ---------------------------------------------------------------------------
# Scan processing.


def combine_frames(ranges) -> tuple[np.ndarray, float | None]:
    """Combines F frames (F, N) of a static scene into one scan (N,).

    Per beam: if at least half of the frames are finite, the mean of the
    finite values within 3 robust sigmas of their median; else +inf if most
    frames read +inf, else NaN. Also returns the estimated range noise of the
    combined scan (median per-beam std / sqrt(F)), or None for one frame.
    """
    frames = np.asarray(ranges, dtype=float)
    if frames.ndim == 1:
        return frames.copy(), None
    if frames.ndim != 2 or frames.shape[0] == 0:
        raise ValueError(f"ranges must be (N,) or (F, N), got {frames.shape}")
    count = frames.shape[0]
    finite = np.isfinite(frames)
    n_finite = finite.sum(axis=0)
    n_inf = np.isposinf(frames).sum(axis=0)
    values = np.where(finite, frames, np.nan)
    out = np.full(frames.shape[1], np.nan)
    use = n_finite * 2 >= count
    with np.errstate(invalid="ignore"):
        if np.any(use):
            v = values[:, use]
            median = np.nanmedian(v, axis=0)
            mad = 1.4826 * np.nanmedian(np.abs(v - median), axis=0)
            keep = np.abs(v - median) <= 3.0 * np.maximum(mad, 1e-4)
            out[use] = np.nanmean(np.where(keep, v, np.nan), axis=0)
        out[~use & (n_inf * 2 > count)] = np.inf
        sigma = None
        if count >= 2 and np.any(use):
            stds = np.nanstd(values[:, use], axis=0, ddof=1)
            stds = stds[np.isfinite(stds)]
            if stds.size:
                sigma = float(np.median(stds) / math.sqrt(count))
    return out, sigma


def _segments(ranges: np.ndarray, angles: np.ndarray, gap: float) -> list[np.ndarray]:
    """Splits the finite beams, in beam order, into runs of neighbours.

    A run breaks at any non-finite beam or where consecutive points are
    farther apart than gap + 3 beam spacings at that range.
    """
    finite = np.flatnonzero(np.isfinite(ranges))
    if finite.size == 0:
        return []
    points = np.column_stack(
        (ranges[finite] * np.cos(angles[finite]), ranges[finite] * np.sin(angles[finite]))
    )
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    spacing = np.abs(np.diff(angles)).min() if angles.size > 1 else 0.0
    limit = gap + 3.0 * spacing * np.minimum(ranges[finite][1:], ranges[finite][:-1])
    breaks = (np.diff(finite) > 1) | (step > limit)
    return np.split(finite, np.flatnonzero(breaks) + 1)


def find_circle_targets(
    ranges, angles, radius: float, sigma: float, min_points: int = 3
) -> list[dict]:
    """Round targets of a known radius in one (combined) scan, in the scan frame.

    A target is a run of >= min_points neighbouring returns no wider than
    the target, fitted with the known radius (centre on the far side from
    the sensor, which is at the origin) with an rms residual below
    2.5 sigma + 1 mm, where sigma is the range noise of this scan. Flat faces
    and corners of the square legs and columns fail the residual test.
    """
    ranges = np.asarray(ranges, dtype=float)
    angles = np.asarray(angles, dtype=float)
    tolerance = 2.5 * sigma + 0.001
    found = []
    for run in _segments(ranges, angles, gap=radius):
        if run.size < min_points:
            continue
        points = np.column_stack(
            (ranges[run] * np.cos(angles[run]), ranges[run] * np.sin(angles[run]))
        )
        extent = np.linalg.norm(points[-1] - points[0])
        if extent > 2.0 * radius + 4.0 * sigma + 0.005:
            continue
        centroid = points.mean(axis=0)
        away = centroid / max(np.linalg.norm(centroid), 1e-9)
        try:
            center, _, rms = fit_circle(
                points, radius=radius, initial_center=centroid + 0.8 * radius * away
            )
        except ValueError:
            continue
        if not np.all(np.isfinite(center)) or rms > tolerance:
            continue
        if np.linalg.norm(center) <= np.linalg.norm(centroid):
            continue  # converged to the centre on the sensor's side: not a pole
        found.append({"center": center, "rms": rms, "points": int(run.size)})
    return found


def _voxel_downsample(points: np.ndarray, cell: float) -> np.ndarray:
    """The mean of the points in each occupied square cell of side cell."""
    if points.shape[0] == 0:
        return points
    keys = np.floor(points / cell).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    sums = np.zeros((counts.size, 2))
    np.add.at(sums, inverse, points)
    return sums / counts[:, None]


def _match(c_A: np.ndarray, c_B_in_A: np.ndarray, gate: float) -> list[tuple[int, int]]:
    """Mutual nearest neighbours closer than gate."""
    if c_A.shape[0] == 0 or c_B_in_A.shape[0] == 0:
        return []
    dist = np.linalg.norm(c_B_in_A[:, None, :] - c_A[None, :, :], axis=2)
    pairs = []
    for j in range(c_B_in_A.shape[0]):
        i = int(np.argmin(dist[j]))
        if dist[j, i] < gate and int(np.argmin(dist[:, i])) == j:
            pairs.append((i, j))
    return pairs


@dc.dataclass
class ScannerRegistrationOptions:
    """Search and refinement settings of register_scanners (SI units, rad)."""

    yaw_search: float = math.radians(20.0)  # +- around the initial yaw
    yaw_step: float = math.radians(2.0)
    translation_search: float = 0.5  # +- around the initial x and y
    translation_step: float = 0.1
    voxel: float = 0.03  # downsampling cell for ICP
    n_hypotheses: int = 6  # coarse winners refined by ICP
    icp_distances: tuple = (0.4, 0.2, 0.1, 0.05)  # annealed ICP thresholds
    inlier_distance: float = 0.05
    target_radius: float | None = 0.05  # calibration poles; None: ICP only
    target_gate: float = 0.15  # first pole-matching gate after ICP
    target_final_gate: float = 0.03


def register_scanners(
    ranges_a,
    ranges_b,
    params_a: LaserScannerParams,
    params_b: LaserScannerParams,
    initial_X_AB: Pose2d | None = None,
    options: ScannerRegistrationOptions | None = None,
) -> RegistrationResult:
    """Estimates X_AB, the pose of scanner B in scanner A's frame.

    Args:
        ranges_a, ranges_b: background scans of the same static scene from A
            and B, (N,) or (F, N) frames (several frames are averaged per
            beam, which is what makes the pole centres precise).
        params_a, params_b: the scanners' parameters (beam layout; their
            configured mounts give the default initial guess and anchor T).
        initial_X_AB: the initial guess; defaults to X_WA^-1 X_WB from the
            configured mounts. May be off by ~0.3 m / 10° (see options).
        options: search settings.

    Returns:
        RegistrationResult with X = X_AB. method is "targets" if >= 2
        calibration poles were matched (X fitted to their centres) or "icp"
        (X from trimmed ICP on all returns, with a warning). details holds
        X_TA (= configured X_WA) and X_TB = X_TA X_AB for the scenario YAML,
        the ICP figures and the matched pole centres.
    """
    opt = ScannerRegistrationOptions() if options is None else options
    if initial_X_AB is None:
        initial_X_AB = params_a.X_WS().inverse().compose(params_b.X_WS())
    scan_a, sigma_a = combine_frames(ranges_a)
    scan_b, sigma_b = combine_frames(ranges_b)
    angles_a, angles_b = beam_angles(params_a), beam_angles(params_b)
    if scan_a.size != angles_a.size or scan_b.size != angles_b.size:
        raise ValueError("the scans do not match the scanners' beam counts")
    sigma_a = params_a.range_noise_sigma if sigma_a is None else sigma_a
    sigma_b = params_b.range_noise_sigma if sigma_b is None else sigma_b
    p_A = _voxel_downsample(scan_to_points(scan_a, angles_a, Pose2d()), opt.voxel)
    p_B = _voxel_downsample(scan_to_points(scan_b, angles_b, Pose2d()), opt.voxel)
    if p_A.shape[0] < 3 or p_B.shape[0] < 3:
        raise CalibrationError("a scan has fewer than 3 returns: nothing to register")
    tree_A = cKDTree(p_A)

    # Coarse global search: score a grid of (yaw, x, y) by truncated distances.
    yaws = initial_X_AB.yaw + np.arange(-opt.yaw_search, opt.yaw_search + 1e-9, opt.yaw_step)
    offsets = np.arange(
        -opt.translation_search, opt.translation_search + 1e-9, opt.translation_step
    )
    grid_x, grid_y = np.meshgrid(initial_X_AB.x + offsets, initial_X_AB.y + offsets)
    grid = np.column_stack((grid_x.ravel(), grid_y.ravel()))
    truncate = opt.icp_distances[0]
    rng = np.random.default_rng(0)
    sample = p_B if p_B.shape[0] <= 200 else p_B[rng.choice(p_B.shape[0], 200, replace=False)]
    scored = []
    for yaw in yaws:
        rotated = sample @ Pose2d(0.0, 0.0, yaw).rotation().T
        moved = rotated[None, :, :] + grid[:, None, :]  # (G, S, 2)
        d, _ = tree_A.query(moved.reshape(-1, 2), distance_upper_bound=truncate)
        cost = np.minimum(d, truncate).reshape(grid.shape[0], -1)
        cost = np.mean(cost**2, axis=1)
        for g in np.argsort(cost)[:2]:
            scored.append((float(cost[g]), Pose2d(float(grid[g, 0]), float(grid[g, 1]), yaw)))
    scored.sort(key=lambda item: item[0])

    best = None
    for _, X0 in scored[: opt.n_hypotheses]:
        X = X0
        for distance in opt.icp_distances:
            X, _, _ = icp_2d(
                p_B,
                p_A,
                X,
                max_iterations=40,
                max_correspondence_distance=distance,
                target_tree=tree_A,
            )
        X, rms, n = icp_2d(
            p_B,
            p_A,
            X,
            max_iterations=40,
            max_correspondence_distance=opt.inlier_distance,
            trim_fraction=0.9,
            target_tree=tree_A,
        )
        if best is None or (n, -rms) > (best[2], -best[1]):
            best = (X, rms, n)
    X_icp, rms_icp, n_icp = best
    details = {
        "X_icp": pose_dict(X_icp),
        "icp_rms": rms_icp,
        "icp_inliers": n_icp,
        "points_a": int(p_A.shape[0]),
        "points_b": int(p_B.shape[0]),
        "sigma_a": sigma_a,
        "sigma_b": sigma_b,
        "initial_X_AB": pose_dict(initial_X_AB),
    }
    warnings = []

    X = X_icp
    method = "icp"
    residuals = []
    if opt.target_radius is not None:
        targets_a = find_circle_targets(scan_a, angles_a, opt.target_radius, sigma_a)
        targets_b = find_circle_targets(scan_b, angles_b, opt.target_radius, sigma_b)
        c_A = np.array([t["center"] for t in targets_a]).reshape(-1, 2)
        c_B = np.array([t["center"] for t in targets_b]).reshape(-1, 2)
        details["targets_found"] = {"a": len(targets_a), "b": len(targets_b)}
        pairs = _match(c_A, X.transform(c_B), opt.target_gate)
        for gate in (opt.target_gate, opt.target_final_gate, opt.target_final_gate):
            if len(pairs) < 2:
                break
            ia, ib = zip(*pairs, strict=True)
            X_targets = fit_rigid_2d(c_B[list(ib)], c_A[list(ia)])
            new_pairs = _match(c_A, X_targets.transform(c_B), gate)
            if len(new_pairs) < 2:
                break
            X, pairs, method = X_targets, new_pairs, "targets"
        if method == "targets":
            ia, ib = zip(*pairs, strict=True)
            X = fit_rigid_2d(c_B[list(ib)], c_A[list(ia)])
            residuals = [
                float(r) for r in np.linalg.norm(X.transform(c_B[list(ib)]) - c_A[list(ia)], axis=1)
            ]
            details["targets"] = [
                {"center_a": [float(v) for v in c_A[i]], "center_b": [float(v) for v in c_B[j]]}
                for i, j in pairs
            ]
            if len(pairs) == 2:
                warnings.append(
                    "only 2 calibration poles matched: no redundancy to check "
                    "them; place 3 poles spread across the overlap"
                )
        else:
            warnings.append(
                f"fewer than 2 calibration poles (radius {opt.target_radius} m) "
                "seen by both scanners; X_AB is from ICP on the scene, whose faces "
                "differ between the scanners (expect errors of a few cm)"
            )
    else:
        warnings.append("no calibration targets requested; X_AB is from ICP only")

    # Agreement of all returns under the final X.
    d, _ = tree_A.query(X.transform(p_B), distance_upper_bound=opt.inlier_distance)
    inliers = int(np.count_nonzero(np.isfinite(d)))
    if method == "icp":
        residuals = [float(v) for v in d[np.isfinite(d)]]
    rms = float(np.sqrt(np.mean(np.square(residuals)))) if residuals else math.inf
    change = pose_error(X, initial_X_AB)
    details["change_from_initial"] = change
    if change["translation_m"] > 0.9 * math.hypot(
        opt.translation_search, opt.translation_search
    ) or change["yaw_deg"] > 0.9 * math.degrees(opt.yaw_search):
        warnings.append(
            "the estimate is at the edge of the search region: check the initial "
            "guess (scanner mounts in the config)"
        )
    X_TA = params_a.X_WS()
    details["X_TA"] = pose_dict(X_TA)
    details["X_TB"] = pose_dict(X_TA.compose(X))
    return RegistrationResult(
        X=X,
        rms_residual=rms,
        inlier_fraction=inliers / p_B.shape[0],
        n_inliers=inliers,
        residuals=residuals,
        method=method,
        warnings=warnings,
        details=details,
    )


# ---------------------------------------------------------------------------
# Tracker-to-robot registration with the tube.


def register_tracker_to_robot(
    p_T_list,
    p_R_list,
    *,
    min_spread: float = 0.3,
    min_aspect: float = 0.15,
    max_residual: float = 0.03,
) -> RegistrationResult:
    """Estimates X_RT (p_R ~ X_RT p_T) from tube centres and robot TCP XY.

    Args:
        p_T_list: tube centres measured by the tracker, in T, (n, 2).
        p_R_list: the robot-reported TCP XY at the same moments, in R.
        min_spread: the points must span at least this (m, largest extent).
        min_aspect: the minor/major spread ratio below which the points count
            as nearly collinear. Collinear points fix X in exact arithmetic,
            but then the fit has no redundancy against a mistaken pairing or
            a mirrored axis, and small errors across the line grow into yaw.
        max_residual: a warning is added for any larger per-point residual.

    Raises:
        CalibrationError for fewer than 3 pairs, mismatched lists, non-finite
        values, too little spread or nearly collinear points.
    """
    p_T = np.asarray(p_T_list, dtype=float).reshape(-1, 2)
    p_R = np.asarray(p_R_list, dtype=float).reshape(-1, 2)
    if p_T.shape != p_R.shape:
        raise CalibrationError(f"{p_T.shape[0]} tracker points but {p_R.shape[0]} robot points")
    if p_T.shape[0] < 3:
        raise CalibrationError(
            f"tube calibration needs at least 3 positions, got {p_T.shape[0]}"
            ": drive the robot to 3 or more widely spaced positions"
        )
    if not (np.all(np.isfinite(p_T)) and np.all(np.isfinite(p_R))):
        raise CalibrationError("tube calibration got NaN or inf positions")
    for label, pts in (("tracker", p_T), ("robot", p_R)):
        sv = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
        major = np.ptp(pts, axis=0).max()
        if major < min_spread:
            raise CalibrationError(
                f"the {label} points span only {major:.3f} m (< {min_spread} m)"
                ": use widely spaced positions"
            )
        if sv[1] < min_aspect * sv[0]:
            raise CalibrationError(
                f"the {label} points are nearly collinear (minor/major spread "
                f"{sv[1] / sv[0]:.3f} < {min_aspect}): place the tube at "
                "positions that form a wide triangle, not a line"
            )
    X_RT = fit_rigid_2d(p_T, p_R)
    errors = np.linalg.norm(X_RT.transform(p_T) - p_R, axis=1)
    warnings = [
        f"position {i} has residual {e:.3f} m > {max_residual} m: check the pairing, "
        "the tube detection or the TCP report"
        for i, e in enumerate(errors)
        if e > max_residual
    ]
    # Pairwise distances are frame independent, so they check the pairing.
    dist_T = np.linalg.norm(p_T[:, None] - p_T[None], axis=2)
    dist_R = np.linalg.norm(p_R[:, None] - p_R[None], axis=2)
    inliers = int(np.count_nonzero(errors <= max_residual))
    return RegistrationResult(
        X=X_RT,
        rms_residual=float(np.sqrt(np.mean(errors**2))),
        inlier_fraction=inliers / errors.size,
        n_inliers=inliers,
        residuals=[float(e) for e in errors],
        method="least_squares",
        warnings=warnings,
        details={
            "max_pairwise_distance_mismatch": float(np.abs(dist_T - dist_R).max()),
            "n_points": int(errors.size),
        },
    )


def detect_tube(
    scans: dict,
    params: dict,
    X_TS: dict,
    backgrounds: dict,
    expected_p_T=None,
    tube_radius: float = 0.05,
    margin: float | None = None,
    cluster_distance: float = 0.13,
    gate: float = 0.5,
) -> tuple[np.ndarray, dict]:
    """The tube centre in T from the scanners' current scans and backgrounds.

    Args:
        scans, backgrounds: per scanner name, (N,) or (F, N) ranges.
        params: per scanner name, LaserScannerParams (the beam layout).
        X_TS: per scanner name, its registration Pose2d in T.
        expected_p_T: where the tube should be (e.g. the TCP mapped by the
            configured X_RT); the nearest foreground cluster within gate is
            taken. Without it there must be exactly one foreground cluster.
        tube_radius: the tube radius (NISTIR 7851 §3: a 10 cm tube).
        margin: a beam is foreground if it is this much shorter than the
            background (default max(0.05 m, 5 sigma)).
        cluster_distance: linking distance of the Euclidean clustering.

    Returns:
        (p_T (2,), info) with the cluster's point count and fit residual.
    """
    points, owners, origins = [], [], {}
    for name, ranges in scans.items():
        scan, sigma = combine_frames(ranges)
        background, _ = combine_frames(backgrounds[name])
        sigma = params[name].range_noise_sigma if sigma is None else sigma
        m = max(0.05, 5.0 * sigma) if margin is None else margin
        with np.errstate(invalid="ignore"):
            foreground = np.isfinite(scan) & ~(np.isfinite(background) & (scan > background - m))
        angles = beam_angles(params[name])
        r = np.where(foreground, scan, np.nan)
        p = scan_to_points(r, angles, X_TS[name])
        points.append(p)
        owners.extend([name] * p.shape[0])
        origins[name] = X_TS[name].translation()
    points = np.concatenate(points) if points else np.zeros((0, 2))
    if points.shape[0] < 2:
        raise CalibrationError("no foreground returns: is the tube in the scan plane?")
    pairs = cKDTree(points).query_pairs(cluster_distance, output_type="ndarray")
    graph = coo_matrix(
        (np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(points.shape[0],) * 2
    )
    _, labels = connected_components(graph, directed=False)
    clusters = [np.flatnonzero(labels == k) for k in np.unique(labels)]
    clusters = [c for c in clusters if c.size >= 3]
    if not clusters:
        raise CalibrationError("no foreground cluster of 3 or more returns")
    centroids = np.array([points[c].mean(axis=0) for c in clusters])
    if expected_p_T is not None:
        dist = np.linalg.norm(centroids - np.asarray(expected_p_T, float), axis=1)
        k = int(np.argmin(dist))
        if dist[k] > gate:
            raise CalibrationError(
                f"no foreground cluster within {gate} m of the expected tube "
                f"position (nearest {dist[k]:.3f} m)"
            )
    elif len(clusters) != 1:
        raise CalibrationError(
            f"{len(clusters)} foreground clusters and no expected position: "
            "clear the cell so that only the tube is new, or give one"
        )
    else:
        k = 0
    idx = clusters[k]
    cluster = points[idx]
    # Start the fit behind the arc(s), seen from the scanners that saw it.
    away = np.zeros(2)
    for name in {owners[i] for i in idx}:
        v = centroids[k] - origins[name]
        away += sum(owners[i] == name for i in idx) * v / max(np.linalg.norm(v), 1e-9)
    norm = np.linalg.norm(away) / idx.size
    initial = centroids[k] + (
        0.8 * tube_radius * away / np.linalg.norm(away) * norm if norm > 1e-6 else 0.0
    )
    center, _, rms = fit_circle(cluster, radius=tube_radius, initial_center=initial)
    return center, {
        "points": int(idx.size),
        "rms": rms,
        "clusters": len(clusters),
        "scanners": sorted({owners[i] for i in idx}),
    }


# ---------------------------------------------------------------------------
# Output.


def calibration_yaml(scanners: dict | None = None, tracker_to_robot: Pose2d | None = None) -> str:
    """The calibration as scenario YAML, loadable as an override (``--set``) or merged in.

    scanners maps a scanner name to its registration X_TS; the output is
    ``tracker: !LaserTracker {registration: {name: {x, y, yaw}},
    tracker_to_robot: {x, y, yaw}}`` (m, rad): exactly the keys of the
    scenario's LaserTracker, so ``load_scenario(name, text)`` reads them back.
    """
    data = {}
    if scanners:
        data["registration"] = {name: pose_dict(X) for name, X in scanners.items()}
    if tracker_to_robot is not None:
        data["tracker_to_robot"] = pose_dict(tracker_to_robot)
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=False) if data else "{}\n"
    indented = "".join(f"  {line}\n" for line in body.splitlines())
    return f"tracker: !LaserTracker\n{indented}"


# ---------------------------------------------------------------------------
# The built-in synthetic cell (W), NISTIR 7851 §3 / Figure 3.


def square(center, side: float) -> np.ndarray:
    """The CCW corners of an axis-aligned square."""
    h = 0.5 * side
    cx, cy = center
    return np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]])


CELL_POLES_W = np.array([[-0.9, 1.1, 0.05], [0.6, -0.7, 0.05], [1.0, 1.4, 0.05]])


def synthetic_cell() -> list[np.ndarray]:
    """Static polygons in W: two 0.3 m columns at (+-2.5, 0) and four 0.08 m
    conveyor legs at x in {-1.5, 1.5}, y in {-1.9, -1.3}."""
    polygons = [square((-2.5, 0.0), 0.3), square((2.5, 0.0), 0.3)]
    polygons += [square((x, y), 0.08) for x in (-1.5, 1.5) for y in (-1.9, -1.3)]
    return polygons


def synthetic_scanners(noise: float = 0.01) -> dict:
    """Configured (nominal) scanner params and the true mounts in the cell."""
    config = {
        "a": LaserScannerParams(
            name="a",
            mount_x=-2.5,
            mount_y=0.35,
            mount_z=0.40,
            mount_yaw=0.0,
            range_noise_sigma=noise,
            seed=1,
        ),
        "b": LaserScannerParams(
            name="b",
            mount_x=2.5,
            mount_y=0.35,
            mount_z=0.43,
            mount_yaw=math.pi,
            range_noise_sigma=noise,
            seed=2,
        ),
    }
    true = {
        "a": dc.replace(config["a"], mount_x=-2.48, mount_y=0.34, mount_yaw=0.012),
        "b": dc.replace(config["b"], mount_x=2.53, mount_y=0.37, mount_yaw=math.pi - 0.021),
    }
    return {"config": config, "true": true}


def simulate_frames(
    params: LaserScannerParams, circles, polygons, frames: int, first_index: int = 0
) -> np.ndarray:
    """(frames, N) scans with the per-scan rng of the LaserScanner system."""
    return np.array(
        [
            simulate_scan(params, circles, polygons, scan_rng(params.seed, first_index + k))
            for k in range(frames)
        ]
    )


def run_synthetic_scanners(
    frames: int = 50,
    noise: float = 0.01,
    targets: bool = True,
    init_error_m: float = 0.3,
    init_error_deg: float = 10.0,
    seed: int = 0,
) -> dict:
    """Simulates background scans and registers B to A; returns the report."""
    cell = synthetic_scanners(noise)
    polygons = synthetic_cell()
    circles = CELL_POLES_W if targets else np.zeros((0, 3))
    true = {k: dc.replace(v, seed=v.seed + 100 * seed) for k, v in cell["true"].items()}
    ranges_a = simulate_frames(true["a"], circles, polygons, frames)
    ranges_b = simulate_frames(true["b"], circles, polygons, frames)
    X_AB_true = true["a"].X_WS().inverse().compose(true["b"].X_WS())
    direction = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi)
    offset = Pose2d(
        init_error_m * math.cos(direction),
        init_error_m * math.sin(direction),
        math.radians(init_error_deg),
    )
    initial = Pose2d(X_AB_true.x + offset.x, X_AB_true.y + offset.y, X_AB_true.yaw + offset.yaw)
    options = ScannerRegistrationOptions(target_radius=0.05 if targets else None)
    result = register_scanners(
        ranges_a, ranges_b, cell["config"]["a"], cell["config"]["b"], initial, options
    )
    X_TA = cell["config"]["a"].X_WS()
    return {
        "result": result,
        "truth": X_AB_true,
        "initial": initial,
        "error": pose_error(result.X, X_AB_true),
        "initial_error": pose_error(initial, X_AB_true),
        "registrations": {"a": X_TA, "b": X_TA.compose(result.X)},
        "cell": cell,
    }


def run_synthetic_robot(
    frames: int = 20, noise: float = 0.01, robot_noise: float = 0.0005, seed: int = 0
) -> dict:
    """Registers the scanners, then runs the tube calibration; returns the report."""
    scanners = run_synthetic_scanners(frames=50, noise=noise, seed=seed)
    cell = scanners["cell"]
    true = cell["true"]
    registrations = scanners["registrations"]
    polygons = synthetic_cell()
    X_WR = Pose2d(0.12, 0.55, math.pi / 2 + 0.03)
    # T is anchored to a's configured mount: X_WT = X_WA(true) X_TA^-1.
    X_WT = true["a"].X_WS().compose(registrations["a"].inverse())
    X_RT_true = X_WR.inverse().compose(X_WT)
    tube_W = np.array([[-1.2, 1.3], [1.3, 1.1], [0.2, -0.8], [-0.5, 1.8]])
    rng = np.random.default_rng(seed)
    backgrounds = {
        k: simulate_frames(v, np.zeros((0, 3)), polygons, frames, 1000) for k, v in true.items()
    }
    p_T_list, p_R_list, detections = [], [], []
    for i, p_W in enumerate(tube_W):
        circle = np.array([[p_W[0], p_W[1], 0.05]])
        scans = {
            k: simulate_frames(v, circle, polygons, frames, 2000 + 100 * i) for k, v in true.items()
        }
        p_R = X_WR.inverse().transform(p_W) + rng.normal(0.0, robot_noise, 2)
        p_T, info = detect_tube(scans, cell["config"], registrations, backgrounds)
        p_T_list.append(p_T)
        p_R_list.append(p_R)
        detections.append(info)
    result = register_tracker_to_robot(p_T_list, p_R_list)
    result.details["detections"] = detections
    return {
        "result": result,
        "truth": X_RT_true,
        "error": pose_error(result.X, X_RT_true),
        "scanners": scanners,
    }


def _write(out: pathlib.Path | None, stem: str, yaml_text: str, report: dict):
    if out is None:
        return
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.yaml").write_text(yaml_text)
    (out / f"{stem}.json").write_text(json.dumps(report, indent=2) + "\n")


def _fmt(X: Pose2d) -> str:
    return f"x={X.x:+.4f} m  y={X.y:+.4f} m  yaw={math.degrees(wrap_angle(X.yaw)):+.3f} deg"


def build_parser() -> cli.Parser:
    parser = cli.Parser(prog="ssm-calibrate", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="{scanners,robot}", parser_class=cli.Parser
    )
    scan_cmd = sub.add_parser(
        "scanners",
        help="register scanner b to scanner a (synthetic)",
        description="scanner-to-scanner registration by ICP on the "
        "background (plus calibration poles), on synthetic scans",
    )
    scan_cmd.add_argument("--frames", type=int, default=50, help="background scans averaged")
    scan_cmd.add_argument("--noise", type=float, default=0.01, help="range noise sigma (m)")
    scan_cmd.add_argument("--no-targets", action="store_true", help="no calibration poles")
    scan_cmd.add_argument(
        "--init-error-m", type=float, default=0.3, help="translation error of the initial guess (m)"
    )
    scan_cmd.add_argument(
        "--init-error-deg", type=float, default=10.0, help="yaw error of the initial guess (deg)"
    )
    robot_cmd = sub.add_parser(
        "robot",
        help="tracker-to-robot tube calibration (synthetic)",
        description="tracker-to-robot registration from the 10 cm tube "
        "at >= 3 positions, on synthetic scans",
    )
    robot_cmd.add_argument("--frames", type=int, default=20, help="scans per tube position")
    robot_cmd.add_argument("--noise", type=float, default=0.01, help="range noise sigma (m)")
    robot_cmd.add_argument("--robot-noise", type=float, default=0.0005, help="TCP noise (m)")
    for cmd in (scan_cmd, robot_cmd):
        cmd.add_argument("--seed", type=int, default=0, help="random seed of the synthetic scans")
        cmd.add_argument(
            "--out",
            type=pathlib.Path,
            default=None,
            help="directory for <name>.yaml and <name>.json (default: print only)",
        )
    return parser


def main(argv=None) -> int:
    return cli.main_of(build_parser(), _main, argv)


def _main(args) -> int:
    if args.frames < 1:
        raise cli.UsageError(f"--frames: must be >= 1, not {args.frames}")
    for name in ("noise", "robot_noise"):
        value = getattr(args, name, 0.0)
        if not (value >= 0 and math.isfinite(value)):
            raise cli.UsageError(
                f"--{name.replace('_', '-')}: must be finite and >= 0, not {value}"
            )
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise cli.UsageError(f"--out: {args.out} exists and is not a directory")
    if args.command == "scanners":
        run = run_synthetic_scanners(
            frames=args.frames,
            noise=args.noise,
            targets=not args.no_targets,
            init_error_m=args.init_error_m,
            init_error_deg=args.init_error_deg,
            seed=args.seed,
        )
        result = run["result"]
        text = calibration_yaml(scanners=run["registrations"])
        report = {
            "X_AB": result.to_dict(),
            "truth_X_AB": pose_dict(run["truth"]),
            "initial_X_AB": pose_dict(run["initial"]),
            "error": run["error"],
            "initial_error": run["initial_error"],
        }
        print(f"initial  X_AB: {_fmt(run['initial'])}")
        print(f"truth    X_AB: {_fmt(run['truth'])}")
        print(f"estimate X_AB: {_fmt(result.X)}  ({result.method})")
        print(
            f"error: {run['error']['translation_m'] * 1000:.2f} mm, "
            f"{run['error']['yaw_deg']:.3f} deg; rms residual "
            f"{result.rms_residual * 1000:.2f} mm; inlier fraction {result.inlier_fraction:.2f}"
        )
        stem = "calibration_scanners"
    else:
        run = run_synthetic_robot(
            frames=args.frames, noise=args.noise, robot_noise=args.robot_noise, seed=args.seed
        )
        result = run["result"]
        text = calibration_yaml(
            scanners=run["scanners"]["registrations"], tracker_to_robot=result.X
        )
        report = {
            "X_RT": result.to_dict(),
            "truth_X_RT": pose_dict(run["truth"]),
            "error": run["error"],
            "X_AB": run["scanners"]["result"].to_dict(),
            "X_AB_error": run["scanners"]["error"],
        }
        print(f"truth    X_RT: {_fmt(run['truth'])}")
        print(f"estimate X_RT: {_fmt(result.X)}")
        print("per-point residuals (mm): " + ", ".join(f"{r * 1000:.2f}" for r in result.residuals))
        print(
            f"error: {run['error']['translation_m'] * 1000:.2f} mm, "
            f"{run['error']['yaw_deg']:.3f} deg"
        )
        stem = "calibration_robot"
    for warning in result.warnings:
        print(f"warning: {warning}")
    print(text, end="")
    _write(args.out, stem, text, report)
    return cli.EXIT_PASS


if __name__ == "__main__":
    raise SystemExit(main())
