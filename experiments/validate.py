"""ssm-validate: the NISTIR 7851 §9 validation campaign, measured by the IMS (§7-§9, App. C).

Each trial is simulated with the independent measurement system (systems/ims.py) and the robot's
own position log added to the diagram, after a short calibration session in which the robot
shows the IMS a set of wrist orientations. The analysis then works FROM THE LOGS ONLY, as §9
does: :func:`analyse_trial` takes the recorded logs, the scenario (for its SSM and verdict
parameters only) and the analysis settings (which hold the hand-entered manual overlay, not the
IMS's true frame), and nothing else.

1. Clocks (App. C): each log's device stamps are mapped onto the common clock, the receiving
   computer's NTP time, by fitting receive time against stamp (offset and rate; the App. C mean
   offset is reported too). The constant part of the transport latency cannot be told apart
   from the epoch this way, so the robot log's residual lag against the IMS is estimated from
   the motion itself after registration and removed.
2. Target swaps are undone by continuity (ims_analysis.detect_target_swaps).
3. Registration: robot-world/hand-eye AX = ZB (Shah) from the calibration session's static poses
   (the §9 trial keeps the wrist fixed, which makes AX = ZB rank-deficient, see ims_analysis);
   compared with a rigid XY track fit on the trial and with the manual overlay from the
   settings. Residuals (mean, max) and a Fig. 16-style overhead plot.
4. Both logs are resampled by linear interpolation onto a common 100 Hz timebase.
5. Per trial: the signed TCP velocity (of the gripper target along the rail, Savitzky-Golay
   derivative), the distance gripper target to mannequin target (XY, the SSM's plane), the pause
   threshold S(t) (static: eq. (1); dynamic: eq. (1) with the IMS-measured speeds and the
   scenario's parameters), the contact threshold C_R + C_H, and per approach event
   (experiments.events): S crossing, reaction interval, deceleration, time at rest, minimum
   distance, speed when the contact threshold is reached, verdict.

Outputs in --out: campaign.md / campaign.json (the table), summary.md (links the plots and
explains the 2.0 m/s outcome with the timing budget and the eq. (1) terms), per trial
<row>_trial.png (Figs. 8-13 style, whole trial and the closest event), <row>_overhead.png
(Fig. 16 style), <row>_logs.npz (the raw logs the analysis read) and calibration_overhead.png.
"""


import argparse
import copy
import dataclasses as dc
import json
import logging
import math
from pathlib import Path
import time

import numpy as np
from scipy.signal import savgol_filter

from experiments import ims_analysis as ia
from experiments.events import detect_events, trial_verdict
from systems.ims import (
    GRIPPER,
    IMS,
    MANNEQUIN,
    ROBOT_LOG,
    ImsConfig,
    RigidPose,
    RobotLogConfig,
)
from systems.ssm_controller import separation_distance

LOGGER = logging.getLogger("ssm-validate")
DEFAULT_TRIALS = ("static_iso13855", "dynamic_0p5", "dynamic_1p0", "dynamic_2p0")

# ---------------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------------


def _nominal_q() -> list[float]:
    import robot_models

    return [robot_models.NOMINAL_ARM_POSITIONS[n] for n in robot_models.JOINT_NAMES]


def _calibration_poses() -> list[list[float]]:
    # Rail positions and wrist/shoulder offsets around the nominal posture: distinct rotations
    # about non-parallel axes, so AX = ZB is well posed.
    offsets = [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [-0.6, 0.25, 0.0, 0.0, 0.4, 0.0, 0.0],
        [-0.6, -0.2, 0.1, -0.1, 0.0, 0.3, 0.6],
        [0.0, 0.3, -0.1, 0.1, -0.5, -0.2, -0.7],
        [0.6, -0.3, 0.0, 0.0, 0.3, 0.35, 1.0],
        [0.6, 0.1, 0.15, -0.15, -0.3, -0.3, 0.3],
        [0.3, 0.0, -0.15, 0.2, 0.6, 0.2, -0.4],
        [-0.3, -0.15, 0.05, 0.0, -0.2, 0.4, 1.4],
    ]
    q0 = _nominal_q()
    return [[a + b for a, b in zip(q0, o, strict=True)] for o in offsets]


@dc.dataclass
class CalibrationSession:
    """The hand-eye calibration motion recorded before the trials (same IMS, same clocks)."""

    poses: list[list[float]] = dc.field(default_factory=_calibration_poses)
    dwell: float = 0.6  # s at each pose
    move: float = 0.7  # s between poses
    session_start: float = -300.0  # s: when the session ran, relative to the trial's start
    mannequin_xy: list[float] = dc.field(default_factory=lambda: [1.5, 3.0])

    def validate(self, where: str = "calibration") -> None:
        if len(self.poses) < 3 or any(len(p) != 7 for p in self.poses):
            raise ValueError(f"{where}.poses: need >= 3 poses of 7 joint positions")
        if not (self.dwell > 0 and self.move > 0):
            raise ValueError(f"{where}: dwell and move must be > 0")


def _manual_frame() -> RigidPose:
    # Read off with a tape measure and a protractor: a few cm and about a degree off.
    return RigidPose(xyz=[0.37, 2.04, 0.0], rpy=[0.0, 0.0, 0.705])


def _manual_target() -> RigidPose:
    return RigidPose(xyz=[0.02, -0.02, 0.12], rpy=[0.0, 0.0, 0.0])


@dc.dataclass
class AnalysisSettings:
    """What the analysis knows besides the logs and the scenario's SSM parameters."""

    rate_hz: float = 100.0
    registration: str = "hand_eye"  # "hand_eye", "rigid_xy" (trial track fit) or "manual"
    manual_ims_frame: RigidPose = dc.field(default_factory=_manual_frame)
    manual_gripper_target: RigidPose = dc.field(default_factory=_manual_target)
    velocity_window: float = 0.09  # s, Savitzky-Golay window for the TCP velocity
    mannequin_velocity_window: float = 0.21  # s, for the mannequin speed K_H
    velocity_polyorder: int = 2
    noise_factor: float = 4.0  # moving threshold = max(verdict.moving_speed, factor * sigma_v)
    lag_search: float = 0.05  # s: robot-log lag searched in +-lag_search
    static_tolerance: float = 0.003  # m: calibration dwell detection (over ~0.2 s)
    min_dwell: float = 0.3  # s
    bridge_with_robot_log: bool = True  # fill gripper-target dropouts from the robot's log
    swap_max_jump: float = 0.5  # m

    def validate(self, where: str = "analysis") -> None:
        if self.registration not in ("hand_eye", "rigid_xy", "manual"):
            raise ValueError(f"{where}.registration: one of hand_eye, rigid_xy, manual")
        if not (self.rate_hz > 0 and self.velocity_window > 0 and self.noise_factor >= 0):
            raise ValueError(f"{where}: rate_hz, velocity_window must be > 0")


def _campaign_ims() -> ImsConfig:
    # Coverage for the §9 area, occasional short dropout bursts and one target-swap episode.
    return ImsConfig(dropout_rate_hz=0.03, swap_episodes=[[20.0, 20.6]])


@dc.dataclass
class ValidateConfig:
    """The whole campaign: the devices (recording side) and the analysis settings."""

    ims: ImsConfig = dc.field(default_factory=_campaign_ims)
    robot_log: RobotLogConfig = dc.field(default_factory=RobotLogConfig)
    calibration: CalibrationSession = dc.field(default_factory=CalibrationSession)
    analysis: AnalysisSettings = dc.field(default_factory=AnalysisSettings)

    def validate(self) -> None:
        self.ims.validate("validate.ims")
        self.robot_log.validate("validate.robot_log")
        self.calibration.validate("validate.calibration")
        self.analysis.validate("validate.analysis")


def load_validate_config(path: str | Path | None = None) -> ValidateConfig:
    config = ValidateConfig()
    if path is not None:
        from pydrake.common.yaml import yaml_load_typed

        config = yaml_load_typed(schema=ValidateConfig, filename=str(path), defaults=config,
                                 retain_map_defaults=True)
    config.validate()
    return config


