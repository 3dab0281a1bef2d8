"""Joint nonlinear refinement of the hand-eye transform on the raw board corners.

Unknowns: the mount ``X``, the board pose ``Y`` and a small correction ``d_i`` to every recorded flange
pose (``T_base_flange_i @ exp(d_i)``, rotation vector + translation in the flange frame). The cost is the
reprojection error of every corner in every view, whitened by the corner noise, plus ``d_i`` whitened by
the stated robot pose noise: a maximum a posteriori estimate when both noises are Gaussian. Robot pose
error is thus attributed to the robot instead of being forced into the mount, each corner counts with
its real geometric weight (closed forms weigh whole views equally), and the optimum does not depend on
the order of the samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import Field
from scipy.optimize import OptimizeResult, least_squares

from calibration import HandEyeMode, SolverError
from calibration.detect import BoardDetection
from hardware.config import StrictModel
from hardware.transforms import Matrix4, invert


class RobotPoseNoise(StrictModel):
    """Stated standard deviation of the robot's reported flange pose, per axis."""

    translation_m: float = Field(default=1e-4, gt=0.0)
    rotation_deg: float = Field(default=0.01, gt=0.0)


def rotations(rotvecs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrices (N x 3 x 3) of rotation vectors (N x 3), Rodrigues' formula."""
    theta = np.linalg.norm(rotvecs, axis=1)
    safe = np.where(theta < 1e-12, 1.0, theta)
    k = rotvecs / safe[:, None]
    K = np.zeros((rotvecs.shape[0], 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(theta)[:, None, None], (1 - np.cos(theta))[:, None, None]
    return np.eye(3) + s * K + c * (K @ K)


def twists_to_transforms(twists: NDArray[np.float64]) -> NDArray[np.float64]:
    """Transforms (N x 4 x 4) of (rotation vector, translation) rows (N x 6)."""
    T = np.tile(np.eye(4), (twists.shape[0], 1, 1))
    T[:, :3, :3] = rotations(twists[:, :3])
    T[:, :3, 3] = twists[:, 3:]
    return T


def _batch_invert(T: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.tile(np.eye(4), (T.shape[0], 1, 1))
    Rt = np.transpose(T[:, :3, :3], (0, 2, 1))
    out[:, :3, :3] = Rt
    out[:, :3, 3] = -np.einsum("nij,nj->ni", Rt, T[:, :3, 3])
    return out


@dataclass(frozen=True)
class Refinement:
    """Outcome of the joint refinement.

    Attributes:
        X: refined mount (T_flange_cam or T_base_cam).
        Y: refined board pose (T_base_board or T_flange_board).
        corrections: per-view flange-pose corrections, N x 6 (rad, m).
        view_rms_px: per-view reprojection RMS with the corrected robot poses.
        view_rms_nominal_px: per-view reprojection RMS with the robot poses as recorded.
        correction_sigmas: per-view size of the correction in units of the stated robot noise
            (the norm of the whitened 6-vector; about 1-3 when the stated noise is right).
        rms_px: overall reprojection RMS (corrected poses).
        X_sigma: 1-sigma of X from the Gauss-Newton covariance (rotation rad x3, translation m x3),
            scaled by the fit's reduced chi-square when it exceeds 1.
        iterations: function evaluations used.
    """

    X: Matrix4
    Y: Matrix4
    corrections: NDArray[np.float64]
    view_rms_px: NDArray[np.float64]
    view_rms_nominal_px: NDArray[np.float64]
    correction_sigmas: NDArray[np.float64]
    rms_px: float
    X_sigma: NDArray[np.float64]
    iterations: int


class _Problem:
    """Residuals of the refinement with all corners packed into flat arrays."""

    def __init__(
        self,
        *,
        mode: HandEyeMode,
        T_base_flange: Sequence[Matrix4],
        detections: Sequence[BoardDetection],
        K: NDArray[np.float64],
        corner_sigma_px: float,
        robot_noise: RobotPoseNoise,
    ) -> None:
        self.mode = mode
        self.flange = np.stack([np.asarray(T, dtype=np.float64) for T in T_base_flange])
        self.view = np.concatenate([np.full(d.count, i) for i, d in enumerate(detections)])
        self.obj = np.concatenate([d.object_points for d in detections])
        self.img = np.concatenate([d.image_points for d in detections])
        self.K = K
        self.n_views = len(detections)
        self.corner_sigma = corner_sigma_px
        self.prior_sigma = np.array(
            [np.radians(robot_noise.rotation_deg)] * 3 + [robot_noise.translation_m] * 3
        )

    def board_in_camera(
        self, X: Matrix4, Y: Matrix4, corrections: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        flange = self.flange @ twists_to_transforms(corrections)
        P_inv = _batch_invert(flange) if self.mode == "eye_in_hand" else flange
        return invert(X) @ P_inv @ Y

    def pixel_errors(self, X: Matrix4, Y: Matrix4, corrections: NDArray[np.float64]) -> NDArray[np.float64]:
        B = self.board_in_camera(X, Y, corrections)[self.view]
        p = np.einsum("nij,nj->ni", B[:, :3, :3], self.obj) + B[:, :3, 3]
        uv = p[:, :2] / p[:, 2:3]
        projected = uv * self.K[[0, 1], [0, 1]] + self.K[[0, 1], [2, 2]]
        return projected - self.img

    def unpack(
        self, x: NDArray[np.float64], X0: Matrix4, Y0: Matrix4
    ) -> tuple[Matrix4, Matrix4, NDArray[np.float64]]:
        local = twists_to_transforms(x[:12].reshape(2, 6))
        return X0 @ local[0], Y0 @ local[1], x[12:].reshape(self.n_views, 6)

    def residuals(self, x: NDArray[np.float64], X0: Matrix4, Y0: Matrix4) -> NDArray[np.float64]:
        X, Y, d = self.unpack(x, X0, Y0)
        pixels = self.pixel_errors(X, Y, d) / self.corner_sigma
        return np.concatenate([pixels.ravel(), (d / self.prior_sigma).ravel()])

    def jacobian(self, x: NDArray[np.float64], X0: Matrix4, Y0: Matrix4) -> NDArray[np.float64]:
        """Dense Jacobian by forward differences, exploiting that correction d_i moves only view i.

        The 12 columns of X and Y are differenced one by one; the 6N correction columns in 6 groups (the
        k-th component of every d_i at once), which is exact because views do not share corrections.
        The prior rows are linear and filled in directly.
        """
        base = self.residuals(x, X0, Y0)
        n_pix = 2 * self.view.size
        J = np.zeros((base.size, x.size))
        for j in range(12):
            step = np.zeros_like(x)
            step[j] = _STEP
            J[:n_pix, j] = (self.residuals(x + step, X0, Y0)[:n_pix] - base[:n_pix]) / _STEP
        rows = np.arange(n_pix)
        row_view = np.repeat(self.view, 2)
        for k in range(6):
            step = np.zeros_like(x)
            step[12 + k :: 6] = _STEP
            J[rows, 12 + 6 * row_view + k] = (self.residuals(x + step, X0, Y0)[:n_pix] - base[:n_pix]) / _STEP
        prior = np.arange(6 * self.n_views)
        J[n_pix + prior, 12 + prior] = 1.0 / np.tile(self.prior_sigma, self.n_views)
        return J


_STEP = 1e-7  # rad or m; residuals are whitened pixels of order one, so this keeps both error terms small


def per_view_rms(errors: NDArray[np.float64], view: NDArray[np.int_], n_views: int) -> NDArray[np.float64]:
    """RMS pixel error of each view from per-corner (du, dv) errors."""
    sq = np.bincount(view, weights=np.sum(errors**2, axis=1), minlength=n_views)
    counts = np.bincount(view, minlength=n_views)
    return np.sqrt(sq / np.maximum(counts, 1))


def refine(
    *,
    mode: HandEyeMode,
    T_base_flange: Sequence[Matrix4],
    detections: Sequence[BoardDetection],
    K: NDArray[np.float64],
    X0: Matrix4,
    Y0: Matrix4,
    corner_sigma_px: float,
    robot_noise: RobotPoseNoise,
    loss: str = "linear",
    covariance: bool = True,
) -> Refinement:
    """Minimise whitened reprojection error plus the robot-pose prior, starting from ``X0``, ``Y0``.

    Args:
        mode: calibration mode.
        T_base_flange: recorded flange poses, one per view.
        detections: corners of each view (same order).
        K: 3x3 camera matrix.
        X0: initial mount (e.g. the best closed-form estimate).
        Y0: initial board pose.
        corner_sigma_px: corner noise standard deviation per image axis.
        robot_noise: stated robot pose noise (the prior on the corrections).
        loss: scipy ``least_squares`` loss (``linear``, or ``soft_l1``/``huber`` to damp outliers).
        covariance: compute the Gauss-Newton covariance of X.

    Raises:
        SolverError: if the optimiser fails or produces non-finite values.
    """
    problem = _Problem(
        mode=mode,
        T_base_flange=T_base_flange,
        detections=detections,
        K=K,
        corner_sigma_px=corner_sigma_px,
        robot_noise=robot_noise,
    )
    # The corrections are optimised in units of their prior sigma so every parameter is of order one;
    # raw, their prior rows would weigh 1e4 per metre and make the trust-region steps ill-conditioned.
    scale = np.concatenate([np.ones(12), np.tile(problem.prior_sigma, problem.n_views)])
    fit = _least_squares(problem, scale, X0=X0, Y0=Y0, loss=loss)
    X, Y, d = problem.unpack(fit.x * scale, X0, Y0)
    errors = problem.pixel_errors(X, Y, d)
    nominal = problem.pixel_errors(X, Y, np.zeros_like(d))
    sigma = _X_sigma(fit) if covariance else np.full(6, np.nan)
    return Refinement(
        X=X,
        Y=Y,
        corrections=d,
        view_rms_px=per_view_rms(errors, problem.view, problem.n_views),
        view_rms_nominal_px=per_view_rms(nominal, problem.view, problem.n_views),
        correction_sigmas=np.linalg.norm(d / problem.prior_sigma, axis=1),
        rms_px=float(np.sqrt(np.mean(np.sum(errors**2, axis=1)))),
        X_sigma=sigma,
        iterations=int(fit.nfev),
    )


def _least_squares(
    problem: _Problem, scale: NDArray[np.float64], *, X0: Matrix4, Y0: Matrix4, loss: str
) -> OptimizeResult:
    """Run the optimiser on the scaled parameters ``z = x / scale``, starting at zero (``X0``, ``Y0``).

    Raises:
        SolverError: if it fails or produces non-finite values.
    """

    def residuals(z: NDArray[np.float64]) -> NDArray[np.float64]:
        return problem.residuals(z * scale, X0, Y0)

    def jacobian(z: NDArray[np.float64]) -> NDArray[np.float64]:
        return problem.jacobian(z * scale, X0, Y0) * scale

    fit = least_squares(
        residuals,
        np.zeros(scale.size),
        jac=jacobian,
        # MINPACK's Levenberg-Marquardt (QR based) is the fastest here; robust losses need "trf".
        method="lm" if loss == "linear" else "trf",
        loss=loss,
        **({} if loss == "linear" else {"f_scale": 3.0, "tr_solver": "exact"}),
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-10,
        max_nfev=100,
    )
    if fit.status <= 0 or not np.isfinite(fit.x).all():
        raise SolverError(f"the joint refinement did not converge: {fit.message}")
    return fit


def _X_sigma(fit: OptimizeResult) -> NDArray[np.float64]:
    """1-sigma of X (rotation rad x3, translation m x3) from the Gauss-Newton covariance of ``fit``."""
    # X's columns are unscaled, so its block is in rad and m directly.
    J = np.asarray(fit.jac)
    dof = max(fit.fun.size - fit.x.size, 1)
    chi2 = max(1.0, 2.0 * fit.cost / dof)
    normal = J.T @ J
    unit = np.eye(fit.x.size)[:, :6]
    try:
        cov = np.linalg.solve(normal, unit)[:6] * chi2
    except np.linalg.LinAlgError:
        cov = (np.linalg.pinv(normal) @ unit)[:6] * chi2
    return np.asarray(np.sqrt(np.clip(np.diag(cov), 0.0, None)))


def reprojection_rms(
    *,
    mode: HandEyeMode,
    T_base_flange: Sequence[Matrix4],
    detections: Sequence[BoardDetection],
    K: NDArray[np.float64],
    X: Matrix4,
    Y: Matrix4,
) -> NDArray[np.float64]:
    """Per-view reprojection RMS (px) of a candidate (X, Y) with the robot poses as recorded."""
    problem = _Problem(
        mode=mode,
        T_base_flange=T_base_flange,
        detections=detections,
        K=K,
        corner_sigma_px=1.0,
        robot_noise=RobotPoseNoise(),
    )
    errors = problem.pixel_errors(X, Y, np.zeros((problem.n_views, 6)))
    return per_view_rms(errors, problem.view, problem.n_views)


def outlier_views(fit: Refinement, *, max_view_rms_px: float, factor: float) -> dict[int, str]:
    """Views that disagree with the joint solution, with the reason (keys: positions in the fit).

    A view is out when its residual stays high after refinement, or when the refinement had to move its
    flange pose far beyond the stated robot noise to make it fit (a pose read before the arm settled,
    or paired with the wrong image, is absorbed this way rather than showing up as pixel error).
    """
    rms_limit = max(max_view_rms_px, factor * float(np.median(fit.view_rms_px)))
    sigma_limit = max(6.0, factor * float(np.median(fit.correction_sigmas)))
    found = {}
    for k, (rms, sigmas) in enumerate(zip(fit.view_rms_px, fit.correction_sigmas, strict=True)):
        if rms > rms_limit:
            found[k] = f"inconsistent with the other views: {rms:.2f} px after refinement"
        elif sigmas > sigma_limit:
            mm = float(np.linalg.norm(fit.corrections[k, 3:])) * 1000.0
            deg = float(np.degrees(np.linalg.norm(fit.corrections[k, :3])))
            found[k] = (
                f"inconsistent with the other views: its flange pose needed a {mm:.2f} mm / {deg:.3f} deg "
                f"correction ({sigmas:.0f} sigma of the stated robot pose noise)"
            )
    return found
