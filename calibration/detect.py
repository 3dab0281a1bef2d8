"""Board corners in an image and the board pose they imply.

ChArUco corners come from OpenCV's ``CharucoDetector`` (which interpolates each chessboard corner from the
neighbouring markers and refines it to sub-pixel precision); plain checkerboards from
``findChessboardCornersSB``. The pose is solved with IPPE (SQPnP as fallback) and refined with
Levenberg-Marquardt; the per-view reprojection RMS decides whether a view is kept.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from calibration.board import BoardSpec
from hardware.transforms import Matrix4, make_transform
from hardware.types import CameraIntrinsics


@dataclass(frozen=True)
class BoardDetection:
    """Corners found in one image.

    Attributes:
        ids: corner ids (index into ``BoardSpec.object_points()``), shape (N,).
        image_points: sub-pixel corner positions (u, v), shape (N, 2).
        object_points: the same corners in the board frame, shape (N, 3).
        markers_found: ArUco markers seen (ChArUco only), to tell "no board" from "wrong pattern".
    """

    ids: NDArray[np.int64]
    image_points: NDArray[np.float64]
    object_points: NDArray[np.float64]
    markers_found: int = 0

    @property
    def count(self) -> int:
        """Number of corners."""
        return int(self.ids.shape[0])


@dataclass(frozen=True)
class BoardView:
    """One detection with its board pose, or the reason it was rejected."""

    detection: BoardDetection
    T_cam_board: Matrix4 | None
    rms_px: float
    rejection: str | None = None
    residuals_px: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def accepted(self) -> bool:
        """Whether the view can be used for calibration."""
        return self.rejection is None and self.T_cam_board is not None


def to_gray(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """A grey copy of an RGB (H x W x 3) or grey (H x W) uint8 image.

    Raises:
        ValueError: for any other shape or dtype.
    """
    if image.dtype != np.uint8 or image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ValueError(
            f"expected an H x W x 3 RGB or H x W grey uint8 image, got {image.shape} {image.dtype}"
        )
    if image.ndim == 2:
        return image
    return np.asarray(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), dtype=np.uint8)


class BoardDetector:
    """Finds the board's corners; build once per board and reuse for every image."""

    def __init__(self, board: BoardSpec) -> None:
        self.board = board
        self._object_points = board.object_points()
        self._charuco = cv2.aruco.CharucoDetector(board.charuco_board()) if board.kind == "charuco" else None

    def detect(self, image: NDArray[np.uint8]) -> BoardDetection:
        """Corners in ``image`` (an empty detection when the board is not seen)."""
        gray = to_gray(image)
        if self._charuco is not None:
            corners, ids, _marker_corners, marker_ids = self._charuco.detectBoard(gray)
            markers = 0 if marker_ids is None else len(marker_ids)
            if ids is None or corners is None or len(ids) == 0:
                return self._empty(markers)
            return self._make(ids.reshape(-1), corners.reshape(-1, 2), markers)
        pattern = (self.board.squares_x - 1, self.board.squares_y - 1)
        flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        found, corners = cv2.findChessboardCornersSB(gray, pattern, flags=flags)
        if not found or corners is None:
            return self._empty(0)
        points = _normalise_order(gray, corners.reshape(pattern[1], pattern[0], 2).astype(np.float64))
        return self._make(np.arange(points.shape[0]), points, 0)

    def _make(self, ids: NDArray[Any], points: NDArray[Any], markers: int) -> BoardDetection:
        ids64 = np.asarray(ids, dtype=np.int64)
        return BoardDetection(
            ids=ids64,
            image_points=np.asarray(points, dtype=np.float64),
            object_points=self._object_points[ids64],
            markers_found=markers,
        )

    def _empty(self, markers: int) -> BoardDetection:
        return BoardDetection(
            ids=np.zeros(0, dtype=np.int64),
            image_points=np.zeros((0, 2)),
            object_points=np.zeros((0, 3)),
            markers_found=markers,
        )


