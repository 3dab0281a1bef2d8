"""Small rigid motions in batches: rotation vectors, (rotation vector, translation) twists and adjoints.

A twist ``xi = (w, v)`` (rad, m) moves a transform in its own frame: ``T @ exp(xi)`` with
``exp(xi) = [[Rodrigues(w), v], [0, 1]]``. To first order that is the SE(3) exponential, which is all the
error model needs, and its inverse (``log``) is exact, so residuals and their Jacobians agree.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation


def skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cross-product matrices (N x 3 x 3) of vectors (N x 3)."""
    K = np.zeros((v.shape[0], 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return K


def rotations(rotvecs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrices (N x 3 x 3) of rotation vectors (N x 3), Rodrigues' formula."""
    theta = np.linalg.norm(rotvecs, axis=1)
    safe = np.where(theta < 1e-12, 1.0, theta)
    K = skew(rotvecs / safe[:, None])
    s, c = np.sin(theta)[:, None, None], (1 - np.cos(theta))[:, None, None]
    return np.eye(3) + s * K + c * (K @ K)


def exp_twists(twists: NDArray[np.float64]) -> NDArray[np.float64]:
    """Transforms (N x 4 x 4) of twists (N x 6: rotation vector, translation)."""
    T = np.tile(np.eye(4), (twists.shape[0], 1, 1))
    T[:, :3, :3] = rotations(twists[:, :3])
    T[:, :3, 3] = twists[:, 3:]
    return T


def exp_twist(twist: NDArray[np.float64]) -> NDArray[np.float64]:
    """The transform of one twist (6,)."""
    return exp_twists(np.asarray(twist, dtype=np.float64).reshape(1, 6))[0]


def rotvecs(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vectors (N x 3) of rotation matrices (N x 3 x 3).

    ``theta = atan2(|v|, (tr R - 1) / 2)`` with ``v`` the axial part of R is exact and fast up to near a
    half turn, where ``v`` vanishes; those few are left to scipy's quaternion route.
    """
    v = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    s = np.linalg.norm(v, axis=1)
    theta = np.arctan2(s, 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0))
    scale = np.where(s < 1e-12, 1.0, theta / np.where(s < 1e-12, 1.0, s))
    out = v * scale[:, None]
    near_half_turn = theta > 3.0
    if near_half_turn.any():
        out[near_half_turn] = Rotation.from_matrix(R[near_half_turn]).as_rotvec()
    return np.asarray(out)


def log_transforms(T: NDArray[np.float64]) -> NDArray[np.float64]:
    """Twists (N x 6) of transforms (N x 4 x 4); the inverse of ``exp_twists``."""
    return np.column_stack([rotvecs(T[:, :3, :3]), T[:, :3, 3]])


def batch_invert(T: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverses of rigid transforms (N x 4 x 4)."""
    out = np.tile(np.eye(4), (T.shape[0], 1, 1))
    Rt = np.transpose(T[:, :3, :3], (0, 2, 1))
    out[:, :3, :3] = Rt
    out[:, :3, 3] = -np.einsum("nij,nj->ni", Rt, T[:, :3, 3])
    return out


def adjoints(T: NDArray[np.float64]) -> NDArray[np.float64]:
    """Adjoint matrices (N x 6 x 6): ``T exp(xi) T^-1 = exp(Ad(T) xi)`` to first order."""
    R, t = T[:, :3, :3], T[:, :3, 3]
    Ad = np.zeros((T.shape[0], 6, 6))
    Ad[:, :3, :3] = R
    Ad[:, 3:, 3:] = R
    Ad[:, 3:, :3] = skew(t) @ R
    return Ad


def right_jacobian_inverse(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """``J_r^-1(w)`` (N x 3 x 3): ``log(R(w) R(d)) = w + J_r^-1(w) d`` to first order in d."""
    theta = np.linalg.norm(w, axis=1)
    K = skew(w)
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    coef = np.where(small, 1.0 / 12.0, 1.0 / t**2 - (1 + np.cos(t)) / (2 * t * np.sin(t)))
    return np.eye(3) + 0.5 * K + coef[:, None, None] * (K @ K)
