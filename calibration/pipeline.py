"""End-to-end hand-eye calibration: samples in, a checked ``HandEyeResult`` (and file) out.

Pipeline: detect corners -> board pose and RMS per view (bad views rejected and reported) -> screen the
robot motions (degenerate sets refused) -> every OpenCV closed form -> the one that reprojects best seeds
the joint refinement -> views inconsistent with the solution are dropped once -> leave-one-out and
bootstrap -> quality checks -> file (only if they pass).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from calibration import HandEyeMode, check_mode
from calibration.board import BoardSpec
from calibration.detect import BoardView, pooled_corner_noise
from calibration.errors import InvalidSampleError
from calibration.joint import JointProblem, drop_outliers, usable_views
from calibration.refine import Refinement, RobotPoseNoise
from calibration.reports import MotionSummary, RejectedView, method_reports, view_reports
from calibration.result import HandEyeResult, QualityLimits, quality_failures
from calibration.samples import BoardObservation, CalibrationSample, detect_samples, pose_problem
from calibration.solvers import ClosedFormChoice, MotionScreen, best_closed_form
from calibration.uncertainty import bootstrap, leave_one_out
from hardware.config import StrictModel
from hardware.types import CameraIntrinsics


class SolverSettings(StrictModel):
    """Thresholds and options of the solve."""

    min_corners: int = Field(default=8, ge=4)
    max_view_rms_px: float = Field(default=1.0, gt=0.0)
    corner_noise_px: float | None = Field(
        default=None, gt=0.0, description="None: estimate from the PnP residuals"
    )
    robot_noise: RobotPoseNoise = RobotPoseNoise()
    loss: Literal["linear", "soft_l1", "huber"] = "linear"
    reject_outliers: bool = True
    outlier_factor: float = Field(default=3.0, gt=1.0)
    bootstrap_resamples: int = Field(default=100, ge=0)
    confidence_level: float = Field(default=0.95, gt=0.5, lt=1.0)
    leave_one_out: bool = True
    seed: int = 0
    limits: QualityLimits = QualityLimits()


@dataclass(frozen=True)
class FileIdentity:
    """What the calibration file records about the devices and frame names besides the transform."""

    camera_serial: str = ""
    robot_serial: str = ""
    camera_frame: str = "camera"


def calibrate(
    samples: Sequence[CalibrationSample],
    *,
    mode: HandEyeMode,
    board: BoardSpec,
    intrinsics: CameraIntrinsics,
    settings: SolverSettings | None = None,
    camera_serial: str = "",
    robot_serial: str = "",
    camera_frame: str = "camera",
    output: str | Path | None = None,
) -> HandEyeResult:
    """Calibrate from images and flange poses; write ``output`` only if the result passes its checks.

    Args:
        samples: captures (image + T_base_flange).
        mode: ``eye_in_hand`` (solves T_flange_cam) or ``eye_to_hand`` (solves T_base_cam).
        board: the target.
        intrinsics: colour intrinsics the images were taken with.
        settings: thresholds and options.
        camera_serial: recorded in the file.
        robot_serial: recorded in the file.
        camera_frame: name of the camera optical frame in the file.
        output: calibration file to write (``.yaml`` or ``.json``).

    Raises:
        InvalidSampleError: NaN / non-rigid poses, or images that do not match the intrinsics.
        BoardNotFoundError, TooFewViewsError, DegenerateMotionError, SolverError: see ``solve_hand_eye``.
        QualityCheckError: if ``output`` is given and the result fails its checks (nothing is written).
    """
    for index, sample in enumerate(samples):
        pose_problem(sample.T_base_flange, f"sample {index} (stamp {sample.stamp}): T_base_flange")
        if sample.image.shape[:2] != (intrinsics.height, intrinsics.width):
            raise InvalidSampleError(
                f"sample {index}: image is {sample.image.shape[1]} x {sample.image.shape[0]} but the "
                f"intrinsics are for {intrinsics.width} x {intrinsics.height}"
            )
    return solve_hand_eye(
        detect_samples(samples, board),
        mode=mode,
        board=board,
        intrinsics=intrinsics,
        settings=settings,
        camera_serial=camera_serial,
        robot_serial=robot_serial,
        camera_frame=camera_frame,
        output=output,
    )


def solve_hand_eye(
    observations: Sequence[BoardObservation],
    *,
    mode: HandEyeMode,
    board: BoardSpec,
    intrinsics: CameraIntrinsics,
    settings: SolverSettings | None = None,
    camera_serial: str = "",
    robot_serial: str = "",
    camera_frame: str = "camera",
    output: str | Path | None = None,
) -> HandEyeResult:
    """Calibrate from detected corners (the part of ``calibrate`` after detection).

    Raises:
        InvalidSampleError: if a flange pose is NaN or not rigid.
        BoardNotFoundError: if no observation has any corner.
        TooFewViewsError: if fewer than 3 views survive.
        DegenerateMotionError: if the motions cannot determine the mount (the message says what to add).
        SolverError: if no closed form is valid or the refinement fails.
        QualityCheckError: if ``output`` is given and the result fails its checks.
    """
    check_mode(mode)
    cfg = settings or SolverSettings()
    for index, obs in enumerate(observations):
        pose_problem(obs.T_base_flange, f"sample {index} (stamp {obs.stamp}): T_base_flange")
    used, views, rejected = usable_views(
        observations, intrinsics, min_corners=cfg.min_corners, max_view_rms_px=cfg.max_view_rms_px
    )
    problem = _joint_problem(mode, [observations[i] for i in used], views, intrinsics, cfg)
    everything = list(range(len(used)))
    screen = problem.screen(everything)
    initial = best_closed_form(mode, flange=problem.flange, views=views, screen=screen, K=problem.K)
    active, fit, screen = drop_outliers(
        problem,
        problem.fit(everything, initial.X, initial.Y),
        screen,
        used=used,
        observations=observations,
        rejected=rejected,
        max_view_rms_px=cfg.max_view_rms_px,
        factor=cfg.outlier_factor if cfg.reject_outliers else None,
    )
    result = _result(
        problem,
        fit,
        settings=cfg,
        initial=initial,
        screen=screen,
        used=used,
        active=active,
        observations=observations,
        rejected=rejected,
        board=board,
        intrinsics=intrinsics,
        identity=FileIdentity(camera_serial, robot_serial, camera_frame),
    )
    if output is not None:
        result.save(output)
    return result


def _joint_problem(
    mode: HandEyeMode,
    observations: Sequence[BoardObservation],
    views: Sequence[BoardView],
    intrinsics: CameraIntrinsics,
    cfg: SolverSettings,
) -> JointProblem:
    """The joint refinement problem of the usable ``views`` and their ``observations`` (same order)."""
    return JointProblem(
        mode=mode,
        flange=[np.asarray(o.T_base_flange, dtype=np.float64) for o in observations],
        detections=[v.detection for v in views],
        K=intrinsics.matrix,
        sigma_px=cfg.corner_noise_px if cfg.corner_noise_px is not None else pooled_corner_noise(views),
        robot_noise=cfg.robot_noise,
        loss=cfg.loss,
    )


def _result(
    problem: JointProblem,
    fit: Refinement,
    *,
    settings: SolverSettings,
    initial: ClosedFormChoice,
    screen: MotionScreen,
    used: Sequence[int],
    active: Sequence[int],
    observations: Sequence[BoardObservation],
    rejected: Sequence[RejectedView],
    board: BoardSpec,
    intrinsics: CameraIntrinsics,
    identity: FileIdentity,
) -> HandEyeResult:
    """The result of the final fit on the ``active`` views, with its uncertainty and quality checks.

    ``used`` maps the usable views to observation indices; ``active`` indexes the usable views.
    """
    cfg = settings
    indices = [used[k] for k in active]
    refit = problem.refit(active, fit)

    result = HandEyeResult(
        mode=problem.mode,
        X=fit.X,
        Y=fit.Y,
        method=f"joint refinement of reprojection error with a robot pose prior, from {initial.best}",
        initial_method=initial.best,
        rms_px=fit.rms_px,
        sigma_translation_mm=tuple(float(v) for v in fit.X_sigma[3:] * 1000.0),
        sigma_rotation_deg=tuple(float(v) for v in np.degrees(fit.X_sigma[:3])),
        views=view_reports(
            fit,
            indices=indices,
            stamps=[observations[i].stamp for i in indices],
            corners=[problem.detections[k].count for k in active],
        ),
        rejected=tuple(sorted(rejected, key=lambda r: r.index)),
        closed_form=method_reports(initial.estimates, initial.median_rms, fit.X),
        motion=MotionSummary.from_screen(screen),
        intrinsics=intrinsics,
        board=board,
        robot_noise=cfg.robot_noise,
        corner_sigma_px=problem.sigma_px,
        leave_one_out=leave_one_out(refit, len(active), fit.X) if cfg.leave_one_out else None,
        confidence=bootstrap(
            refit,
            len(active),
            fit.X,
            resamples=cfg.bootstrap_resamples,
            level=cfg.confidence_level,
            seed=cfg.seed,
        ),
        camera_frame=identity.camera_frame,
        camera_serial=identity.camera_serial,
        robot_serial=identity.robot_serial,
        limits=cfg.limits,
    )
    return replace(result, failures=quality_failures(result, cfg.limits))
