"""The error model every solve refines, whether the views come from images or from a pose-pair file.

View i measures the target pose in the camera, ``B_i`` = T_cam_target (PnP on the board corners, or the
user's own detector), and the model predicts it from the recorded flange pose: ``B_i = X^-1 P_i^-1 Y``
(see ``calibration`` for ``P``, ``X``, ``Y``). The difference ``r_i = log(B_meas^-1 B_pred)`` (rotation
vector, translation, in the target frame) has the covariance

    C_i = C_meas,i + diag(tau_r^2 I3, tau_t^2 I3) + G_i S_robot G_i^T

- ``C_meas,i``: the measurement's own covariance (the PnP covariance at the pooled corner noise, or the
  covariance a pose-pair file gives);
- ``tau``: per-view target-pose noise the corners do not show (a detection at distance, blur, a slightly
  bent board), one value for all views, estimated from how well the views agree with each other;
- ``G_i S_robot G_i^T``: the stated robot pose noise carried into the target frame.

The flange-pose errors are marginalised rather than estimated, so a solve has 12 unknowns (X and Y) for
any number of views and takes milliseconds; each view's most likely flange correction is still reported.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calibration import HandEyeMode
from calibration.lie import adjoints, batch_invert, log_transforms, right_jacobian_inverse, rotvecs
from hardware.transforms import Matrix4, invert

ROT, TRA = slice(0, 3), slice(3, 6)


@dataclass(frozen=True)
class PoseViews:
    """The measured target poses of a solve and their flange poses.

    Attributes:
        mode: calibration mode.
        flange: recorded T_base_flange, N x 4 x 4.
        measured: measured T_cam_target, N x 4 x 4.
        covariance: each measurement's own covariance, N x 6 x 6 (rad, m; target frame).
        robot_sigma: stated robot pose noise per axis (3 x rad, 3 x m; flange frame).
    """

    mode: HandEyeMode
    flange: NDArray[np.float64]
    measured: NDArray[np.float64]
    covariance: NDArray[np.float64]
    robot_sigma: NDArray[np.float64]

    @property
    def n(self) -> int:
        """Number of views."""
        return int(self.flange.shape[0])

    def subset(self, indices: Sequence[int]) -> PoseViews:
        """The views ``indices`` (repeats allowed, for the bootstrap)."""
        k = np.asarray(indices, dtype=np.intp)
        return PoseViews(self.mode, self.flange[k], self.measured[k], self.covariance[k], self.robot_sigma)

    def predicted(self, X: Matrix4, Y: Matrix4) -> NDArray[np.float64]:
        """T_cam_target each view should see at the recorded flange pose: ``X^-1 P_i^-1 Y``."""
        P_inv = batch_invert(self.flange) if self.mode == "eye_in_hand" else self.flange
        return invert(X) @ P_inv @ Y

    def residuals(self, X: Matrix4, Y: Matrix4) -> NDArray[np.float64]:
        """``log(B_meas^-1 B_pred)`` per view, N x 6."""
        return log_transforms(batch_invert(self.measured) @ self.predicted(X, Y))

    def jacobian(self, X: Matrix4, Y: Matrix4) -> NDArray[np.float64]:
        """d(residuals)/d(a, b) for ``X exp(a)``, ``Y exp(b)``, N x 6 x 12 (exact to first order).

        ``B_meas^-1 B_pred`` becomes ``D exp(xi)`` with ``xi = -Ad(B_pred^-1) a + b``; the residual of
        ``D exp(xi)`` moves by ``J_r^-1(w) xi_w`` in rotation and ``R_D xi_v`` in translation.
        """
        B = self.predicted(X, Y)
        D = batch_invert(self.measured) @ B
        M = np.zeros((self.n, 6, 6))
        M[:, ROT, ROT] = right_jacobian_inverse(rotvecs(D[:, :3, :3]))
        M[:, TRA, TRA] = D[:, :3, :3]
        J = np.empty((self.n, 6, 12))
        J[:, :, :6] = -M @ adjoints(batch_invert(B))
        J[:, :, 6:] = M
        return J

    def robot_jacobian(self, Y: Matrix4) -> NDArray[np.float64]:
        """How a flange correction ``F_i exp(d_i)`` moves the predicted target pose: ``xi_i = G_i d_i``.

        With ``B = L exp(s d) R`` the correction appears right of B as ``s Ad(R^-1) d``.
        """
        Y_inv = invert(Y)
        if self.mode == "eye_in_hand":
            return -adjoints(Y_inv @ self.flange)  # B = X^-1 exp(-d) (F^-1 Y)
        return adjoints(np.tile(Y_inv, (self.n, 1, 1)))  # B = (X^-1 F) exp(d) Y

    def total_covariance(self, Y: Matrix4, tau: NDArray[np.float64]) -> NDArray[np.float64]:
        """``C_i`` of every view (N x 6 x 6) at target-pose noise ``tau`` = (rad, m)."""
        G = self.robot_jacobian(Y)
        robot = G @ (self.robot_sigma**2 * np.eye(6)) @ G.transpose(0, 2, 1)
        target = np.diag(np.repeat(np.asarray(tau, dtype=np.float64) ** 2, 3))
        return self.covariance + robot + target
