"""What a calibration is made from: captures (image + flange pose) and the board corners found in them."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calibration.board import BoardSpec
from calibration.detect import BoardDetection, BoardDetector
from calibration.errors import InvalidSampleError
from hardware.transforms import Matrix4, rigidity_error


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
class BoardObservation:
    """The board corners detected in one image, with the flange pose of the same moment."""

    T_base_flange: Matrix4
    detection: BoardDetection
    stamp: float = 0.0


def pose_problem(T: NDArray[np.float64], what: str) -> None:
    """Raise InvalidSampleError naming ``what`` if ``T`` is not a finite rigid 4x4 transform."""
    problem = rigidity_error(np.asarray(T, dtype=np.float64))
    if problem is not None:
        raise InvalidSampleError(f"{what} is not a rigid transform: {problem}")


def detect_samples(samples: Sequence[CalibrationSample], board: BoardSpec) -> list[BoardObservation]:
    """Corners of every sample (empty detections where the board is not seen)."""
    detector = BoardDetector(board)
    return [BoardObservation(s.T_base_flange, detector.detect(s.image), s.stamp) for s in samples]
