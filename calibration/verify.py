"""Independent checks of a calibration: the table plane seen in depth, and board corners reprojected.

The table check uses data the solver never saw (depth, not colour corners): with a correct camera pose
the table fitted in the base frame lies at the configured height and is level. The reprojection check
predicts where the board corners must appear from the calibration and the robot pose alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calibration import VerificationError, robot_side
from calibration.detect import BoardDetector, project_points
from calibration.lens import LensDistortion, undistort_observations
from calibration.result import HandEyeResult
from calibration.samples import BoardObservation, CalibrationSample
from hardware.planes import fit_plane
from hardware.transforms import Matrix4, invert
from hardware.types import RGBDFrame


@dataclass(frozen=True)
class TablePlaneReport:
    """The table plane fitted in the base frame.

    Attributes:
        normal: unit normal (z component positive).
        height_m: plane height at the inliers' centroid.
        offset_m: ``height_m`` minus the expected table height.
        tilt_deg: angle between the normal and the base z axis.
        inliers: points on the plane.
        points: points considered.
        rms_m: RMS distance of the inliers from the plane.
    """

    normal: tuple[float, float, float]
    height_m: float
    offset_m: float
    tilt_deg: float
    inliers: int
    points: int
    rms_m: float

    def passed(self, *, max_offset_m: float = 0.003, max_tilt_deg: float = 0.3) -> bool:
        """Whether the plane is within the given offset and tilt of the expected table."""
        return abs(self.offset_m) <= max_offset_m and self.tilt_deg <= max_tilt_deg


def depth_to_base_points(frame: RGBDFrame, T_base_cam: Matrix4 | None = None) -> NDArray[np.float64]:
    """Valid depth pixels of ``frame`` as N x 3 points in the base frame (``T_base_cam`` overrides)."""
    depth = np.asarray(frame.depth, dtype=np.float64)
    k = frame.intrinsics
    v, u = np.nonzero(np.isfinite(depth) & (depth > 0))
    z = depth[v, u]
    cam = np.column_stack([(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z])
    T = frame.T_base_cam if T_base_cam is None else np.asarray(T_base_cam, dtype=np.float64)
    return np.asarray(cam @ T[:3, :3].T + T[:3, 3], dtype=np.float64)


def fit_table_plane(
    source: RGBDFrame | ArrayLike,
    *,
    expected_height: float = 0.0,
    T_base_cam: Matrix4 | None = None,
    band_m: float | None = 0.05,
    distance_threshold: float = 0.004,
    max_points: int = 60000,
    seed: int = 0,
) -> TablePlaneReport:
    """Fit the table plane (:func:`hardware.planes.fit_plane`: RANSAC, then least squares on the inliers)
    and compare it.

    Args:
        source: a depth frame (its ``T_base_cam`` places it in the base frame) or N x 3 base-frame points.
        expected_height: configured table-top height in the base frame.
        T_base_cam: camera pose to use instead of the frame's own (e.g. from a new calibration).
        band_m: keep only points within this height of the expected table (drops objects and the robot);
            None keeps all.
        distance_threshold: RANSAC inlier distance, m.
        max_points: points are subsampled to at most this many.
        seed: RANSAC and subsampling seed.

    Raises:
        VerificationError: if too few points are available or no plane is found.
    """
    points = _table_points(source, T_base_cam=T_base_cam, expected_height=expected_height, band_m=band_m)
    rng = np.random.default_rng(seed)
    if points.shape[0] > max_points:
        points = points[rng.choice(points.shape[0], max_points, replace=False)]
    plane = fit_plane(points, threshold=distance_threshold, trials=500, seed=seed)
    if plane is None or plane.inliers.sum() < 50:
        raise VerificationError("no table plane found in the depth points")
    inliers, centroid, normal = points[plane.inliers], plane.centroid, plane.normal
    if abs(normal[2]) < 0.5:
        raise VerificationError(f"the dominant plane is not horizontal (normal {normal.round(3).tolist()})")
    distances = (inliers - centroid) @ normal
    return TablePlaneReport(
        normal=(float(normal[0]), float(normal[1]), float(normal[2])),
        height_m=float(centroid[2]),
        offset_m=float(centroid[2] - expected_height),
        tilt_deg=float(np.degrees(np.arccos(np.clip(normal[2], -1.0, 1.0)))),
        inliers=int(inliers.shape[0]),
        points=int(points.shape[0]),
        rms_m=float(np.sqrt(np.mean(distances**2))),
    )


def _table_points(
    source: RGBDFrame | ArrayLike, *, T_base_cam: Matrix4 | None, expected_height: float, band_m: float | None
) -> NDArray[np.float64]:
    """The finite base-frame points of ``source`` within ``band_m`` of the expected table height.

    Raises:
        VerificationError: if fewer than 100 remain.
    """
    if isinstance(source, RGBDFrame):
        points = depth_to_base_points(source, T_base_cam)
    else:
        points = np.asarray(source, dtype=np.float64).reshape(-1, 3)
        points = points[np.isfinite(points).all(axis=1)]
    if band_m is not None:
        points = points[np.abs(points[:, 2] - expected_height) <= band_m]
    if points.shape[0] < 100:
        raise VerificationError(
            f"only {points.shape[0]} valid points near the expected table height {expected_height} m; "
            "check that the camera sees the table and that the depth stream is valid"
        )
    return points


@dataclass(frozen=True)
class ReprojectionReport:
    """Board corners predicted from the calibration and robot poses, against the detected ones.

    Attributes:
        view_rms_px: RMS error per view in which the board was found.
        rms_px: RMS over all corners.
        max_px: largest single-corner error.
        missing: indices of samples in which the board was not found.
    """

    view_rms_px: tuple[float, ...]
    rms_px: float
    max_px: float
    missing: tuple[int, ...]


def reproject_board(
    result: HandEyeResult,
    data: Sequence[CalibrationSample] | Sequence[BoardObservation],
    *,
    distortion: LensDistortion | None = None,
) -> ReprojectionReport:
    """Reproject the board into new captures using only the calibration and the recorded flange poses;
    the detected corners are first undistorted with the images' lens ``distortion`` (None: pinhole).

    Raises:
        VerificationError: if the board is found in none of them, or the calibration was made from pose
            pairs (it names no board and no intrinsics).
    """
    board, intrinsics = result.board, result.intrinsics
    if board is None or intrinsics is None:
        raise VerificationError(
            "a calibration from pose pairs names no board or intrinsics to reproject with"
        )
    detector = BoardDetector(board)
    observations = [
        d
        if isinstance(d, BoardObservation)
        else BoardObservation(d.T_base_flange, detector.detect(d.image), d.stamp)
        for d in data
    ]
    observations = undistort_observations(observations, intrinsics, distortion)
    view_rms, errors, missing = [], [], []
    for index, obs in enumerate(observations):
        if obs.detection.count == 0:
            missing.append(index)
            continue
        B = invert(result.X) @ invert(robot_side(result.mode, obs.T_base_flange)) @ result.Y
        err = np.linalg.norm(
            project_points(obs.detection.object_points, B, intrinsics) - obs.detection.image_points,
            axis=1,
        )
        view_rms.append(float(np.sqrt(np.mean(err**2))))
        errors.append(err)
    if not errors:
        raise VerificationError("the board was not found in any verification capture")
    all_err = np.concatenate(errors)
    return ReprojectionReport(
        view_rms_px=tuple(view_rms),
        rms_px=float(np.sqrt(np.mean(all_err**2))),
        max_px=float(all_err.max()),
        missing=tuple(missing),
    )