# ---------------------------------------------------------------------------------------------
# Recording (simulation side)
# ---------------------------------------------------------------------------------------------


@dc.dataclass
class TrialLogs:
    """Everything the analysis may read: the raw IMS and robot logs of the calibration session
    and of the trial (layouts systems.ims.IMS_FIELDS and ROBOT_LOG_FIELDS)."""

    ims: np.ndarray
    robot: np.ndarray
    calibration_ims: np.ndarray
    calibration_robot: np.ndarray

    def save(self, path: str | Path) -> None:
        np.savez_compressed(path, **dc.asdict(self))

    @classmethod
    def load(cls, path: str | Path) -> "TrialLogs":
        with np.load(path) as data:
            return cls(**{f.name: data[f.name] for f in dc.fields(cls)})


def record_calibration(config: ValidateConfig, model_url: str | None = None):
    """Simulates the calibration session: the robot visits the poses (a kinematic trajectory)
    in front of the IMS. Returns (IMS rows, robot-log rows)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    import robot_models
    from ssm_diagram.models import make_robot_plant
    from systems.ims import add_ims
    from systems.robot_kinematics import RobotKinematics

    cal = config.calibration
    kinematics = RobotKinematics(make_robot_plant(model_url or robot_models.ROBOT_URL))
    times, knots = [], []
    t = 0.0
    for pose in cal.poses:
        for _ in range(2):
            times.append(t)
            knots.append(pose)
            t += cal.dwell if len(times) % 2 else cal.move
    times.append(t)
    knots.append(cal.poses[0])
    traj = PiecewisePolynomial.FirstOrderHold(np.array(times), np.array(knots).T)
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(traj, output_derivative_order=1))
    person = builder.AddSystem(ConstantVectorSource(
        [1.0, config.ims.person_id, cal.mannequin_xy[0], cal.mannequin_xy[1], 0.0, 0.0]))
    handles = add_ims(builder, source.get_output_port(), person.get_output_port(), kinematics,
                      1, config.ims, config.robot_log, session_start=cal.session_start)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(times[-1])
    return handles.records(simulator.get_context())


@dc.dataclass
class RecordedTrial:
    """A simulated trial: the logs for the analysis and, kept apart, the ground-truth summary
    of ssm-trial (for a cross-check column only; the analysis never sees it)."""

    logs: TrialLogs
    ground_truth_summary: dict
    wall_seconds: float


def trial_scenario(name: str, overrides: str | None = None, events: int | None = None,
                   mannequin_speed: float | None = None):
    """Loads a campaign scenario; optionally sets the number of approach events (the mannequin's
    repeat count, with the duration fitted to it) and the mannequin's approach speed."""
    from ssm_diagram.scenario import load_scenario
    from systems.people import PathTrajectory

    scenario = load_scenario(name, overrides)
    if scenario.people and (events is not None or mannequin_speed is not None):
        person = scenario.people[0]
        if events is not None:
            person.repeat = int(events)
        if mannequin_speed is not None:
            person.speeds = [float(mannequin_speed), *person.speeds[1:]]
        scenario.duration = PathTrajectory(person).end_time + 1.0
        scenario.validate()
    return scenario


def record_trial(scenario, config: ValidateConfig, *, duration: float | None = None,
                 calibration=None) -> RecordedTrial:
    """Simulates one trial with the IMS and the robot log in the diagram."""
    from experiments.trial import _log_arrays, analyse, summarise
    from ssm_diagram.builder import make_ssm_diagram
    from systems.ims import ims_callback

    if calibration is None:
        calibration = record_calibration(config, scenario.robot.model_url)
    ssm = make_ssm_diagram(scenario, prebuild_callback=ims_callback(config.ims,
                                                                    config.robot_log))
    simulator = ssm.create_simulator()
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.duration if duration is None else duration)
    wall = time.perf_counter() - start
    context = simulator.get_context()
    ims_rows, robot_rows = ssm.extra.records(context)
    # Ground truth, for the cross-check column only.
    series = analyse(scenario, ssm, _log_arrays(ssm, context))
    truth = summarise(scenario, series, wall)
    kinds = classify_violations(series["t"], series["tcp_velocity"], series["distance"],
                                scenario.ssm.human_margin + scenario.ssm.robot_margin,
                                scenario.verdict.moving_speed)
    truth["overshoots"] = sum(k["kind"] == OVERSHOOT for k in kinds)
    truth["restarts_inside_contact"] = sum(k["kind"] == RESTART for k in kinds)
    logs = TrialLogs(ims=ims_rows, robot=robot_rows, calibration_ims=calibration[0],
                     calibration_robot=calibration[1])
    return RecordedTrial(logs=logs, ground_truth_summary=truth, wall_seconds=wall)


# ---------------------------------------------------------------------------------------------
# Analysis (logs only)
# ---------------------------------------------------------------------------------------------


