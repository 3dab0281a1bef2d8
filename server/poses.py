"""Camera and flange poses as requests send them: refused when not rigid, repaired when only rounded.

A pose typed in or printed with 3 decimals is off orthonormal by up to 7.5e-4 (largest entry from the
nearest rotation); its nearest rotation is the pose meant, so it is used with a warning in the answer. A
pose further off is a wrong matrix (a scale, a shear, a transposed block) and is refused, saying how far
off it is. The measure is :func:`hardware.transforms.orthonormality_error`, the one that decides what
counts as rigid everywhere in the project.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hardware.transforms import nearest_orthonormal, orthonormality_error, rigidity_error

# Largest orthonormality error (largest entry from the nearest rotation) a request's pose may have and
# still be re-orthonormalised: 3-decimal rounding stays below it.
MAX_REPAIRED_ERROR = 1e-3


@dataclass(frozen=True)
class CheckedPose:
    """A request's pose after checking: the matrix to use and, if it was repaired, what was done."""

    matrix: list[list[float]]
    warning: str | None = None


def check_pose(value: list[list[float]], *, name: str) -> CheckedPose:
    """Accept a rigid 4x4 pose, re-orthonormalise a nearly rigid one, refuse anything else.

    Args:
        value: the pose as 4 rows of 4 numbers.
        name: the field's name for messages (``T_base_cam``, ``views[1].T_base_flange``).

    Returns:
        The pose to use (the nearest rotation replacing a rounded rotation block) and any warning.

    Raises:
        ValueError: if ``value`` is not 4 x 4, not finite, has a wrong last row, is a reflection or its
            rotation block is more than :data:`MAX_REPAIRED_ERROR` off orthonormal.
    """
    if len(value) != 4 or any(len(row) != 4 for row in value):
        raise ValueError("must be a 4x4 matrix given as 4 rows of 4 numbers")
    problem = rigidity_error(value)
    if problem is None:
        return CheckedPose(value)
    M = np.asarray(value, dtype=np.float64)
    if not np.isfinite(M).all() or "orthonormal" not in problem:
        raise ValueError(f"not a rigid transform: {problem}")
    error = orthonormality_error(M)
    if error > MAX_REPAIRED_ERROR:
        raise ValueError(
            f"not a rigid transform: the rotation block is not orthonormal: an entry is {error:.2g} from the "
            f"nearest rotation, more than the {MAX_REPAIRED_ERROR:g} a rounded pose is repaired within: send "
            "the pose at full precision (a scaled, sheared or transposed block is not a rotation)"
        )
    repaired = M.copy()
    repaired[:3, :3] = nearest_orthonormal(M)
    if np.linalg.det(repaired[:3, :3]) < 0:
        raise ValueError("not a rigid transform: the rotation block is a reflection (determinant -1)")
    return CheckedPose(
        repaired.tolist(),
        f"{name}'s rotation block was {error:.2g} off orthonormal (rounded?); its nearest rotation was "
        "used: send poses at full precision",
    )
