"""End-to-end hand-eye calibration: samples in, a checked ``HandEyeResult`` (and file) out.

Pipeline: detect corners -> board pose and RMS per view (bad views rejected and reported) -> screen the
robot motions (degenerate sets refused) -> every OpenCV closed form -> the one that reprojects best seeds
the joint refinement -> views inconsistent with the solution are dropped once -> leave-one-out and
bootstrap -> quality checks -> file (only if they pass).
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from calibration import (
    BoardNotFoundError,
    HandEyeMode,
    InvalidSampleError,
    TooFewViewsError,
    check_mode,
    robot_side,
)
from calibration.board import BoardSpec
from calibration.detect import (
    BoardDetection,
    BoardDetector,
    BoardView,
    estimate_board_pose,
    pooled_corner_noise,
)
from calibration.poses import IsReachable, check_pose
from calibration.refine import Refinement, RobotPoseNoise, outlier_views, refine
from calibration.result import (
    HandEyeResult,
    MotionSummary,
    QualityLimits,
    RejectedView,
    method_reports,
    quality_failures,
    view_reports,
)
from calibration.solvers import best_closed_form, check_motion_diversity
from calibration.uncertainty import bootstrap, leave_one_out
from hardware.config import StrictModel
from hardware.errors import NOT_EXECUTABLE
from hardware.transforms import Matrix4, matrix_to_pose, rigidity_error
from hardware.types import CameraIntrinsics

MIN_VIEWS = 3

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class CalibrationSample:
    """One capture: the image and the flange pose reported by the robot at that moment.

    Raises:
        InvalidSampleError: for an image that is not H x W x 3 / H x W uint8 or a pose that is not rigid.
    """

    image: NDArray[np.uint8]
    T_base_flange: Matrix4
    stamp: float = 0.0

    def __post_init__(self) -> None:
        image = self.image
        if image.dtype != np.uint8 or image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
            raise InvalidSampleError(
                f"sample image must be H x W x 3 RGB or H x W grey uint8, got {image.shape} {image.dtype}"
            )
        pose_problem(self.T_base_flange, "T_base_flange")


@dataclass(frozen=True)
class Observation:
    """Detected corners with the flange pose of the same moment."""

    T_base_flange: Matrix4
    detection: BoardDetection
    stamp: float = 0.0


def pose_problem(T: NDArray[np.float64], what: str) -> None:
    """Raise InvalidSampleError naming ``what`` if ``T`` is not a finite rigid 4x4 transform."""
    problem = rigidity_error(np.asarray(T, dtype=np.float64))
    if problem is not None:
        raise InvalidSampleError(f"{what} is not a rigid transform: {problem}")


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


def detect_samples(samples: Sequence[CalibrationSample], board: BoardSpec) -> list[Observation]:
    """Corners of every sample (empty detections where the board is not seen)."""
    detector = BoardDetector(board)
    return [Observation(s.T_base_flange, detector.detect(s.image), s.stamp) for s in samples]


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


def _usable_views(
    observations: Sequence[Observation], intrinsics: CameraIntrinsics, cfg: SolverSettings
) -> tuple[list[int], list[BoardView], list[RejectedView]]:
    if all(o.detection.count == 0 for o in observations):
        markers = sum(o.detection.markers_found for o in observations)
        hint = (
            f"{markers} ArUco markers were seen but no ChArUco corners: check squares_x / squares_y and, for "
            "a board printed before OpenCV 4.6, set legacy_pattern"
            if markers
            else "check the board dictionary and size, the lighting and focus, and that the board is in view"
        )
        raise BoardNotFoundError(f"the board was not found in any of the {len(observations)} images; {hint}")
    used, views, rejected = [], [], []
    for index, obs in enumerate(observations):
        view = estimate_board_pose(
            obs.detection, intrinsics, min_corners=cfg.min_corners, max_rms_px=cfg.max_view_rms_px
        )
        if view.accepted:
            used.append(index)
            views.append(view)
        else:
            rejected.append(RejectedView(index=index, stamp=obs.stamp, reason=view.rejection or "rejected"))
    if len(used) < MIN_VIEWS:
        reasons = "; ".join(f"sample {r.index}: {r.reason}" for r in rejected)
        raise TooFewViewsError(
            f"only {len(used)} of {len(observations)} views are usable (need {MIN_VIEWS}): {reasons}. "
            "Capture more poses with the whole board in view"
        )
    return used, views, rejected


def solve_hand_eye(
    observations: Sequence[Observation],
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
    used, views, rejected = _usable_views(observations, intrinsics, cfg)
    frame = "flange" if mode == "eye_in_hand" else "base"
    flange = [np.asarray(observations[i].T_base_flange, dtype=np.float64) for i in used]
    screen = check_motion_diversity([robot_side(mode, T) for T in flange], frame=frame)

    K = intrinsics.matrix
    detections = [v.detection for v in views]
    initial = best_closed_form(mode, flange=flange, views=views, screen=screen, K=K)
    sigma_px = cfg.corner_noise_px if cfg.corner_noise_px is not None else pooled_corner_noise(views)

    def run(indices: Sequence[int], X0: Matrix4, Y0: Matrix4, covariance: bool = True) -> Refinement:
        return refine(
            mode=mode,
            T_base_flange=[flange[i] for i in indices],
            detections=[detections[i] for i in indices],
            K=K,
            X0=X0,
            Y0=Y0,
            corner_sigma_px=sigma_px,
            robot_noise=cfg.robot_noise,
            loss=cfg.loss,
            covariance=covariance,
        )

    active = list(range(len(used)))
    fit = run(active, initial.X, initial.Y)
    outliers = (
        outlier_views(fit, max_view_rms_px=cfg.max_view_rms_px, factor=cfg.outlier_factor)
        if cfg.reject_outliers
        else {}
    )
    if outliers and len(active) - len(outliers) >= MIN_VIEWS:
        for k, reason in outliers.items():
            rejected.append(RejectedView(index=used[k], stamp=observations[used[k]].stamp, reason=reason))
        active = [k for k in active if k not in outliers]
        screen = check_motion_diversity([robot_side(mode, flange[k]) for k in active], frame=frame)
        fit = run(active, fit.X, fit.Y)

    def refit(subset: Sequence[int]) -> Matrix4:
        chosen = [active[i] for i in subset]
        check_motion_diversity([robot_side(mode, flange[k]) for k in chosen], frame=frame)
        return run(chosen, fit.X, fit.Y, covariance=False).X

    result = HandEyeResult(
        mode=mode,
        X=fit.X,
        Y=fit.Y,
        method=f"joint refinement of reprojection error with a robot pose prior, from {initial.best}",
        initial_method=initial.best,
        rms_px=fit.rms_px,
        sigma_translation_mm=tuple(float(v) for v in fit.X_sigma[3:] * 1000.0),
        sigma_rotation_deg=tuple(float(v) for v in np.degrees(fit.X_sigma[:3])),
        views=view_reports(
            fit,
            indices=[used[k] for k in active],
            stamps=[observations[used[k]].stamp for k in active],
            corners=[detections[k].count for k in active],
        ),
        rejected=tuple(sorted(rejected, key=lambda r: r.index)),
        closed_form=method_reports(initial.estimates, initial.median_rms, fit.X),
        motion=MotionSummary.from_screen(screen),
        intrinsics=intrinsics,
        board=board,
        robot_noise=cfg.robot_noise,
        corner_sigma_px=sigma_px,
        leave_one_out=leave_one_out(refit, len(active), fit.X) if cfg.leave_one_out else None,
        confidence=bootstrap(
            refit,
            len(active),
            fit.X,
            resamples=cfg.bootstrap_resamples,
            level=cfg.confidence_level,
            seed=cfg.seed,
        ),
        camera_frame=camera_frame,
        camera_serial=camera_serial,
        robot_serial=robot_serial,
        limits=cfg.limits,
    )
    result = replace(result, failures=quality_failures(result, cfg.limits))
    if output is not None:
        result.save(output)
    return result


@dataclass(frozen=True)
class RecordedSamples:
    """Samples read back from a recording directory, with what was recorded alongside them."""

    samples: list[CalibrationSample]
    intrinsics: CameraIntrinsics | None
    camera_serial: str = ""
    robot_serial: str = ""


POSES_FILE = "poses.json"
INTRINSICS_FILE = "intrinsics.json"


def record_samples(
    directory: str | Path,
    samples: Sequence[CalibrationSample],
    *,
    intrinsics: CameraIntrinsics | None = None,
    camera_serial: str = "",
    robot_serial: str = "",
    overwrite: bool = False,
) -> Path:
    """Write samples for an offline solve: ``sample_NNN.png`` images, ``poses.json``, ``intrinsics.json``.

    Raises:
        FileExistsError: if the directory already holds a recording and ``overwrite`` is False.
    """
    root = Path(directory)
    root.mkdir(parents=True, exist_ok=True)
    if (root / POSES_FILE).exists() and not overwrite:
        raise FileExistsError(
            f"{root} already holds a recording; pass overwrite=True or choose a new directory"
        )
    entries = []
    for index, sample in enumerate(samples):
        name = f"sample_{index:03d}.png"
        image = sample.image if sample.image.ndim == 2 else cv2.cvtColor(sample.image, cv2.COLOR_RGB2BGR)
        if not cv2.imwrite(str(root / name), image):
            raise OSError(f"could not write {root / name}")
        position, quat = matrix_to_pose(sample.T_base_flange)
        entries.append(
            {
                "image": name,
                "stamp": sample.stamp,
                "T_base_flange": np.asarray(sample.T_base_flange).tolist(),
                "position": position.tolist(),
                "quat_xyzw": quat.tolist(),
            }
        )
    meta = {"camera_serial": camera_serial, "robot_serial": robot_serial, "samples": entries}
    (root / POSES_FILE).write_text(json.dumps(meta, indent=2))
    if intrinsics is not None:
        (root / INTRINSICS_FILE).write_text(json.dumps(dataclasses.asdict(intrinsics), indent=2))
    return root


def load_samples(directory: str | Path) -> RecordedSamples:
    """Read a directory written by ``record_samples``.

    Raises:
        InvalidSampleError: if ``poses.json`` or an image is missing or malformed, or a pose is not rigid
            (the message names the entry).
    """
    root = Path(directory)
    poses_path = root / POSES_FILE
    if not poses_path.is_file():
        raise InvalidSampleError(f"{root} holds no {POSES_FILE}; record samples with record_samples first")
    try:
        meta = json.loads(poses_path.read_text())
        entries = meta["samples"]
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise InvalidSampleError(
            f"{poses_path}: expected a JSON object with a 'samples' list ({err})"
        ) from err
    samples = []
    for index, entry in enumerate(entries):
        what = f"{poses_path} entry {index}"
        try:
            image_path, T = root / entry["image"], np.asarray(entry["T_base_flange"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as err:
            raise InvalidSampleError(f"{what}: needs 'image' and a 4x4 'T_base_flange' ({err})") from err
        raw = cv2.imread(str(image_path), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.dtype != np.uint8:
            raise InvalidSampleError(f"{what}: cannot read {image_path} as an 8-bit image")
        image = np.asarray(cv2.cvtColor(raw, cv2.COLOR_BGR2RGB) if raw.ndim == 3 else raw, dtype=np.uint8)
        pose_problem(T, f"{what}: T_base_flange")
        samples.append(
            CalibrationSample(image=image, T_base_flange=T, stamp=float(entry.get("stamp", index)))
        )
    intrinsics = None
    if (root / INTRINSICS_FILE).is_file():
        try:
            intrinsics = CameraIntrinsics(**json.loads((root / INTRINSICS_FILE).read_text()))
        except (json.JSONDecodeError, TypeError, ValueError) as err:
            raise InvalidSampleError(f"{root / INTRINSICS_FILE}: malformed intrinsics ({err})") from err
    return RecordedSamples(
        samples=samples,
        intrinsics=intrinsics,
        camera_serial=str(meta.get("camera_serial", "")),
        robot_serial=str(meta.get("robot_serial", "")),
    )


def calibrate_recording(
    directory: str | Path,
    *,
    mode: HandEyeMode,
    board: BoardSpec,
    intrinsics: CameraIntrinsics | None = None,
    settings: SolverSettings | None = None,
    camera_frame: str = "camera",
    output: str | Path | None = None,
) -> HandEyeResult:
    """Solve a directory written by ``record_samples`` (offline calibration).

    Args:
        directory: the recording.
        mode: calibration mode.
        board: the target.
        intrinsics: overrides the recorded ``intrinsics.json``.
        settings: thresholds and options.
        camera_frame: name of the camera optical frame in the file.
        output: calibration file to write if the result passes its checks.

    Raises:
        InvalidSampleError: if the recording is malformed or has no intrinsics and none are given.
        CalibrationError: any refusal of ``calibrate``.
    """
    recorded = load_samples(directory)
    chosen = intrinsics or recorded.intrinsics
    if chosen is None:
        raise InvalidSampleError(f"{directory} has no {INTRINSICS_FILE}; pass the camera intrinsics")
    return calibrate(
        recorded.samples,
        mode=mode,
        board=board,
        intrinsics=chosen,
        settings=settings,
        camera_serial=recorded.camera_serial,
        robot_serial=recorded.robot_serial,
        camera_frame=camera_frame,
        output=output,
    )


@dataclass(frozen=True)
class CaptureReport:
    """Samples captured at a pose list, and the poses skipped before moving (index, reason)."""

    samples: list[CalibrationSample]
    skipped: list[RejectedView]


def capture_samples(
    poses: Sequence[Matrix4],
    *,
    move_to: Callable[[Matrix4], None],
    read_flange_pose: Callable[[], Matrix4],
    capture_image: Callable[[], NDArray[np.uint8]],
    now: Callable[[], float],
    is_reachable: IsReachable | None,
    table_height: float = 0.0,
    min_clearance: float = 0.05,
    points_flange: NDArray[np.float64] | None = None,
    detector: BoardDetector | None = None,
    min_corners: int = SolverSettings().min_corners,
) -> CaptureReport:
    """Visit each pose that passes ``poses.check_pose`` and record the flange pose and an image there.

    Args:
        poses: target flange poses T_base_flange (generated or from a poses file).
        move_to: moves the arm to a flange pose and returns once it is at rest; a motion it refuses
            before moving (``hardware.errors.NOT_EXECUTABLE``) skips that pose (reported in ``skipped``).
        read_flange_pose: the robot's measured T_base_flange.
        capture_image: one colour image (H x W x 3 RGB uint8).
        now: the cell clock (s).
        is_reachable: reachability test, checked before moving (None skips it).
        table_height: table top height in the base frame.
        min_clearance: flange-mounted points must stay this far above the table.
        points_flange: flange-fixed points to keep clear (default: the flange origin).
        detector: when given, each image's corners are counted for the progress log (one line per pose).
        min_corners: fewer corners than this and the solve will not use the view (for that log line).
    """
    points = np.zeros((1, 3)) if points_flange is None else np.asarray(points_flange, dtype=np.float64)
    samples, skipped = [], []
    total = len(poses)
    for index, target in enumerate(poses):
        problem = check_pose(
            target,
            is_reachable=is_reachable,
            table_height=table_height,
            min_clearance=min_clearance,
            points_flange=points,
        )
        if problem is not None:
            skipped.append(RejectedView(index=index, stamp=now(), reason=problem))
            logger.info("pose %d/%d: skipped before moving: %s", index + 1, total, problem)
            continue
        try:
            move_to(target)
        except NOT_EXECUTABLE as err:
            # Refused before anything moved (the safety layer checks a whole trajectory first).
            skipped.append(RejectedView(index=index, stamp=now(), reason=f"motion refused: {err}"))
            logger.info("pose %d/%d: motion refused, skipped: %s", index + 1, total, err)
            continue
        # Read the pose the robot reports at rest, not the target: the solve needs what was really there.
        T_measured = read_flange_pose()
        image = capture_image()
        samples.append(CalibrationSample(image=image, T_base_flange=T_measured, stamp=now()))
        seen = "captured" if detector is None else _seen(detector.detect(image).count, min_corners)
        logger.info("pose %d/%d: %s", index + 1, total, seen)
    return CaptureReport(samples=samples, skipped=skipped)


def _seen(corners: int, min_corners: int) -> str:
    if corners == 0:
        return "board not seen, skipped (the solve cannot use this view)"
    if corners < min_corners:
        return f"board seen, {corners} corners: too few (need {min_corners}), skipped"
    return f"board seen, {corners} corners"
