"""The views a solve keeps and their joint refinement: usable views, refits on subsets, outlier removal."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from numpy import float64
from numpy.typing import NDArray

from calibration import HandEyeMode, robot_side
from calibration.detect import BoardDetection, BoardView, estimate_board_pose
from calibration.errors import BoardNotFoundError, TooFewViewsError
from calibration.refine import Refinement, RobotPoseNoise, outlier_views, refine
from calibration.reports import RejectedView
from calibration.samples import BoardObservation
from calibration.solvers import MotionScreen, check_motion_diversity
from calibration.uncertainty import Refit
from hardware.transforms import Matrix4
from hardware.types import CameraIntrinsics

MIN_VIEWS = 3


def usable_views(
    observations: Sequence[BoardObservation],
    intrinsics: CameraIntrinsics,
    *,
    min_corners: int,
    max_view_rms_px: float,
) -> tuple[list[int], list[BoardView], list[RejectedView]]:
    """Indices of the observations whose board pose is good enough, their views, and the rejected ones.

    Raises:
        BoardNotFoundError: if no observation has any corner.
        TooFewViewsError: if fewer than ``MIN_VIEWS`` views are usable.
    """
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
            obs.detection, intrinsics, min_corners=min_corners, max_rms_px=max_view_rms_px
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


@dataclass(frozen=True)
class JointProblem:
    """The usable views of one solve, refined and screened on any subset of them (indices into them).

    Attributes:
        mode: calibration mode.
        flange: recorded flange pose of each usable view.
        detections: corners of each usable view (same order).
        K: 3x3 camera matrix.
        sigma_px: corner noise per image axis.
        robot_noise: stated robot pose noise (the prior on the corrections).
        loss: robust loss of the refinement.
    """

    mode: HandEyeMode
    flange: list[Matrix4]
    detections: list[BoardDetection]
    K: NDArray[float64]
    sigma_px: float
    robot_noise: RobotPoseNoise
    loss: str

    def fit(self, indices: Sequence[int], X0: Matrix4, Y0: Matrix4, covariance: bool = True) -> Refinement:
        """Jointly refine the views ``indices`` from ``X0``, ``Y0``."""
        return refine(
            mode=self.mode,
            T_base_flange=[self.flange[i] for i in indices],
            detections=[self.detections[i] for i in indices],
            K=self.K,
            X0=X0,
            Y0=Y0,
            corner_sigma_px=self.sigma_px,
            robot_noise=self.robot_noise,
            loss=self.loss,
            covariance=covariance,
        )

    def screen(self, indices: Sequence[int]) -> MotionScreen:
        """Screen the robot motions of the views ``indices``.

        Raises:
            DegenerateMotionError: if they cannot determine the mount.
        """
        frame = "flange" if self.mode == "eye_in_hand" else "base"
        return check_motion_diversity([robot_side(self.mode, self.flange[k]) for k in indices], frame=frame)

    def refit(self, active: Sequence[int], fit: Refinement) -> Refit:
        """The mount refitted from ``fit`` on a subset of ``active`` (for leave-one-out and bootstrap)."""

        def refit(subset: Sequence[int]) -> Matrix4:
            chosen = [active[i] for i in subset]
            self.screen(chosen)
            return self.fit(chosen, fit.X, fit.Y, covariance=False).X

        return refit


def drop_outliers(
    problem: JointProblem,
    fit: Refinement,
    screen: MotionScreen,
    *,
    used: Sequence[int],
    observations: Sequence[BoardObservation],
    rejected: list[RejectedView],
    max_view_rms_px: float,
    factor: float | None,
) -> tuple[list[int], Refinement, MotionScreen]:
    """Drop the views inconsistent with ``fit`` once (if enough remain) and refit; appends to ``rejected``.

    Args:
        problem: the usable views.
        fit: the refinement on all of them.
        screen: their motion screen.
        used: observation index of each usable view.
        observations: every observation (for the stamps).
        rejected: the views rejected so far; the dropped ones are added.
        max_view_rms_px: a view above this RMS may be an outlier.
        factor: how far above the views' median a view may be before it is an outlier; None: keep all.

    Returns:
        The active views (indices into the usable views), the fit on them and their motion screen.
    """
    active = list(range(len(used)))
    outliers = {} if factor is None else outlier_views(fit, max_view_rms_px=max_view_rms_px, factor=factor)
    if outliers and len(active) - len(outliers) >= MIN_VIEWS:
        for k, reason in outliers.items():
            rejected.append(RejectedView(index=used[k], stamp=observations[used[k]].stamp, reason=reason))
        active = [k for k in active if k not in outliers]
        screen = problem.screen(active)
        fit = problem.fit(active, fit.X, fit.Y)
    return active, fit, screen
