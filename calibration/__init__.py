"""Hand-eye calibration of a camera on (or beside) the arm with a ChArUco board.

Two modes share one code path. Every relation is written as ``Y = P_i @ X @ B_i`` where ``B_i`` is the
board pose seen by the camera in view i (T_cam_board) and

- eye-in-hand (camera on the flange): ``P_i = T_base_flange``, ``X = T_flange_cam``, ``Y = T_base_board``;
- eye-to-hand (fixed camera, board on the flange): ``P_i = T_flange_base``, ``X = T_base_cam``,
  ``Y = T_flange_board``.

This module holds the vocabulary every submodule shares: the modes and the exception hierarchy.
Submodules: ``board`` (target description), ``detect`` (corners and board poses), ``poses`` (robot poses to
visit), ``solvers`` (OpenCV closed forms and motion screening), ``refine`` (joint nonlinear refinement),
``uncertainty`` (leave-one-out and bootstrap), ``result`` (the calibration file), ``verify`` (table plane
and board reprojection checks), ``synthetic`` (rendered and projected test data), ``session`` (the
end-to-end entry points).
"""

from __future__ import annotations

from typing import Literal, NamedTuple, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.transforms import invert

HandEyeMode = Literal["eye_in_hand", "eye_to_hand"]
MODES: tuple[str, ...] = get_args(HandEyeMode)


class CalibrationError(RuntimeError):
    """A calibration could not be computed or did not pass its checks."""


class InvalidSampleError(CalibrationError, ValueError):
    """A sample or a recorded file is malformed (NaN pose, wrong image type, missing file)."""


class CalibrationFileError(CalibrationError, ValueError):
    """A calibration file is malformed, of an unknown format, or internally inconsistent."""


class BoardNotFoundError(CalibrationError):
    """The calibration board was not detected in any image."""


class TooFewViewsError(CalibrationError):
    """Fewer views survived detection and screening than the solver needs."""


class DegenerateMotionError(CalibrationError):
    """The robot motions do not constrain the hand-eye transform (e.g. all rotations about one axis)."""


class SolverError(CalibrationError):
    """No closed-form method produced a valid transform, or the refinement failed."""


class QualityCheckError(CalibrationError):
    """A result failed its quality checks; it is not written to disk."""


class VerificationError(CalibrationError):
    """A verification check could not be carried out (no table in the depth, no board in the images)."""


class PoseGenerationError(CalibrationError):
    """Not enough reachable, collision-free poses with the board in view could be found."""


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
