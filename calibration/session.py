"""Capturing calibration samples on a cell: visit each pose, record the flange pose and an image there."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calibration.detect import BoardDetector
from calibration.pipeline import SolverSettings
from calibration.poses import IsReachable, check_pose
from calibration.reports import RejectedView
from calibration.samples import CalibrationSample
from hardware.errors import NOT_EXECUTABLE
from hardware.transforms import Matrix4

logger = logging.getLogger(__name__)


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