def _normalise_order(gray: NDArray[np.uint8], grid: NDArray[np.float64]) -> NDArray[np.float64]:
    """Corners (rows x cols x 2) reordered so that ids follow the board frame, as N x 2.

    The detector may start at any corner. Seen from the front, the board's x and y axes turn clockwise
    in the image (v points down), which fixes mirrored orders; the board's top-left square is black
    and its neighbour white, which fixes a half-turn.
    """
    x_step, y_step = grid[0, 1] - grid[0, 0], grid[1, 0] - grid[0, 0]
    if x_step[0] * y_step[1] - x_step[1] * y_step[0] < 0:
        grid = grid[:, ::-1]
    c0, x_step, y_step = grid[0, 0], grid[0, 1] - grid[0, 0], grid[1, 0] - grid[0, 0]
    corner_square = _sample(gray, c0 - 0.5 * x_step - 0.5 * y_step)
    next_square = _sample(gray, c0 + 0.5 * x_step - 0.5 * y_step)
    if corner_square > next_square:
        grid = grid[::-1, ::-1]
    return np.ascontiguousarray(grid.reshape(-1, 2))


def _sample(gray: NDArray[np.uint8], point: NDArray[np.float64]) -> float:
    h, w = gray.shape
    u = int(np.clip(round(point[0]), 1, w - 2))
    v = int(np.clip(round(point[1]), 1, h - 2))
    return float(gray[v - 1 : v + 2, u - 1 : u + 2].mean())


def project_points(
    object_points: NDArray[np.float64], T_cam_board: Matrix4, intrinsics: CameraIntrinsics
) -> NDArray[np.float64]:
    """Pinhole projection of board-frame points into the image, N x 2."""
    p = object_points @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
    uv = p[:, :2] / p[:, 2:3]
    return np.column_stack(
        [intrinsics.fx * uv[:, 0] + intrinsics.cx, intrinsics.fy * uv[:, 1] + intrinsics.cy]
    )


def estimate_board_pose(
    detection: BoardDetection,
    intrinsics: CameraIntrinsics,
    *,
    min_corners: int = 8,
    max_rms_px: float = 1.0,
) -> BoardView:
    """Board pose T_cam_board from one detection, with the view's reprojection RMS.

    Args:
        detection: corners of one image.
        intrinsics: pinhole intrinsics of the (undistorted) image.
        min_corners: fewer corners than this reject the view.
        max_rms_px: a larger reprojection RMS after refinement rejects the view.

    Returns:
        A view; ``view.rejection`` says why it cannot be used, if so.
    """
    n = detection.count
    if n < max(min_corners, 4):
        reason = "board not found" if n == 0 else f"only {n} corners (need {max(min_corners, 4)})"
        return BoardView(detection=detection, T_cam_board=None, rms_px=float("nan"), rejection=reason)
    obj = detection.object_points
    spread = np.linalg.svd(obj[:, :2] - obj[:, :2].mean(axis=0), compute_uv=False)
    if spread[1] < 1e-3 * max(spread[0], 1e-12) or spread[1] < 1e-4:
        return BoardView(
            detection=detection, T_cam_board=None, rms_px=float("nan"), rejection="corners are collinear"
        )
    K = intrinsics.matrix
    img = detection.image_points
    T: Matrix4 | None = None
    for flag in (cv2.SOLVEPNP_IPPE, cv2.SOLVEPNP_SQPNP):
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, None, flags=flag)
        if ok and np.isfinite(rvec).all() and np.isfinite(tvec).all() and float(tvec[2, 0]) > 0:
            rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, None, rvec, tvec)
            T = make_transform(cv2.Rodrigues(rvec)[0], tvec.reshape(3))
            break
    if T is None:
        return BoardView(detection=detection, T_cam_board=None, rms_px=float("nan"), rejection="PnP failed")
    residuals = project_points(obj, T, intrinsics) - img
    rms = float(np.sqrt(np.mean(np.sum(residuals**2, axis=1))))
    rejection = None if rms <= max_rms_px else f"reprojection RMS {rms:.2f} px exceeds {max_rms_px:.2f} px"
    return BoardView(
        detection=detection, T_cam_board=T, rms_px=rms, rejection=rejection, residuals_px=residuals
    )


def pooled_corner_noise(views: Sequence[BoardView]) -> float:
    """Corner noise per image axis (px), pooled over the views' PnP residuals.

    Each view's 2N residuals have 2N - 6 degrees of freedom left after its pose fit.
    """
    squares = sum(float(np.sum(v.residuals_px**2)) for v in views)
    dof = sum(2 * v.detection.count - 6 for v in views)
    return max(float(np.sqrt(squares / max(dof, 1))), 0.02)