def clock_map(stamp, receive, reference: float) -> tuple[np.ndarray, dict]:
    """Device stamps on the common clock (seconds after `reference` NTP time).

    Fits receive - stamp = offset + rate_error * (stamp - stamp_0): App. C's mean offset plus a
    drift term. Returns the mapped times and the fit.
    """
    stamp = np.asarray(stamp, float)
    receive = np.asarray(receive, float)
    s0 = stamp[0]
    y = (receive - reference) - (stamp - s0)
    A = np.column_stack([np.ones_like(stamp), stamp - s0])
    (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    residual = y - A @ np.array([a, b])
    mean_offset = ia.epoch_offset(stamp, receive)
    return (stamp - s0) * (1.0 + b) + a, {
        "mean_offset_s": mean_offset, "offset_s": float(a + reference - s0),
        "drift_ppm": float(b * 1e6), "residual_std_s": float(np.std(residual)),
        "samples": int(stamp.size)}


def _ims_tracks(rows: np.ndarray, max_jump: float):
    """Gripper (N, 6: xyz rpy) and mannequin (N, 3) in the IMS frame, swaps undone."""
    g = rows[:, GRIPPER].copy()
    m = rows[:, MANNEQUIN].copy()
    g[g[:, 0] < 0.5, 1:] = np.nan
    m[m[:, 0] < 0.5, 1:] = np.nan
    _, _, swapped = ia.detect_target_swaps(g[:, 1:4], m[:, 1:4], max_jump=max_jump)
    g[swapped], m[swapped] = m[swapped].copy(), g[swapped].copy()
    return g[:, 1:7], m[:, 1:4], swapped


def pose_matrices(xyz, rpy) -> np.ndarray:
    xyz = np.asarray(xyz, float)
    rpy = np.asarray(rpy, float)
    out = np.full((xyz.shape[0], 4, 4), np.nan)
    for i in range(xyz.shape[0]):
        if np.all(np.isfinite(xyz[i])) and np.all(np.isfinite(rpy[i])):
            out[i] = ia.homogeneous(ia.rotation_rpy(*rpy[i]), xyz[i])
    return out


def _mean_pose(T: np.ndarray) -> np.ndarray:
    T = T[np.all(np.isfinite(T), axis=(1, 2))]
    return ia.homogeneous(ia.project_to_rotation(T[:, :3, :3].mean(axis=0)),
                          T[:, :3, 3].mean(axis=0))


def _static_windows(t: np.ndarray, xyz: np.ndarray, tol: float, min_dwell: float):
    """(t0, t1) spans where the reported position stays within tol over ~0.2 s."""
    half = max(1, round(0.1 / np.median(np.diff(t))))
    n = t.size
    static = np.zeros(n, bool)
    for k in range(half, n - half):
        static[k] = np.linalg.norm(xyz[k + half] - xyz[k - half]) < tol
    windows = []
    k = 0
    while k < n:
        if static[k]:
            j = k
            while j + 1 < n and static[j + 1]:
                j += 1
            if t[j] - t[k] >= min_dwell:
                windows.append((float(t[k]), float(t[j])))
            k = j + 1
        else:
            k += 1
    return windows


def calibrate_from_session(logs: TrialLogs, settings: AnalysisSettings) -> dict:
    """Hand-eye AX = ZB from the calibration session's static poses, and a rigid 3D track fit
    of the same session for comparison (which cannot absorb the TCP->target offset once the
    orientation varies)."""
    ims, robot = logs.calibration_ims, logs.calibration_robot
    reference = math.floor(float(np.nanmin(ims[:, IMS["receive"]])))
    t_i, clock_i = clock_map(ims[:, IMS["stamp"]], ims[:, IMS["receive"]], reference)
    t_r, clock_r = clock_map(robot[:, ROBOT_LOG["stamp"]], robot[:, ROBOT_LOG["receive"]],
                             reference)
    g, _, swapped = _ims_tracks(ims, settings.swap_max_jump)
    A_all = pose_matrices(robot[:, 2:5], robot[:, 5:8])
    B_all = pose_matrices(g[:, :3], g[:, 3:6])
    A, B = [], []
    for t0, t1 in _static_windows(t_r, robot[:, 2:5], settings.static_tolerance,
                                  settings.min_dwell):
        margin = 0.05
        ri = (t_r >= t0 + margin) & (t_r <= t1 - margin)
        ii = (t_i >= t0 + margin) & (t_i <= t1 - margin) & np.all(np.isfinite(g), axis=1)
        if ri.sum() >= 3 and ii.sum() >= 3:
            A.append(_mean_pose(A_all[ri]))
            B.append(_mean_pose(B_all[ii]))
    if len(A) < 3:
        raise ValueError(f"calibration session: only {len(A)} static poses found (need 3)")
    he = ia.calibrate_robot_world_hand_eye(np.array(A), np.array(B))
    # Rigid 3D fit of the moving session tracks (IMS target -> robot TCP).
    tc = ia.common_timebase(t_r, t_i, settings.rate_hz)
    r = ia.resample(t_r, robot[:, 2:5], tc)
    m = ia.resample(t_i, g[:, :3], tc)
    T_rigid = ia.fit_rigid_transform(m, r)
    he_target = ia.apply_transform(he.Z, m)
    robot_target = np.einsum("nij,j->ni", _resample_poses(t_r, A_all, tc), he.X[:, 3])[:, :3]
    manual_Z = settings.manual_ims_frame.matrix()
    manual_X = settings.manual_gripper_target.matrix()
    manual_target = np.einsum("nij,j->ni", _resample_poses(t_r, A_all, tc), manual_X[:, 3])[:, :3]
    return {
        "X": he.X, "Z": he.Z, "T_rigid3d": T_rigid, "n_poses": he.n_poses,
        "rank_deficient": he.rank_deficient,
        "rotation_residual_deg": he.rotation_residual_deg,
        "translation_residual_m": he.translation_residual_m,
        "clock_ims": clock_i, "clock_robot": clock_r, "swaps_repaired": int(swapped.sum()),
        "residuals": {
            "hand_eye": ia.registration_residuals(robot_target, he_target).as_dict(),
            "rigid3d_track_fit": ia.registration_residuals(
                r, ia.apply_transform(T_rigid, m)).as_dict(),
            "manual_overlay": ia.registration_residuals(
                manual_target, ia.apply_transform(manual_Z, m)).as_dict(),
        },
        "overhead": {"robot": robot_target[:, :2], "raw": m[:, :2], "hand_eye": he_target[:, :2],
                     "manual": ia.apply_transform(manual_Z, m)[:, :2]},
    }


def _resample_poses(t_src, T, t_dst) -> np.ndarray:
    """Linear interpolation of positions and of rotation matrices (re-orthonormalised)."""
    flat = ia.resample(t_src, T.reshape(T.shape[0], 16), t_dst).reshape(-1, 4, 4)
    for i in range(flat.shape[0]):
        if np.all(np.isfinite(flat[i])):
            flat[i, :3, :3] = ia.project_to_rotation(flat[i, :3, :3])
    return flat


def _derivative(t: np.ndarray, x: np.ndarray, window: float, polyorder: int) -> np.ndarray:
    """Savitzky-Golay derivative on a uniform grid, run by run between NaN gaps."""
    dt = float(np.median(np.diff(t)))
    n = max(polyorder + 2, round(window / dt) | 1)
    x = np.asarray(x, float)
    out = np.full(x.shape, np.nan)
    finite = np.all(np.isfinite(x.reshape(x.shape[0], -1)), axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], finite.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if b - a >= n:
            out[a:b] = savgol_filter(x[a:b], n, polyorder, deriv=1, delta=dt, axis=0)
    return out


def _velocity_noise(x: np.ndarray, t: np.ndarray, window: float, polyorder: int) -> dict:
    """White position noise from second differences (robust) and the derivative's noise."""
    d2 = np.diff(x, 2)
    d2 = d2[np.isfinite(d2)]
    sigma_p = float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0)) if (
        d2.size) else math.nan
    dt = float(np.median(np.diff(t)))
    n = max(polyorder + 2, round(window / dt) | 1)
    impulse = np.zeros(4 * n + 1)
    impulse[2 * n] = 1.0
    gain = float(np.linalg.norm(savgol_filter(impulse, n, polyorder, deriv=1, delta=dt)))
    return {"position_noise_m": sigma_p, "velocity_noise_mps": sigma_p * gain}


def _refine_lag(t_i, p_ims, t_r, p_robot, search: float) -> tuple[float, float]:
    """The shift of the robot log (s) that best matches the IMS track; and its RMS (m)."""
    best = (0.0, math.inf)
    moving = np.isfinite(p_ims).all(axis=1)
    for lag in np.arange(-search, search + 1e-9, 0.001):
        r = ia.resample(t_r + lag, p_robot, t_i)
        e = np.linalg.norm(r - p_ims, axis=1)[moving]
        e = e[np.isfinite(e)]
        if e.size:
            rms = float(np.sqrt(np.mean(e**2)))
            if rms < best[1]:
                best = (float(lag), rms)
    return best


