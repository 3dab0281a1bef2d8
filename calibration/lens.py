"""Lens distortion of the colour camera: OpenCV's 5 coefficients, or the D435's inverse Brown-Conrady.

Both use the Brown-Conrady polynomial on normalised image coordinates (k1, k2, p1, p2, k3, OpenCV's
order). OpenCV's model maps an ideal (pinhole) point to where the lens puts it; librealsense's
``inverse_brown_conrady`` runs the same polynomial the other way, from the image to the ideal point.
Detected corners are moved to ideal pinhole pixels once, before their board pose is solved, so the rest of
the solve (PnP, covariances, reprojection RMS) works with the pinhole model of ``CameraIntrinsics``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from calibration.errors import InvalidSampleError
from calibration.samples import BoardObservation
from hardware.config import StrictModel
from hardware.types import CameraIntrinsics

_ITERATIONS = 50  # fixed-point steps to invert the polynomial; converges for any real lens's distortion


class LensDistortion(StrictModel):
    """Distortion coefficients (k1, k2, p1, p2, k3) and which way the polynomial runs."""

    model: Literal["opencv", "inverse_brown_conrady"] = "opencv"
    coefficients: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def is_zero(self) -> bool:
        """Whether every coefficient is zero (a pinhole camera)."""
        return not any(self.coefficients)


def camera_distortion(camera: Any) -> LensDistortion | None:
    """The lens distortion a camera reports, or None for a pinhole camera (or one that reports none).

    A camera reports it as ``distortion``: a ``LensDistortion``, or librealsense's five coefficients
    (``rs2_intrinsics.coeffs``, as ``hardware.realsense.RealSenseCamera`` keeps them) with an optional
    ``distortion_model`` naming their direction; without one they are read as the D400 colour stream's
    ``inverse_brown_conrady``, the model librealsense reports for it.

    Raises:
        InvalidSampleError: if the camera reports something other than five finite coefficients, or a
            model other than ``opencv`` / ``inverse_brown_conrady`` (the message names the camera).
    """
    reported = getattr(camera, "distortion", None)
    if reported is None or isinstance(reported, LensDistortion):
        return None if reported is None or reported.is_zero else reported
    name = getattr(camera, "name", type(camera).__name__)
    model = str(getattr(camera, "distortion_model", None) or "inverse_brown_conrady")
    try:
        values = tuple(float(c) for c in reported)
    except (TypeError, ValueError) as err:
        raise InvalidSampleError(
            f"camera {name!r} reports distortion {reported!r}: expected 5 numbers"
        ) from err
    if len(values) != 5 or not all(math.isfinite(c) for c in values):
        raise InvalidSampleError(
            f"camera {name!r} reports distortion {reported!r}: expected 5 finite coefficients "
            "(k1, k2, p1, p2, k3)"
        )
    if model not in ("opencv", "inverse_brown_conrady"):
        raise InvalidSampleError(
            f"camera {name!r} reports a {model!r} lens model; the calibration handles opencv and "
            "inverse_brown_conrady: undistort its images first or pass the distortion explicitly"
        )
    lens = LensDistortion(model=model, coefficients=values)  # type: ignore[arg-type]
    return None if lens.is_zero else lens


def _polynomial(xy: NDArray[np.float64], c: Sequence[float]) -> NDArray[np.float64]:
    k1, k2, p1, p2, k3 = c
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
    return np.column_stack(
        [
            x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
        ]
    )


def _inverse(target: NDArray[np.float64], c: Sequence[float]) -> NDArray[np.float64]:
    """The point the polynomial maps onto ``target`` (fixed-point iteration, as OpenCV undistorts)."""
    xy = target.copy()
    for _ in range(_ITERATIONS):
        xy = xy + (target - _polynomial(xy, c))
    return xy


def _normalised(uv: NDArray[np.float64], k: CameraIntrinsics) -> NDArray[np.float64]:
    return (uv - [k.cx, k.cy]) / [k.fx, k.fy]


def _pixels(xy: NDArray[np.float64], k: CameraIntrinsics) -> NDArray[np.float64]:
    return np.asarray(xy * [k.fx, k.fy] + [k.cx, k.cy])


def distort(uv_ideal: NDArray[np.float64], k: CameraIntrinsics, lens: LensDistortion) -> NDArray[np.float64]:
    """Where the lens puts ideal pinhole pixels (N x 2)."""
    xy = _normalised(uv_ideal, k)
    c = lens.coefficients
    return _pixels(_polynomial(xy, c) if lens.model == "opencv" else _inverse(xy, c), k)


def undistort(uv: NDArray[np.float64], k: CameraIntrinsics, lens: LensDistortion) -> NDArray[np.float64]:
    """Ideal pinhole pixels of image pixels (N x 2); the inverse of ``distort``."""
    xy = _normalised(uv, k)
    c = lens.coefficients
    return _pixels(_inverse(xy, c) if lens.model == "opencv" else _polynomial(xy, c), k)


def undistort_observations(
    observations: Sequence[BoardObservation], k: CameraIntrinsics, lens: LensDistortion | None
) -> list[BoardObservation]:
    """The observations with their corners in ideal pinhole pixels (unchanged without distortion)."""
    if lens is None or lens.is_zero:
        return list(observations)
    out = []
    for obs in observations:
        detection = obs.detection
        if detection.count:
            detection = replace(detection, image_points=undistort(detection.image_points, k, lens))
        out.append(replace(obs, detection=detection))
    return out
