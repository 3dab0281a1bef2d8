"""Views as target-pose measurements: from board corners (PnP pose and its covariance) or given directly.

For images the target frame is moved to the board centre: a board pose is best determined about its
centre, so there the measurement's rotation and translation errors are least correlated, and the
per-view target-pose noise of ``pose_model`` is modelled where a real detection error is centred.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from calibration import HandEyeMode
from calibration.board import BoardSpec
from calibration.detect import BoardView
from calibration.lie import exp_twist
from calibration.pose_model import PoseViews
from hardware.transforms import Matrix4, make_transform
from hardware.types import CameraIntrinsics

_STEP = 1e-7


def robot_sigma(rotation_deg: float, translation_m: float) -> NDArray[np.float64]:
    """Per-axis robot pose noise as a twist sigma (3 x rad, 3 x m)."""
    return np.array([np.radians(rotation_deg)] * 3 + [translation_m] * 3)


def board_centre(board: BoardSpec) -> Matrix4:
    """T_board_centre: the board frame moved to the centre of its squares."""
    return make_transform(translation=board.center)


def _pixels(points: NDArray[np.float64], T: Matrix4, K: NDArray[np.float64]) -> NDArray[np.float64]:
    p = points @ T[:3, :3].T + T[:3, 3]
    return (p[:, :2] / p[:, 2:3]) * K[[0, 1], [0, 1]] + K[[0, 1], [2, 2]]


def pnp_covariance(
    object_points: NDArray[np.float64], T_cam_target: Matrix4, K: NDArray[np.float64], sigma_px: float
) -> NDArray[np.float64]:
    """Covariance (6 x 6, rad and m, target frame) of a PnP pose from corners with ``sigma_px`` noise.

    The Gauss-Newton covariance ``sigma^2 (J^T J)^-1`` of the corner reprojection at the pose.
    """
    base = _pixels(object_points, T_cam_target, K).ravel()
    J = np.empty((base.size, 6))
    for k in range(6):
        twist = np.zeros(6)
        twist[k] = _STEP
        J[:, k] = (_pixels(object_points, T_cam_target @ exp_twist(twist), K).ravel() - base) / _STEP
    return np.asarray(np.linalg.pinv(J.T @ J)) * sigma_px**2


def image_pose_views(
    *,
    mode: HandEyeMode,
    flange: Sequence[Matrix4],
    views: Sequence[BoardView],
    board: BoardSpec,
    intrinsics: CameraIntrinsics,
    sigma_px: float,
    robot: NDArray[np.float64],
) -> PoseViews:
    """The accepted ``views`` (with their flange poses) as measurements of T_cam_centre."""
    centre = board_centre(board)
    measured, covariance = [], []
    for view in views:
        if view.T_cam_board is None:
            raise ValueError("image_pose_views needs accepted views (each with a board pose)")
        B = view.T_cam_board @ centre
        measured.append(B)
        covariance.append(
            pnp_covariance(view.detection.object_points - board.center, B, intrinsics.matrix, sigma_px)
        )
    return PoseViews(
        mode=mode,
        flange=np.stack([np.asarray(T, dtype=np.float64) for T in flange]),
        measured=np.stack(measured),
        covariance=np.stack(covariance),
        robot_sigma=robot,
    )