def analyse_trial(logs: TrialLogs, scenario, settings: AnalysisSettings) -> dict:
    """The §9 analysis of one trial from its logs; returns the series, events and summary.

    Reads only ``logs`` and, from the scenario, the SSM parameters (scenario.ssm), the verdict
    settings (scenario.verdict) and the name.
    """
    ssm, verdict_cfg = scenario.ssm, scenario.verdict
    cal = calibrate_from_session(logs, settings)
    ims, robot = logs.ims, logs.robot
    reference = math.floor(float(np.nanmin(ims[:, IMS["receive"]])))
    t_i, clock_i = clock_map(ims[:, IMS["stamp"]], ims[:, IMS["receive"]], reference)
    t_r, clock_r = clock_map(robot[:, ROBOT_LOG["stamp"]], robot[:, ROBOT_LOG["receive"]],
                             reference)
    g_I, m_I, swapped = _ims_tracks(ims, settings.swap_max_jump)

    # Registration IMS -> robot.
    A = pose_matrices(robot[:, 2:5], robot[:, 5:8])
    robot_target = np.einsum("nij,j->ni", A, cal["X"][:, 3])[:, :3]
    # The residual lag is only observable while the robot moves.
    rail = robot[:, ROBOT_LOG["rail"]]
    lag = 0.0
    if np.ptp(rail) > 0.2:
        lag, _ = _refine_lag(t_i, ia.apply_transform(cal["Z"], g_I[:, :3]), t_r, robot_target,
                             settings.lag_search)
    t_r = t_r + lag
    tc = ia.common_timebase(t_i, t_r, settings.rate_hz)
    # The trial runs from the first to the last sight of the mannequin target: before it enters
    # (and after it leaves) there is no approach to judge, and a missing target there is not a
    # dropout.
    seen = t_i[np.all(np.isfinite(m_I), axis=1)]
    if seen.size < 2:
        raise ValueError(f"{scenario.name}: the IMS never saw the mannequin target")
    tc = tc[(tc >= seen[0]) & (tc <= seen[-1])]
    g_raw = ia.resample(t_i, g_I[:, :3], tc)
    m_raw = ia.resample(t_i, m_I, tc)
    r_target = ia.resample(t_r, robot_target, tc)
    r_tcp = ia.resample(t_r, robot[:, 2:5], tc)
    T_xy = ia.fit_rigid_transform(g_raw[:, :2], r_tcp[:, :2])
    transforms = {"hand_eye": cal["Z"], "manual": settings.manual_ims_frame.matrix()}
    registered = {k: ia.apply_transform(T, g_raw) for k, T in transforms.items()}
    manual_target = ia.resample(t_r, np.einsum(
        "nij,j->ni", A, settings.manual_gripper_target.matrix()[:, 3])[:, :3], tc)
    residuals = {
        "hand_eye": ia.registration_residuals(r_target, registered["hand_eye"]).as_dict(),
        "rigid_xy_track_fit": ia.registration_residuals(
            r_tcp[:, :2], ia.apply_transform(T_xy, g_raw[:, :2])).as_dict(),
        "manual_overlay": ia.registration_residuals(manual_target,
                                                    registered["manual"]).as_dict(),
    }
    if settings.registration == "rigid_xy":
        def to_robot(p):
            return np.column_stack([ia.apply_transform(T_xy, p[:, :2]), p[:, 2]])
    else:
        T = transforms[settings.registration]

        def to_robot(p):
            return ia.apply_transform(T, p)
    g = to_robot(g_raw)
    m = to_robot(m_raw)

    # Bridge gripper-target dropouts with the robot's own report of its target.
    bridged = np.zeros(tc.size, bool)
    if settings.bridge_with_robot_log:
        bridged = ~np.all(np.isfinite(g), axis=1) & np.all(np.isfinite(r_target), axis=1)
        g[bridged] = r_target[bridged]

    # Velocities, distance and thresholds.
    v_g = _derivative(tc, g[:, :2], settings.velocity_window, settings.velocity_polyorder)
    v_m = _derivative(tc, m[:, :2], settings.mannequin_velocity_window,
                      settings.velocity_polyorder)
    tcp_velocity = v_g[:, 0]  # signed, along the rail (robot x)
    robot_speed = np.linalg.norm(v_g, axis=1)
    human_speed = np.maximum(np.linalg.norm(v_m, axis=1), ssm.human_speed_floor)
    distance = np.linalg.norm(g[:, :2] - m[:, :2], axis=1)
    contact = ssm.human_margin + ssm.robot_margin
    if ssm.mode == "static":
        pause = np.full(tc.size, float(separation_distance(ssm.human_speed, ssm.robot_speed,
                                                           ssm)))
    else:
        pause = separation_distance(human_speed, robot_speed, ssm)
    noise = _velocity_noise(g_raw[:, 0], tc, settings.velocity_window,
                            settings.velocity_polyorder)
    moving = max(verdict_cfg.moving_speed, settings.noise_factor * noise["velocity_noise_mps"])
    finite_speed = robot_speed[np.isfinite(robot_speed)]
    max_closing = ssm.human_speed + (float(finite_speed.max()) if finite_speed.size else 0.0)
    t = tc - tc[0]
    events = detect_events(t, tcp_velocity, distance, pause, contact, moving_speed=moving,
                           merge_gap=verdict_cfg.merge_gap, max_closing_speed=max_closing)
    verdict = trial_verdict(t, tcp_velocity, distance, contact, moving,
                            max_closing_speed=max_closing)
    event_rows = _group_events(
        [_event_row(e, t, tcp_velocity, distance, pause, human_speed, contact, moving)
         for e in events], t, tcp_velocity, moving)
    violations = classify_violations(t, tcp_velocity, distance, contact, moving)
    summary = {
        "scenario": scenario.name, "mode": ssm.mode, "contact_threshold_m": contact,
        "violations": violations,
        "overshoots": sum(v["kind"] == OVERSHOOT for v in violations),
        "restarts_inside_contact": sum(v["kind"] == RESTART for v in violations),
        "max_overshoot_speed_mps": max(
            [v["max_speed"] for v in violations if v["kind"] == OVERSHOOT], default=0.0),
        "pause_threshold_static_m": float(separation_distance(ssm.human_speed, ssm.robot_speed,
                                                              ssm)),
        "verdict": verdict.verdict, "verdict_detail": verdict.as_dict(),
        "events": event_rows, "n_events": len(event_rows),
        "min_distance_m": _nanmin(distance),
        "max_tcp_speed_mps": _nanmax(np.abs(tcp_velocity)),
        "max_mannequin_speed_mps": _nanmax(np.linalg.norm(v_m, axis=1)),
        "moving_threshold_mps": moving, "noise": noise,
        "stopped_before_contact": all(r["stopped_before_contact"] for r in event_rows),
        "registration": {
            "used": settings.registration, "residuals": residuals,
            "calibration": {k: cal[k] for k in (
                "n_poses", "rank_deficient", "rotation_residual_deg", "translation_residual_m",
                "residuals", "clock_ims", "clock_robot")},
            "robot_log_lag_s": lag, "X_tcp_target": cal["X"], "Z_robot_ims": cal["Z"]},
        "clocks": {"reference_ntp_s": reference, "ims": clock_i, "robot": clock_r},
        "samples": {"ims": int(ims.shape[0]), "robot": int(robot.shape[0]),
                    "common": int(tc.size),
                    "ims_gripper_dropouts": int(np.sum(ims[:, IMS["g_valid"]] < 0.5)),
                    "ims_mannequin_dropouts": int(np.sum(ims[:, IMS["m_valid"]] < 0.5)),
                    "swaps_repaired": int(swapped.sum()), "bridged_from_robot_log":
                    int(bridged.sum())},
    }
    series = {"t": t, "tcp_velocity": tcp_velocity, "distance": distance,
              "pause_threshold": pause, "human_speed": human_speed, "robot_speed": robot_speed,
              "gripper_xy": g[:, :2], "mannequin_xy": m[:, :2], "bridged": bridged}
    overhead = {"robot": r_target[:, :2], "raw": g_raw[:, :2],
                "hand_eye": registered["hand_eye"][:, :2], "manual": registered["manual"][:, :2]}
    return {"summary": summary, "series": series, "overhead": overhead,
            "calibration_overhead": cal["overhead"]}


def _nanmin(x) -> float:
    x = np.asarray(x, float)
    return float(np.nanmin(x)) if np.isfinite(x).any() else math.nan


def _nanmax(x) -> float:
    x = np.asarray(x, float)
    return float(np.nanmax(x)) if np.isfinite(x).any() else math.nan


def _event_row(event, t, v, d, S, k_h, contact, moving) -> dict:
    row = event.as_dict()
    i0 = int(np.searchsorted(t, event.t_start))
    i1 = int(np.searchsorted(t, event.t_end, side="right"))
    ic = int(np.searchsorted(t, event.t_cross))
    below = np.flatnonzero(np.isfinite(d[i0:i1]) & (d[i0:i1] < contact))
    t_contact = float(t[i0 + below[0]]) if below.size else math.nan
    speed_contact = float(abs(v[i0 + below[0]])) if below.size else math.nan
    stopped = (not below.size) or (math.isfinite(event.t_rest) and event.t_rest <= t_contact)
    if not (math.isfinite(event.speed_at_cross) and event.speed_at_cross >= MIN_RAMP_SPEED):
        # Too little of the ramp is left after the crossing for a deceleration fit.
        row["deceleration"] = None
    row.update({
        "pause_threshold_at_cross": float(S[ic]) if ic < S.size else None,
        "mannequin_speed_at_cross": float(k_h[ic]) if ic < k_h.size else None,
        "t_contact": t_contact if math.isfinite(t_contact) else None,
        "speed_at_contact": speed_contact if math.isfinite(speed_contact) else None,
        "moving_at_contact": bool(math.isfinite(speed_contact) and speed_contact > moving),
        "stopped_before_contact": bool(stopped),
        "time_at_rest": (event.t_rest - event.t_cross) if math.isfinite(event.t_rest) else None,
    })
    return row


MIN_RAMP_SPEED = 0.2  # m/s: below this at the S crossing, no deceleration is reported
OVERSHOOT = "not stopped before contact"
RESTART = "restarted inside contact"


