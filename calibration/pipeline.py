"""End-to-end hand-eye calibration from images: samples in, a checked ``HandEyeResult`` (and file) out.

Pipeline: detect corners -> move them to ideal pinhole pixels (lens distortion) -> board pose, its RMS and
its covariance per view (bad views rejected and reported) -> the shared solve of ``calibration.solve``
(screening, closed forms, predicted error, robust fit, outliers, noise estimate, uncertainty) -> file
(only if it passes). Pose pairs from the user's own detector enter the same solve through
``calibration.pairs``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

from calibration import HandEyeMode, check_mode
from calibration.board import BoardSpec
from calibration.detect import BoardView, pooled_corner_noise
from calibration.errors import InvalidSampleError
from calibration.joint import Corners, JointProblem, usable_views
from calibration.lens import LensDistortion, undistort_observations
from calibration.measurements import board_centre, image_pose_views
from calibration.result import HandEyeResult
from calibration.samples import BoardObservation, CalibrationSample, detect_samples, pose_problem
from calibration.settings import SolverSettings
from calibration.solve import FileIdentity, SolveOptions, ViewSource, solve_and_save, solver_settings
from hardware.types import CameraIntrinsics

if TYPE_CHECKING:
    from typing_extensions import Unpack  # typing.Unpack from Python 3.11; read by the type checker only

__all__ = ["FileIdentity", "SolveOptions", "SolverSettings", "calibrate", "solve_hand_eye"]


def calibrate(
    samples: Sequence[CalibrationSample],
    *,
    mode: HandEyeMode,
    board: BoardSpec,
    intrinsics: CameraIntrinsics,
    distortion: LensDistortion | None = None,
    **options: Unpack[SolveOptions],
) -> HandEyeResult:
    """Calibrate from images and flange poses; write ``output`` only if the result passes its checks.

    Args:
        samples: captures (image + T_base_flange).
        mode: ``eye_in_hand`` (solves T_flange_cam) or ``eye_to_hand`` (solves T_base_cam).
        board: the target.
        intrinsics: colour intrinsics the images were taken with.
        distortion: the lens distortion of the images (None: a pinhole camera).
        **options: settings, camera_serial, robot_serial, camera_frame, output, progress
            (see :class:`calibration.solve.SolveOptions`).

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
    progress = options.get("progress")
    if progress is not None:
        progress(f"detecting the board in {len(samples)} images")
    return solve_hand_eye(
        detect_samples(samples, board),
        mode=mode,
        board=board,
        intrinsics=intrinsics,
        distortion=distortion,
        **options,
    )


def solve_hand_eye(
    observations: Sequence[BoardObservation],
    *,
    mode: HandEyeMode,
    board: BoardSpec,
    intrinsics: CameraIntrinsics,
    distortion: LensDistortion | None = None,
    **options: Unpack[SolveOptions],
) -> HandEyeResult:
    """Calibrate from detected corners (the part of ``calibrate`` after detection; the same options).

    Raises:
        InvalidSampleError: if a flange pose is NaN or not rigid.
        BoardNotFoundError: if no observation has any corner.
        TooFewViewsError: if fewer than 3 views survive.
        DegenerateMotionError: if the motions cannot determine the mount, or are predicted to miss the
            limits (the message says which rotations to add).
        SolverError: if no closed form is valid or the fit fails.
        QualityCheckError: if ``output`` is given and the result fails its checks.
    """
    check_mode(mode)
    cfg = solver_settings(options)
    for index, obs in enumerate(observations):
        pose_problem(obs.T_base_flange, f"sample {index} (stamp {obs.stamp}): T_base_flange")
    observations = undistort_observations(observations, intrinsics, distortion)
    used, views, rejected = usable_views(
        observations, intrinsics, min_corners=cfg.min_corners, max_view_rms_px=cfg.max_view_rms_px
    )
    problem, source = _image_problem(
        mode, [observations[i] for i in used], views, board=board, intrinsics=intrinsics, settings=cfg
    )
    lens = None if distortion is None or distortion.is_zero else distortion
    return solve_and_save(problem, replace(source, indices=used, rejected=rejected, distortion=lens), options)


def _image_problem(
    mode: HandEyeMode,
    observations: Sequence[BoardObservation],
    views: Sequence[BoardView],
    *,
    board: BoardSpec,
    intrinsics: CameraIntrinsics,
    settings: SolverSettings,
) -> tuple[JointProblem, ViewSource]:
    """The joint problem of the accepted ``views`` and their ``observations`` (same order)."""
    cfg = settings
    sigma_px = cfg.corner_noise_px if cfg.corner_noise_px is not None else pooled_corner_noise(views)
    pose_views = image_pose_views(
        mode=mode,
        flange=[o.T_base_flange for o in observations],
        views=views,
        board=board,
        intrinsics=intrinsics,
        sigma_px=sigma_px,
        robot=cfg.robot_noise.sigma(),
    )
    corners = Corners(
        detections=[v.detection for v in views],
        object_points=[v.detection.object_points - board.center for v in views],
        K=intrinsics.matrix,
    )
    source = ViewSource(
        source="images",
        indices=list(range(len(views))),
        stamps=[o.stamp for o in observations],
        corners=[v.detection.count for v in views],
        rejected=[],
        board=board,
        intrinsics=intrinsics,
        corner_sigma_px=sigma_px,
    )
    return JointProblem(views=pose_views, corners=corners, target_offset=board_centre(board)), source
