"""Rigid transforms and quaternions in the project's conventions.

``T_a_b`` is the 4x4 pose of frame b in frame a (float64). Quaternions are (x, y, z, w) everywhere;
vendor boundaries convert.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Matrix4 = NDArray[np.float64]


def quat_to_matrix(quat_xyzw: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a unit quaternion (x, y, z, w).

    Raises:
        ValueError: if the quaternion is not finite or has zero norm.
    """
    q = np.asarray(quat_xyzw, dtype=np.float64).reshape(4)
    norm = float(np.linalg.norm(q))
    if not np.isfinite(q).all() or norm < 1e-12:
        raise ValueError(f"quaternion {q.tolist()} is not a finite, non-zero (x, y, z, w) quaternion")
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(rotation: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion (x, y, z, w) of a rotation matrix, with w >= 0."""
    R = np.asarray(rotation, dtype=np.float64)[:3, :3]
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    # Shepperd's method: branch on the largest diagonal term for numerical stability.
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    quat = np.asarray(q, dtype=np.float64)
    quat /= np.linalg.norm(quat)
    return quat if quat[3] >= 0 else -quat


def make_transform(rotation: ArrayLike | None = None, translation: ArrayLike | None = None) -> Matrix4:
    """4x4 transform from a 3x3 rotation (default identity) and a translation (default zero)."""
    T = np.eye(4)
    if rotation is not None:
        T[:3, :3] = np.asarray(rotation, dtype=np.float64)
    if translation is not None:
        T[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return T


def pose_to_matrix(position: ArrayLike, quat_xyzw: ArrayLike) -> Matrix4:
    """4x4 transform from a position and an (x, y, z, w) quaternion."""
    return make_transform(quat_to_matrix(quat_xyzw), position)


def matrix_to_pose(T: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(position, quaternion xyzw) of a 4x4 transform."""
    M = np.asarray(T, dtype=np.float64)
    return M[:3, 3].copy(), matrix_to_quat(M[:3, :3])


def invert(T: ArrayLike) -> Matrix4:
    """Inverse of a rigid transform (uses R^T, not a general matrix inverse)."""
    M = np.asarray(T, dtype=np.float64)
    R = M[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ M[:3, 3]
    return out


# How far (largest entry) a rotation block may be from the nearest orthonormal matrix to count as rigid:
# float32 round trips stay far below it, a matrix rounded to 3 decimals (up to 7.5e-4) does not.
ORTHONORMAL_TOLERANCE = 1e-4


def nearest_orthonormal(R: ArrayLike) -> NDArray[np.float64]:
    """The orthonormal matrix nearest to ``R`` in the Frobenius norm (U V^T of its SVD).

    For a nearly orthonormal ``R`` with a positive determinant this is the nearest rotation.
    """
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=np.float64)[:3, :3])
    return np.asarray(U @ Vt, dtype=np.float64)


def orthonormality_error(R: ArrayLike) -> float:
    """The largest entry of ``|R - nearest_orthonormal(R)|``: 0 for a rotation or a reflection."""
    M = np.asarray(R, dtype=np.float64)[:3, :3]
    return float(np.abs(M - nearest_orthonormal(M)).max())


def rigidity_error(T: ArrayLike) -> str | None:
    """Why ``T`` is not a finite rigid 4x4 transform, or None if it is one."""
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4):
        return f"expected a 4x4 matrix, got shape {M.shape}"
    if not np.isfinite(M).all():
        return "the matrix contains NaN or infinite values"
    if not np.allclose(M[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        return f"the last row must be [0, 0, 0, 1], got {M[3].tolist()}"
    R = M[:3, :3]
    error = orthonormality_error(R)
    if error > ORTHONORMAL_TOLERANCE:
        return (
            f"the rotation block is not orthonormal: an entry is {error:.2g} from the nearest orthonormal "
            f"matrix (at most {ORTHONORMAL_TOLERANCE:g} allowed)"
        )
    if np.linalg.det(R) < 0:
        return "the rotation block is a reflection (determinant -1)"
    return None


def top_down_rotation(yaw: float) -> NDArray[np.float64]:
    """Orientation of a TCP pointing straight down whose x axis (the jaws' closing axis) is at ``yaw``.

    The TCP z axis is the approach direction (base -z). At yaw 0 this is diag(1, -1, -1): the TCP
    orientation at the Rizon 4's home posture, where the flange is diag(-1, 1, -1) (quaternion (0, 1, 0, 0))
    and the gripper is mounted turned 180 deg about the flange z axis. That mount keeps every grasp yaw in
    (-pi/2, pi/2] within joint7's range of +-170 deg from home.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    x_axis = np.array([c, s, 0.0])
    z_axis = np.array([0.0, 0.0, -1.0])
    y_axis = np.cross(z_axis, x_axis)
    return np.column_stack([x_axis, y_axis, z_axis])


def rotation_angle(R_a: ArrayLike, R_b: ArrayLike) -> float:
    """Angle in radians of the relative rotation between two rotation matrices."""
    R = np.asarray(R_a, dtype=np.float64)[:3, :3].T @ np.asarray(R_b, dtype=np.float64)[:3, :3]
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