def classify_violations(t, v, d, contact: float, moving: float) -> list[dict]:
    """The runs where the robot moves below the contact threshold, and why.

    A run is an *overshoot* (NIST's 2.0 m/s failure) when the robot has not been at rest since
    the distance last came down through the contact threshold, and a *restart* when the robot
    was at rest inside the threshold and then moved again (a resume while too close).
    """
    speed = np.abs(np.asarray(v, float))
    d = np.asarray(d, float)
    at_rest = np.isfinite(speed) & (speed <= moving)
    inside = np.isfinite(d) & (d < contact)
    viol = np.isfinite(speed) & (speed > moving) & inside
    out = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], viol.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        before = np.arange(a)
        entry = before[~inside[:a]]
        entry = int(entry[-1]) if entry.size else -1
        rests = before[at_rest[:a] & inside[:a]]
        rest = int(rests[-1]) if rests.size else -1
        out.append({"t_start": float(t[a]), "t_end": float(t[b - 1]),
                    "kind": RESTART if rest > entry else OVERSHOOT,
                    "max_speed": float(np.max(speed[a:b])), "min_distance": float(np.min(d[a:b]))})
    return out


def _same_approach(prev: dict, row: dict, t, speed, moving: float) -> bool:
    """Whether an S crossing continues the previous event's stop rather than starting anew."""
    if prev["t_rest"] is not None:
        # Re-crossing while the robot stays at rest after the previous stop.
        span = speed[(t >= prev["t_rest"]) & (t <= row["t_cross"])]
        return bool(span.size) and bool(np.all(np.isfinite(span) & (span <= moving)))
    # The previous event ended while the robot was still braking: the same stop if the robot
    # only slowed down in between and the gap is short.
    span = speed[(t >= prev["t_end"]) & (t <= row["t_cross"])]
    v0 = prev["speed_at_cross"] or 0.0
    return (row["t_cross"] - prev["t_end"] < 1.0 and bool(span.size)
            and bool(np.all(np.isfinite(span) & (span <= v0 + moving)))
            and bool(np.all(np.diff(span) <= moving)))


def _group_events(rows: list[dict], t, v, moving: float) -> list[dict]:
    """Joins an S crossing to the previous event when it belongs to the same stop.

    With dynamic speeds S shrinks as the robot slows and grows again when the mannequin turns
    back (its speed, not its closing speed, enters eq. (1)), so one approach can cross S several
    times while the robot brakes or stays stopped. Such re-crossings belong to the same event.
    """
    speed = np.abs(np.asarray(v, float))
    grouped: list[dict] = []
    for row in rows:
        if grouped and _same_approach(grouped[-1], row, t, speed, moving):
            prev = grouped[-1]
            prev["t_end"] = row["t_end"]
            prev["recrossings"] += 1
            if prev["t_rest"] is None and row["t_rest"] is not None:
                prev["t_rest"] = row["t_rest"]
                prev["distance_at_rest"] = row["distance_at_rest"]
            if row["min_distance"] is not None and (
                    prev["min_distance"] is None or row["min_distance"] < prev["min_distance"]):
                prev["min_distance"] = row["min_distance"]
                prev["t_min_distance"] = row["t_min_distance"]
            if prev["t_contact"] is None and row["t_contact"] is not None:
                prev["t_contact"] = row["t_contact"]
                prev["speed_at_contact"] = row["speed_at_contact"]
                prev["moving_at_contact"] = row["moving_at_contact"]
            for key in ("moved_below_contact", "unresolved_gap"):
                prev[key] = bool(prev[key] or row[key])
            prev["gap_samples"] += row["gap_samples"]
            if row["verdict"] != "pass":
                prev["verdict"], prev["reason"] = row["verdict"], row["reason"]
            continue
        grouped.append({**row, "recrossings": 0})
    for index, row in enumerate(grouped):
        row["index"] = index
        if row["t_rest"] is not None:
            row["time_at_rest"] = row["t_rest"] - row["t_cross"]
        row["stopped_before_contact"] = bool(not row["moved_below_contact"] and (
            row["t_contact"] is None
            or (row["t_rest"] is not None and row["t_rest"] <= row["t_contact"])))
    return grouped


# ---------------------------------------------------------------------------------------------
# Plots
# ---------------------------------------------------------------------------------------------


