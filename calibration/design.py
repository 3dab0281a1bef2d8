"""What a set of motions can reach, predicted before anything is solved, and which rotations to add.

The information the views carry about (X, Y) under the error model (``pose_model``) follows from the
measured target poses alone: the Jacobian of ``B_i = X^-1 P_i^-1 Y`` with respect to X and Y depends on
``B_i`` (and, through the robot noise, on a rough Y). Its inverse at the assumed noise is the covariance
the refinement will reach, so a design whose predicted 95 % error exceeds the limits is refused before
the refinement and the bootstrap run. The least-determined directions say what to add: a translation
of the mount along an axis is fixed only by rotations about axes across it, and likewise for rotation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from calibration import HandEyeMode, robot_side
from calibration.board import BoardSpec
from calibration.measurements import pnp_covariance
from calibration.pose_fit import information, norm_quantile
from calibration.pose_model import ROT, TRA, PoseViews
from hardware.transforms import Matrix4, invert, make_transform
from hardware.types import CameraIntrinsics


@dataclass(frozen=True)
class DesignPrediction:
    """The error the views' motions can reach.

    Attributes:
        translation_mm: predicted ``level`` quantile of the mount's translation error.
        rotation_deg: predicted ``level`` quantile of its rotation error.
        level: the quantile, e.g. 0.95.
        weakest_translation: unit axis (in ``frame``) along which the mount's translation is least known.
        weakest_rotation: unit axis (in ``frame``) about which its rotation is least known.
        largest_rotation_deg: largest rotation between two views' robot poses.
        frame: the frame the axes are given in (``flange`` for eye-in-hand, ``base`` for eye-to-hand).
    """

    translation_mm: float
    rotation_deg: float
    level: float
    weakest_translation: NDArray[np.float64]
    weakest_rotation: NDArray[np.float64]
    largest_rotation_deg: float
    frame: str

    def problem(self, *, max_translation_mm: float, max_rotation_deg: float) -> str | None:
        """Why the design is refused (what to add), or None if it is predicted within the limits."""
        t_bad = not self.translation_mm <= max_translation_mm
        r_bad = not self.rotation_deg <= max_rotation_deg
        if not (t_bad or r_bad):
            return None
        axis = self.weakest_translation if t_bad else self.weakest_rotation
        a, b = _perpendicular(axis)
        what = "translation along" if t_bad else "rotation about"
        return (
            f"these motions are predicted to reach only {self.translation_mm:.2f} mm / "
            f"{self.rotation_deg:.3f} deg ({self.level:.0%}; limits {max_translation_mm:g} mm / "
            f"{max_rotation_deg:g} deg) before solving: the largest rotation between two poses is "
            f"{self.largest_rotation_deg:.1f} deg, and the mount's {what} {_fmt(axis)} in the {self.frame} "
            f"frame is least determined. Add poses rotated by 15-30 deg about {_fmt(a)} and about {_fmt(b)} "
            f"(axes across it, in the {self.frame} frame)"
        )


def _fmt(v: NDArray[np.float64]) -> str:
    return "(" + ", ".join(f"{x:+.2f}" for x in v) + ")"


def _perpendicular(axis: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Two unit axes across ``axis``; the first is the one nearest a coordinate axis, for readability."""
    _, _, vt = np.linalg.svd(axis.reshape(1, 3))
    a, b = vt[1], vt[2]
    basis = np.column_stack([a, b])
    # Rotate the pair within its plane so that one lies as close to a coordinate axis as possible.
    best = max(range(3), key=lambda k: float(np.linalg.norm(basis[k])))
    first = basis @ basis[best]
    first /= np.linalg.norm(first)
    second = np.cross(axis, first)
    return first, second / np.linalg.norm(second)


def predict_design(
    views: PoseViews, X: Matrix4, Y: Matrix4, *, tau: NDArray[np.float64], level: float = 0.95
) -> DesignPrediction:
    """The error of the mount the views can reach at target-pose noise ``tau`` (rad, m).

    ``X`` and ``Y`` are rough (a closed form, or CAD values): the information depends on them only
    through the robot-noise term and the frame the axes are reported in.
    """
    cov = np.linalg.pinv(information(views, X, Y, tau=tau))
    R = X[:3, :3]
    rotation, translation = R @ cov[ROT, ROT] @ R.T, R @ cov[TRA, TRA] @ R.T
    rot = Rotation.from_matrix(views.flange[:, :3, :3])  # P or P^-1: the same relative angles
    largest = 0.0
    for i in range(views.n):
        largest = max(largest, float(np.degrees((rot[i].inv() * rot).magnitude().max())))
    return DesignPrediction(
        translation_mm=norm_quantile(translation, level) * 1000.0,
        rotation_deg=float(np.degrees(norm_quantile(rotation, level))),
        level=level,
        weakest_translation=np.linalg.eigh(translation)[1][:, -1],
        weakest_rotation=np.linalg.eigh(rotation)[1][:, -1],
        largest_rotation_deg=largest,
        frame="flange" if views.mode == "eye_in_hand" else "base",
    )


def predict_planned(
    *,
    mode: HandEyeMode,
    poses: Sequence[Matrix4],
    board: BoardSpec,
    intrinsics: CameraIntrinsics,
    X_guess: Matrix4,
    Y_guess: Matrix4,
    target_noise: NDArray[np.float64],
    robot: NDArray[np.float64],
    corner_noise_px: float = 0.3,
    level: float = 0.95,
) -> DesignPrediction:
    """What planned flange ``poses`` can reach, before the robot moves: the board poses the nominal mount
    and board pose predict, each with the PnP covariance of all its corners at ``corner_noise_px``."""
    centre = make_transform(translation=board.center)
    corners = board.object_points() - board.center
    B = [invert(X_guess) @ invert(robot_side(mode, T)) @ Y_guess @ centre for T in poses]
    views = PoseViews(
        mode=mode,
        flange=np.stack([np.asarray(T, dtype=np.float64) for T in poses]),
        measured=np.stack(B),
        covariance=np.stack([pnp_covariance(corners, T, intrinsics.matrix, corner_noise_px) for T in B]),
        robot_sigma=robot,
    )
    return predict_design(views, X_guess, Y_guess @ centre, tau=target_noise, level=level)
