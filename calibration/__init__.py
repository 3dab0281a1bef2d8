"""Hand-eye calibration of a camera on (or beside) the arm with a ChArUco board.

Two modes share one code path. Every relation is written as ``Y = P_i @ X @ B_i`` where ``B_i`` is the
board pose seen by the camera in view i (T_cam_board) and

- eye-in-hand (camera on the flange): ``P_i = T_base_flange``, ``X = T_flange_cam``, ``Y = T_base_board``;
- eye-to-hand (fixed camera, board on the flange): ``P_i = T_flange_base``, ``X = T_base_cam``,
  ``Y = T_flange_board``.

This module holds the vocabulary every submodule shares: the modes, and the exception hierarchy (defined
in ``errors``, importable from here). Submodules: ``board`` (target description), ``detect`` (corners and
board poses), ``lens`` (distortion), ``samples`` (captures and board observations), ``poses`` (robot poses
to visit), ``solvers`` (OpenCV closed forms and motion screening), ``measurements`` (views as target-pose
measurements with covariances), ``pose_model`` and ``pose_fit`` (the error model with its per-view
target-pose noise, and its fit), ``design`` (the error a set of motions can reach, before solving),
``uncertainty`` (leave-one-out, bootstrap, the headline interval), ``reports`` (per-view and per-method
evidence), ``result`` (the calibration file), ``ros`` (the easy_handeye / ROS layout), ``joint`` (the views
a solve keeps), ``solve`` (the solve every input shares), ``pipeline`` (from images), ``pairs`` (from a
pose-pair file), ``recording`` (samples on disk for an offline solve), ``session`` (capturing samples on a
cell), ``verify`` (table plane and board reprojection checks), ``synthetic`` (rendered and projected test
data).
"""

from __future__ import annotations

from typing import Literal, NamedTuple, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calibration.errors import (
    BoardNotFoundError,
    CalibrationError,
    CalibrationFileError,
    DegenerateMotionError,
    InvalidSampleError,
    PoseGenerationError,
    QualityCheckError,
    SolverError,
    TooFewViewsError,
    VerificationError,
)
from hardware.transforms import invert

HandEyeMode = Literal["eye_in_hand", "eye_to_hand"]
MODES: tuple[str, ...] = get_args(HandEyeMode)

__all__ = [
    "MODES",
    "BoardNotFoundError",
    "CalibrationError",
    "CalibrationFileError",
    "DegenerateMotionError",
    "HandEyeMode",
    "InvalidSampleError",
    "MountFrames",
    "PoseGenerationError",
    "QualityCheckError",
    "SolverError",
    "TooFewViewsError",
    "VerificationError",
    "check_mode",
    "mount_frames",
    "robot_side",
]


def check_mode(mode: str) -> HandEyeMode:
    """Return ``mode`` if it names a calibration mode.

    Raises:
        ValueError: if it is neither ``eye_in_hand`` nor ``eye_to_hand``.
    """
    if mode not in MODES:
        raise ValueError(f"unknown calibration mode {mode!r}; expected one of {list(MODES)}")
    return mode  # type: ignore[return-value]


def robot_side(mode: HandEyeMode, T_base_flange: ArrayLike) -> NDArray[np.float64]:
    """The robot-side pose ``P`` of the relation ``Y = P X B`` for one measured flange pose."""
    T = np.asarray(T_base_flange, dtype=np.float64)
    return T.copy() if check_mode(mode) == "eye_in_hand" else invert(T)


class MountFrames(NamedTuple):
    """Frame names of a mode: where the camera is mounted and where the board is fixed."""

    camera_parent: str
    board_parent: str


def mount_frames(mode: HandEyeMode) -> MountFrames:
    """The frames ``X`` and ``Y`` are expressed in for ``mode``."""
    if check_mode(mode) == "eye_in_hand":
        return MountFrames(camera_parent="flange", board_parent="base")
    return MountFrames(camera_parent="base", board_parent="flange")