def plot_trial_ims(series: dict, summary: dict, path: Path, title: str) -> None:
    """Figs. 8-13 style: the whole trial, then a close-up of the closest event."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = series["t"]
    contact = summary["contact_threshold_m"]

    def trace(ax, window=None):
        mask = np.ones(t.size, bool) if window is None else (t >= window[0]) & (t <= window[1])
        ax.plot(t[mask], series["tcp_velocity"][mask], "b-", lw=1.2, label="TCP velocity (m/s)")
        ax.axhline(0.0, color="b", lw=0.5, alpha=0.4)
        ax.set_xlabel("time (s, common clock)")
        ax.set_ylabel("TCP velocity (m/s)", color="b")
        ax2 = ax.twinx()
        ax2.plot(t[mask], series["distance"][mask], "r:", lw=1.6, label="Distance (m)")
        ax2.plot(t[mask], series["pause_threshold"][mask], "m--", lw=1.0,
                 label="Pause threshold (m)")
        ax2.axhline(contact, color="k", ls="-.", lw=1.0,
                    label=f"Contact threshold ({contact:.2f} m)")
        ax2.set_ylabel("distance (m)", color="r")
        d = series["distance"][mask]
        top = float(np.nanmax(d)) if np.isfinite(d).any() else 5.0
        ax2.set_ylim(0.0, min(max(top, 2.5) * 1.05, 6.5))
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax2.legend(h1 + h2, l1 + l2, loc="upper right", fontsize=7)
        return ax2

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 8))
    trace(top)
    top.set_title(f"{title}: IMS-measured, verdict {summary['verdict'].upper()}, "
                  f"min distance {summary['min_distance_m']:.2f} m")
    events = summary["events"]
    if events:
        # The close-up: the closest event among those with a stop from speed (Figs. 9, 11, 13),
        # else the closest.
        fast = [e for e in events if (e["speed_at_cross"] or 0.0) >= MIN_RAMP_SPEED
                and e["t_rest"] is not None] or events
        worst = min(fast, key=lambda e: e["min_distance"] if e["min_distance"] is not None
                    else math.inf)
        rest = worst["t_rest"] if worst["t_rest"] is not None else worst["t_cross"] + 2.0
        ax2 = trace(bottom, (worst["t_cross"] - 1.0, rest + 1.0))
        bottom.axvline(worst["t_cross"], color="g", ls="--")
        bottom.annotate("Issue stop (distance < S)", (worst["t_cross"], 0.94),
                        xycoords=("data", "axes fraction"), fontsize=8, color="g")
        if worst["t_contact"] is not None:
            bottom.axvline(worst["t_contact"], color="k", ls=":")
            bottom.annotate(f"contact threshold, |v| = {worst['speed_at_contact']:.2f} m/s",
                            (worst["t_contact"], 0.86), xycoords=("data", "axes fraction"),
                            fontsize=8)
        if worst["t_rest"] is not None:
            bottom.axvline(worst["t_rest"], color="k", ls="--")
            bottom.annotate("at rest", (worst["t_rest"], 0.02),
                            xycoords=("data", "axes fraction"), fontsize=8)
        ax2.set_title(f"Close-up of event {worst['index'] + 1}: reaction interval "
                      f"{_num(worst['reaction_interval'])} s, deceleration "
                      f"{_num(worst['deceleration'])} m/s², "
                      f"{'stopped' if worst['stopped_before_contact'] else 'NOT stopped'} "
                      "before contact")
    else:
        bottom.text(0.5, 0.5, "no approach events", ha="center", transform=bottom.transAxes)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _num(value, nd: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.{nd}f}"


# ---------------------------------------------------------------------------------------------
# The campaign
# ---------------------------------------------------------------------------------------------


@dc.dataclass
class Row:
    """One row of the campaign table: a shipped trial, possibly with parameter changes."""

    label: str
    trial: str
    overrides: str | None = None
    mannequin_speed: float | None = None
    tr_model: bool = False  # set T_R to this scenario's modelled pipeline latency (Fig. 2)
    note: str = ""


NIST_LATENCY = ("tracker: !OracleTracker {latency: 0.23}, robot: !SimRobot {status_latency: 0.2}",
                "track_timeout: 0.5, robot_timeout: 0.5")


def default_rows(trials, extras: bool) -> list[Row]:
    """The shipped trials, then (with extras) the dynamic_2p0 parameter changes."""
    rows = [Row(name, name) for name in trials]
    if not extras or "dynamic_2p0" not in trials:
        return rows
    slow, timeouts = NIST_LATENCY
    rows += [
        Row("2p0_brake_measured", "dynamic_2p0", "{ssm: {brake_speed: measured}}",
            note="B and T_B from the measured robot speed"),
        Row("2p0_TR_model", "dynamic_2p0", None, tr_model=True,
            note="T_R = the modelled pipeline latency, brake terms still at 0.5 m/s"),
        Row("2p0_TR_model_brake_measured", "dynamic_2p0", "{ssm: {brake_speed: measured}}",
            tr_model=True, note="T_R = modelled latency and B, T_B from the measured speed"),
        Row("2p0_nist_latency", "dynamic_2p0", f"{{{slow}, ssm: {{{timeouts}}}}}",
            note="pipeline slowed to NIST's (modelled T_R = 0.417 s, T_R used 0.41 s)"),
        Row("2p0_nist_latency_brake_measured", "dynamic_2p0",
            f"{{{slow}, ssm: {{{timeouts}, brake_speed: measured}}}}",
            note="NIST-like latency, B and T_B from the measured speed"),
        Row("2p0_nist_latency_TR_model_brake_measured", "dynamic_2p0",
            f"{{{slow}, ssm: {{{timeouts}, brake_speed: measured}}}}", tr_model=True,
            note="NIST-like latency, T_R = modelled latency, B and T_B measured"),
        Row("2p0_mannequin_2p0", "dynamic_2p0", None, 2.0,
            note="mannequin pushed at 2.0 m/s (ISO 13855's K_H)"),
        Row("2p0_mannequin_2p0_brake_measured", "dynamic_2p0",
            "{ssm: {brake_speed: measured}}", 2.0,
            note="mannequin at 2.0 m/s, B and T_B from the measured speed"),
        Row("2p0_resume_guard", "dynamic_2p0", "{ssm: {resume_hysteresis: 0.35}}",
            note="resume only once D >= S + 0.35 m (S at rest + 0.35 > C_R + C_H)"),
    ]
    return rows


def row_scenario(row: Row, events: int | None, overrides: str | None = None):
    """The scenario of a campaign row."""
    from ssm_diagram.timing import timing_budget

    merged = _merge_overrides(row.overrides, overrides) if overrides else row.overrides
    scenario = trial_scenario(row.trial, merged, events, row.mannequin_speed)
    if row.tr_model:
        t_r = math.ceil(1000.0 * timing_budget(scenario)["T_R_model_s"]) / 1000.0
        scenario.ssm.reaction_time = t_r
        scenario.validate()
    return scenario


def eq1_terms(ssm, K_H: float, K_R: float, *, T_R: float | None = None,
              brake_speed: str | None = None, A: float | None = None) -> dict:
    """The terms of eq. (1) for given speeds, optionally with T_R, brake speed or A replaced."""
    p = copy.deepcopy(ssm)
    if T_R is not None:
        p.reaction_time = T_R
    if brake_speed is not None:
        p.brake_speed = brake_speed
    if A is not None:
        p.deceleration = A
    v_b = p.robot_speed if (p.mode == "dynamic" and p.brake_speed == "programmed") else K_R
    T_B = v_b / p.deceleration
    B = v_b**2 / (2 * p.deceleration)
    C = p.human_margin + (p.robot_margin if p.robot_margin_in_separation else 0.0)
    terms = {"K_H (T_R + T_B)": K_H * (p.reaction_time + T_B), "K_R T_R": K_R * p.reaction_time,
             "B": B, "C": C}
    terms["S"] = sum(terms.values())
    terms.update({"T_R": p.reaction_time, "T_B": T_B, "brake speed": v_b})
    return terms


def explain_2p0(scenario, summary: dict, budget: dict) -> dict:
    """Why the 2.0 m/s trial does or does not stop before contact, in eq. (1) terms."""
    ssm = scenario.ssm
    K_R = scenario.interface.programmed_speed
    events = summary["events"]
    K_H = max([e["mannequin_speed_at_cross"] or 0.0 for e in events] or [1.0])
    A_robot = scenario.interface.stop_deceleration
    T_R_model = budget["T_R_model_s"]
    T_R_nist = 0.251 + 0.113  # App. B t_d + t_r
    columns = {
        "as run (T_R 0.41 s, brake at 0.5 m/s)": eq1_terms(ssm, K_H, K_R),
        "brake_speed measured": eq1_terms(ssm, K_H, K_R, brake_speed="measured"),
        "T_R = modelled": eq1_terms(ssm, K_H, K_R, T_R=T_R_model),
        "needed (modelled T_R, measured brake, robot A)": eq1_terms(
            ssm, K_H, K_R, T_R=T_R_model, brake_speed="measured", A=A_robot),
        "needed with NIST's T_R = t_d + t_r (0.364 s)": eq1_terms(
            ssm, K_H, K_R, T_R=T_R_nist, brake_speed="measured", A=A_robot),
    }
    return {"K_H": K_H, "K_R": K_R, "T_R_model": T_R_model, "T_R_nist": T_R_nist,
            "columns": columns}


def run_campaign(rows: list[Row], config: ValidateConfig, out: Path, *, events: int | None,
                 duration: float | None, overrides: str | None = None,
                 progress: bool = True) -> dict:
    from tqdm import tqdm

    from ssm_diagram.timing import timing_budget

    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    calibration = record_calibration(config)
    results = []
    for index, row in enumerate(tqdm(rows, desc="ssm-validate trials", unit="trial",
                                     disable=not progress)):
        scenario = row_scenario(row, events, overrides)
        trial_config = copy.deepcopy(config)
        trial_config.ims.seed = config.ims.seed + index
        recorded = record_trial(scenario, trial_config, duration=duration,
                                calibration=calibration)
        recorded.logs.save(out / f"{row.label}_logs.npz")
        # The analysis reads the saved logs back: nothing else crosses over.
        analysis = analyse_trial(TrialLogs.load(out / f"{row.label}_logs.npz"), scenario,
                                 config.analysis)
        s = analysis["summary"]
        plot_trial_ims(analysis["series"], s, out / f"{row.label}_trial.png", row.label)
        o = analysis["overhead"]
        ia.plot_overhead_xy(out / f"{row.label}_overhead.png", o["robot"], o["raw"],
                            o["hand_eye"], o["manual"],
                            title=f"{row.label}: gripper target, overhead XY (0.5 m grid)")
        if index == 0:
            c = analysis["calibration_overhead"]
            ia.plot_overhead_xy(out / "calibration_overhead.png", c["robot"], c["raw"],
                                c["hand_eye"], c["manual"],
                                title="Calibration session: overhead XY (0.5 m grid)")
        truth = recorded.ground_truth_summary
        results.append({
            "row": dc.asdict(row), "summary": s, "timing_budget": timing_budget(scenario),
            "programmed_speed_mps": scenario.interface.programmed_speed,
            "brake_speed": scenario.ssm.brake_speed, "T_R_used_s": scenario.ssm.reaction_time,
            "mannequin_speeds": scenario.people[0].speeds if scenario.people else [],
            "ground_truth_check": {"verdict": truth["verdict"],
                                   "min_separation_m": truth["min_separation_m"],
                                   "events": len(truth["events"]),
                                   "overshoots": truth["overshoots"],
                                   "restarts_inside_contact": truth["restarts_inside_contact"]},
            "sim_wall_seconds": recorded.wall_seconds,
            "explain": explain_2p0(scenario, s, timing_budget(scenario))
            if scenario.interface.programmed_speed >= 2.0 else None,
        })
    campaign = {"rows": results, "wall_seconds": time.perf_counter() - start,
                "events_per_trial": events, "duration_override": duration}
    (out / "campaign.json").write_text(json.dumps(_jsonable(campaign), indent=2) + "\n")
    (out / "campaign.md").write_text(campaign_markdown(campaign))
    (out / "summary.md").write_text(summary_markdown(campaign))
    return campaign


def _merge_overrides(a: str | None, b: str) -> str:
    from pydrake.common.yaml import yaml_load_data

    def merge(x, y):
        if isinstance(x, dict) and isinstance(y, dict):
            z = dict(x)
            for k, v in y.items():
                z[k] = merge(x.get(k), v) if k in x else v
            return z
        return y

    if not a:
        return b
    return json.dumps(merge(yaml_load_data(a), yaml_load_data(b)))


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, float | np.floating):
        return None if not math.isfinite(value) else float(value)
    if isinstance(value, np.integer | np.bool_):
        return value.item()
    return value


def _agg(values, fn=np.mean, nd=3) -> str:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return f"{fn(v):.{nd}f}" if v else "n/a"


def _truth_cell(g: dict) -> str:
    if "overshoots" not in g:
        return g["verdict"]
    return (f"{g['verdict']} ({g['overshoots']} overshoots, {g['restarts_inside_contact']} "
            f"restarts; min {g['min_separation_m']:.2f} m)")


def campaign_markdown(campaign: dict) -> str:
    out = ["# §9 campaign, IMS-measured", "",
           ("| row | mode | robot speed (m/s) | brake speed | T_R used / modelled (s) | events | "
           "verdict | min distance (m) | reaction interval (s) | deceleration (m/s²) | "
           "stopped before contact | overshoots (max speed, m/s) | restarts inside contact | "
           "ground-truth verdict |"),
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in campaign["rows"]:
        s = r["summary"]
        ev = s["events"]
        stopped = sum(e["stopped_before_contact"] for e in ev)
        out.append(
            f"| {r['row']['label']} | {s['mode']} | {r['programmed_speed_mps']:.1f} | "
            f"{r['brake_speed']} | {r['T_R_used_s']:.3f} / "
            f"{r['timing_budget']['T_R_model_s']:.3f} | {len(ev)} | "
            f"**{s['verdict'].upper()}** | {s['min_distance_m']:.3f} | "
            f"{_agg([e['reaction_interval'] for e in ev])} | "
            f"{_agg([e['deceleration'] for e in ev], nd=2)} | {stopped}/{len(ev)} | "
            f"{s['overshoots']} ({s['max_overshoot_speed_mps']:.2f}) | "
            f"{s['restarts_inside_contact']} | {_truth_cell(r['ground_truth_check'])} |")
    out += ["", ("Distances are gripper target to mannequin target (XY), as in §9. Reaction "
            "interval (S crossing to 95 % of the speed) and deceleration are means over the events "
            "where they exist. *Overshoot*: the robot was still moving when the distance reached "
            "the contact threshold C_R + C_H (NIST's 2.0 m/s failure). *Restart*: the robot, at "
            "rest inside the contact threshold, moved again (dynamic S at rest is below the "
            "contact threshold when C = C_H, as §9 prints it). Ground truth is the simulator's own "
            "verdict (ssm-trial: min over all four robot points, not just the gripper), shown "
            "only as a cross-check; the IMS analysis never reads it."),
            "", "## Events", "",
            ("| row | event | t cross (s) | K_H at cross (m/s) | speed at cross (m/s) | S at cross (m) "
            "| reaction (s) | decel (m/s²) | time to rest (s) | min distance (m) | "
            "speed at contact (m/s) | stopped before contact | verdict |"),
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in campaign["rows"]:
        for e in r["summary"]["events"]:
            out.append(
                f"| {r['row']['label']} | {e['index'] + 1} | {_num(e['t_cross'], 2)} | "
                f"{_num(e['mannequin_speed_at_cross'], 2)} | {_num(e['speed_at_cross'], 2)} | "
                f"{_num(e['pause_threshold_at_cross'], 2)} | {_num(e['reaction_interval'])} | "
                f"{_num(e['deceleration'], 2)} | {_num(e['time_at_rest'])} | "
                f"{_num(e['min_distance'])} | {_num(e['speed_at_contact'])} | "
                f"{'yes' if e['stopped_before_contact'] else 'NO'} | {e['verdict']} |")
    out += ["", "## Violations (robot moving below the contact threshold)", "",
            "| row | from (s) | to (s) | kind | max speed (m/s) | min distance (m) |",
            "|---|---|---|---|---|---|"]
    for r in campaign["rows"]:
        for v in r["summary"]["violations"]:
            out.append(f"| {r['row']['label']} | {v['t_start']:.2f} | {v['t_end']:.2f} | "
                       f"{v['kind']} | {v['max_speed']:.3f} | {v['min_distance']:.3f} |")
    return "\n".join(out) + "\n"


def summary_markdown(campaign: dict) -> str:
    rows = campaign["rows"]
    out = ["# ssm-validate: NISTIR 7851 §9 campaign from the IMS logs", "",
           (f"{len(rows)} trials in {campaign['wall_seconds']:.0f} s wall. The analysis read only "
           "the IMS log, the robot's own log and the scenario's SSM parameters "
           "(`analyse_trial(logs, scenario, settings)`; the logs are the `*_logs.npz` files)."),
           "", campaign_markdown(campaign).split("\n## Events")[0].split("\n", 2)[2], "",
           ("Full per-event table: [campaign.md](campaign.md); data: "
           "[campaign.json](campaign.json)."), "", "## Plots", ""]
    for r in rows:
        label = r["row"]["label"]
        note = f" ({r['row']['note']})" if r["row"]["note"] else ""
        out.append(f"- {label}{note}: [trial]({label}_trial.png), "
                   f"[overhead]({label}_overhead.png)")
    out += ["- calibration session: [overhead](calibration_overhead.png)", ""]
    first = rows[0]["summary"]["registration"]
    cal = first["calibration"]
    out += ["## IMS registration (App. C)", "",
            f"Hand-eye AX = ZB from {cal['n_poses']} static calibration poses: rotation "
            f"residual {cal['rotation_residual_deg']:.2f}°, translation residual "
            f"{100 * cal['translation_residual_m']:.1f} cm. Calibration-session residuals: " +
            ", ".join(f"{k} mean {100 * v['mean']:.1f} / max {100 * v['max']:.1f} cm"
                      for k, v in cal["residuals"].items()) + ".", "",
            ("| row | hand-eye mean / max (cm) | rigid XY track fit mean / max (cm) | "
            "manual overlay mean / max (cm) | robot-log lag (ms) | IMS drift (ppm) | swaps "
            "repaired | gripper dropouts bridged |"), "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        reg = r["summary"]["registration"]
        res = reg["residuals"]
        out.append(
            f"| {r['row']['label']} | " + " | ".join(
                f"{100 * res[k]['mean']:.1f} / {100 * res[k]['max']:.1f}"
                for k in ("hand_eye", "rigid_xy_track_fit", "manual_overlay")) +
            f" | {1000 * reg['robot_log_lag_s']:.0f} | "
            f"{r['summary']['clocks']['ims']['drift_ppm']:.1f} | "
            f"{r['summary']['samples']['swaps_repaired']} | "
            f"{r['summary']['samples']['bridged_from_robot_log']} |")
    out += ["", ("The §9 trial holds the wrist still, so AX = ZB cannot be solved from the trial "
            "itself (every R_A is equal); the calibration session shows the IMS eight wrist "
            "orientations first. The rigid XY track fit absorbs the TCP→target offset; the "
            "manual overlay is the hand-entered frame in the analysis settings. The residual "
            "is dominated by the IMS's smooth error field (max error ~5 cm, App. C: 5.3 cm). "
            "The robot-log lag is the difference of the two links' mean latencies, which an "
            "epoch offset cannot separate from the epoch."), ""]
    out += _explain_section(rows)
    return "\n".join(out) + "\n"


def _row_outcome(r: dict) -> str:
    s = r["summary"]
    ev = s["events"]
    return (f"{s['verdict'].upper()}: {sum(e['stopped_before_contact'] for e in ev)}/{len(ev)} "
            f"events stopped before contact, {s['overshoots']} overshoot(s) (max "
            f"{s['max_overshoot_speed_mps']:.2f} m/s), {s['restarts_inside_contact']} restart(s) "
            f"inside contact, min distance {s['min_distance_m']:.3f} m")


def _explain_section(rows) -> list[str]:
    by_label = {r["row"]["label"]: r for r in rows}
    base = by_label.get("dynamic_2p0")
    if base is None or base["explain"] is None:
        return []
    ex = base["explain"]
    b = base["timing_budget"]
    cols = list(ex["columns"].values())
    used, needed, nist_needed = cols[0]["S"], cols[3]["S"], cols[4]["S"]
    margin_back = (ex["K_H"] + ex["K_R"]) * b["T_R_margin_s"]
    shortfall = cols[1]["S"] - cols[0]["S"]
    out = ["## Why 2.0 m/s does (or does not) stop before contact", "",
           ("NISTIR's robot was not fully stopped at 2.0 m/s (§9, Fig. 13). Ours, as shipped: "
           f"{_row_outcome(base)}."), "",
           (f"**Timing budget** (ssm_diagram.timing, Fig. 2): human path {b['human_path_s']:.3f} "
           f"s, robot path {b['robot_path_s']:.3f} s, common path {b['common_path_s']:.3f} s, so "
           f"T_R,model = {b['T_R_model_s']:.3f} s against T_R = {b['T_R_used_s']:.2f} s in eq. "
           f"(1) (margin {b['T_R_margin_s']:+.3f} s); T_B,model = {b['T_B_model_s']:.2f} s at "
           f"2.0 m/s against T_B = {b['T_B_used_s']:.2f} s in eq. (1), because dynamic_2p0 uses "
           "brake_speed programmed (B and T_B at K_R = 0.5 m/s, the report's dynamic equation)."),
           "", (f"**Eq. (1)** at K_H = {ex['K_H']:.2f} m/s (the fastest IMS-measured mannequin "
           f"speed at an S crossing) and K_R = {ex['K_R']:.1f} m/s:"), "",
           "| term (m) | " + " | ".join(ex["columns"]) + " |",
           "|---|" + "---|" * len(ex["columns"])]
    for term in ("K_H (T_R + T_B)", "K_R T_R", "B", "C", "S", "T_R", "T_B"):
        out.append(f"| {term} | " + " | ".join(f"{c[term]:.3f}" for c in ex["columns"].values())
                   + " |")
    out += ["", (f"The programmed brake speed under-counts S by {shortfall:.3f} m at 2.0 m/s "
            f"(B by {cols[1]['B'] - cols[0]['B']:.3f} m, K_H·T_B by "
            f"{cols[1]['K_H (T_R + T_B)'] - cols[0]['K_H (T_R + T_B)']:.3f} m). Our pipeline is "
            f"{b['T_R_margin_s']:.3f} s faster than the 0.41 s eq. (1) assumes, which gives back "
            f"(K_H + K_R)·{b['T_R_margin_s']:.3f} = {margin_back:.3f} m: the robot needs "
            f"{needed:.3f} m and gets S = {used:.3f} m ({used - needed:+.3f} m). NIST's chain "
            f"took t_d + t_r = {ex['T_R_nist']:.3f} s (App. B), nearly all of its 0.41 s, so "
            f"nothing paid for the brake shortfall: the robot needed {nist_needed:.3f} m "
            f"({used - nist_needed:+.3f} m against S), which is NIST's overshoot."), ""]
    if "2p0_nist_latency" in by_label:
        nl = by_label["2p0_nist_latency"]
        out += [(f"Slowing our pipeline to NIST's (row 2p0_nist_latency, T_R,model = "
                f"{nl['timing_budget']['T_R_model_s']:.3f} s) gives, by the IMS: "
                f"{_row_outcome(nl)}; by the ground truth (all four robot points): "
                f"{_truth_cell(nl['ground_truth_check'])}."), ""]
    out += [("Two geometric effects hide part of the shortfall in the shipped trial: the robot "
            "reverses on a 2 m rail at 2 m/s², a triangular profile that reaches 2.0 m/s only "
            "mid-rail (see the speeds at the S crossings), and the controller stops on the "
            "closest robot circle, which in our nominal posture is the elbow (y = 0.99 m, the "
            "TCP is at y = 0.65 m), so it stops earlier than the gripper-target distance plotted "
            "here suggests (many IMS reaction intervals are 0: the robot is already slowing when "
            "the gripper distance crosses S)."), "", "### The parameter changes", "",
            "| row | change | T_R used / modelled (s) | IMS outcome | ground truth |",
            "|---|---|---|---|---|"]
    for r in rows:
        if r["row"]["trial"] != "dynamic_2p0":
            continue
        out.append(f"| {r['row']['label']} | {r['row']['note'] or 'as shipped'} | "
                   f"{r['T_R_used_s']:.3f} / {r['timing_budget']['T_R_model_s']:.3f} | "
                   f"{_row_outcome(r)} | {_truth_cell(r['ground_truth_check'])} |")
    out += ["", "### Restarts inside the contact threshold", "",
            ("In dynamic mode with C = C_H (the §9 print), S at rest is K_H (T_R + T_B) + C_H, "
            "below C_R + C_H = 1.15 m once the mannequin stands still, so the controller can "
            "resume (after resume_hysteresis 0.1 m and the 1 s dwell) while the robot is inside "
            "the contact threshold; the robot then moves below contact, which §9 counts as a "
            "failure. The ground-truth column sees this more often than the IMS because the "
            "elbow is closer to the mannequin than the gripper target. A fix is to require "
            "D >= max(S, C_R + C_H) + hysteresis before a resume (SsmControllerCore._decide); "
            "row 2p0_resume_guard approximates it with resume_hysteresis 0.35 m.")]
    if "2p0_resume_guard" in by_label:
        g = by_label["2p0_resume_guard"]
        out += ["", (f"2p0_resume_guard: {_row_outcome(g)}; ground truth "
                f"{_truth_cell(g['ground_truth_check'])}.")]
    out += ["", "### Mannequin speed", ""]
    for label in ("2p0_mannequin_2p0", "2p0_mannequin_2p0_brake_measured"):
        if label in by_label:
            out.append(f"- {label}: {_row_outcome(by_label[label])}.")
    out += ["", ("K_H multiplies T_R + T_B: the programmed brake speed's T_B shortfall (0.3 s at "
            "2.0 m/s) costs K_H·0.3 m, so it doubles when the mannequin is pushed at the ISO "
            "13855 speed, while the shipped §9 scenario pushes it at 1.0 m/s. Proposed scenario "
            "change (not applied):"), "", "```diff", "--- ssm_diagram/scenarios/dynamic_2p0.yaml",
            "+++ ssm_diagram/scenarios/dynamic_2p0.yaml", "@@", " interface:",
            "   programmed_speed: 2.0", "+people:",
            "+  - {id: 1, kind: mannequin, start_time: 2.0,",
            "+     waypoints: [[0.0, 5.0], [0.0, 1.6], [0.0, 5.0]],",
            "+     speeds: [2.0, 1.0], dwells: [1.5, 2.0], acceleration: 3.0, repeat: 4}",
            "```", ""]
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="ssm-validate", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/validate"))
    parser.add_argument("--trials", default=",".join(DEFAULT_TRIALS),
                        help="comma-separated shipped scenario names")
    parser.add_argument("--events", type=int, default=4, help="approach events per trial")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds per trial (default: fitted to --events)")
    parser.add_argument("--config", default=None, help="ValidateConfig YAML (IMS, analysis)")
    parser.add_argument("--set", dest="overrides", default=None,
                        help="YAML scenario overrides applied to every trial")
    parser.add_argument("--no-extras", action="store_true",
                        help="skip the extra dynamic_2p0 rows (parameter changes)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    config = load_validate_config(args.config)
    trials = [t.strip() for t in args.trials.split(",") if t.strip()]
    rows = default_rows(trials, not args.no_extras)
    campaign = run_campaign(rows, config, args.out, events=args.events, duration=args.duration,
                            overrides=args.overrides)
    print(campaign_markdown(campaign).split("\n## Events")[0])
    print(f"wrote {args.out / 'summary.md'} ({campaign['wall_seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
