"""The views a solve keeps and their joint fit: usable views, fits on subsets, outlier removal."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calibration import HandEyeMode
from calibration.detect import BoardDetection, BoardView, estimate_board_pose
from calibration.errors import BoardNotFoundError, TooFewViewsError
from calibration.lie import exp_twists
from calibration.pose_fit import PoseFit, fit_poses, outlier_distance
from calibration.pose_model import ROT, TRA, PoseViews
from calibration.reports import RejectedView, ViewFit
from calibration.samples import BoardObservation
from calibration.solvers import MotionScreen, check_motion_diversity
from calibration.uncertainty import Refit
from hardware.transforms import Matrix4, invert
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
class Corners:
    """The corners behind image views, to report reprojection errors (absent for pose pairs).

    Attributes:
        detections: corners of each view.
        object_points: each view's corners in the target frame (the board centre), N_i x 3.
        K: 3x3 camera matrix of the (undistorted) corner coordinates.
    """

    detections: list[BoardDetection]
    object_points: list[NDArray[np.float64]]
    K: NDArray[np.float64]

    def view_rms(self, B: NDArray[np.float64], indices: Sequence[int]) -> NDArray[np.float64]:
        """Reprojection RMS (px) of each view ``indices[k]`` at target pose ``B[k]``."""
        out = []
        for k, i in enumerate(indices):
            p = self.object_points[i] @ B[k, :3, :3].T + B[k, :3, 3]
            uv = (p[:, :2] / p[:, 2:3]) * self.K[[0, 1], [0, 1]] + self.K[[0, 1], [2, 2]]
            out.append(float(np.sqrt(np.mean(np.sum((uv - self.detections[i].image_points) ** 2, axis=1)))))
        return np.asarray(out)


@dataclass(frozen=True)
class JointProblem:
    """The usable views of one solve, fitted and screened on any subset of them (indices into them).

    Attributes:
        views: the target-pose measurements.
        corners: the corners behind them (images), or None (pose pairs).
        target_offset: T_reported_target: the solve's target frame in the one the result reports.
    """

    views: PoseViews
    corners: Corners | None
    target_offset: Matrix4

    @property
    def mode(self) -> HandEyeMode:
        """Calibration mode."""
        return self.views.mode

    def fit(
        self,
        indices: Sequence[int],
        X0: Matrix4,
        Y0: Matrix4,
        *,
        tau: NDArray[np.float64],
        robust: bool,
        covariance: bool = True,
    ) -> PoseFit:
        """Fit the views ``indices`` from ``X0``, ``Y0`` at target-pose noise ``tau``."""
        return fit_poses(self.views.subset(indices), X0, Y0, tau=tau, robust=robust, covariance=covariance)

    def screen(self, indices: Sequence[int]) -> MotionScreen:
        """Screen the robot motions of the views ``indices``.

        Raises:
            DegenerateMotionError: if they cannot determine the mount.
        """
        frame = "flange" if self.mode == "eye_in_hand" else "base"
        F = self.views.flange[np.asarray(indices, dtype=np.intp)]
        P = F if self.mode == "eye_in_hand" else [invert(T) for T in F]
        return check_motion_diversity(list(P), frame=frame)

    def refit(self, active: Sequence[int], fit: PoseFit, *, robust: bool) -> Refit:
        """The mount refitted from ``fit``, at its noise, on a subset of ``active`` (for the uncertainty)."""

        def refit(subset: Sequence[int]) -> Matrix4:
            chosen = [active[i] for i in subset]
            self.screen(chosen)
            return self.fit(chosen, fit.X, fit.Y, tau=fit.tau, robust=robust, covariance=False).X

        return refit

    def view_fit(self, indices: Sequence[int], fit: PoseFit) -> ViewFit:
        """Residuals, reprojection and the flange correction each view of ``fit`` would need alone."""
        views = self.views.subset(indices)
        r = fit.residuals
        G = views.robot_jacobian(fit.Y)
        needed = np.linalg.solve(G, -r[:, :, None])[:, :, 0]
        rms = nominal = None
        if self.corners is not None:
            predicted = views.predicted(fit.X, fit.Y)
            corrected = predicted @ exp_twists(np.einsum("nij,nj->ni", G, fit.corrections))
            rms, nominal = (
                self.corners.view_rms(corrected, indices),
                self.corners.view_rms(predicted, indices),
            )
        return ViewFit(
            rms_px=rms,
            rms_nominal_px=nominal,
            residual_mm=np.linalg.norm(r[:, TRA], axis=1) * 1000.0,
            residual_deg=np.degrees(np.linalg.norm(r[:, ROT], axis=1)),
            needed_correction_sigmas=np.linalg.norm(needed / views.robot_sigma, axis=1),
            needed_correction=np.asarray(needed, dtype=np.float64),
        )


def outlier_views(problem: JointProblem, fit: PoseFit, *, factor: float) -> dict[int, str]:
    """Views that disagree with the joint solution, with the reason (keys: positions in the fit).

    A view is out when its target pose lies further from the joint prediction than its covariance
    allows (99.9 % of a chi-square with 6 degrees of freedom, and ``factor`` times the median view): a
    pose read before the arm settled, an image paired with the wrong pose, or a misdetected board.
    """
    limit = outlier_distance(fit, factor)
    indices = list(range(problem.views.n))
    per_view = problem.view_fit(indices, fit)
    found = {}
    for k in indices:
        if fit.distances[k] <= limit:
            continue
        mm = float(np.linalg.norm(per_view.needed_correction[k, TRA])) * 1000.0
        deg = float(np.degrees(np.linalg.norm(per_view.needed_correction[k, ROT])))
        pixels = "" if per_view.rms_px is None else f"{per_view.rms_px[k]:.2f} px after refinement, "
        found[k] = (
            f"inconsistent with the other views ({pixels}{fit.distances[k]:.1f} sigma from the joint "
            f"solution, limit {limit:.1f}): its target pose is {per_view.residual_mm[k]:.2f} mm / "
            f"{per_view.residual_deg[k]:.3f} deg off, and to fit, its flange pose needed a {mm:.2f} mm / "
            f"{deg:.3f} deg correction ({per_view.needed_correction_sigmas[k]:.0f} sigma of the stated "
            "robot pose noise)"
        )
    return found
