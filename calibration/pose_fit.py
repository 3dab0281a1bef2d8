"""Fitting the pose error model (``pose_model``): Gauss-Newton on X and Y, the per-view target-pose noise
estimated from the views' agreement, the covariance of the answer and the views that disagree with it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from calibration import SolverError
from calibration.lie import exp_twist
from calibration.pose_model import ROT, TRA, PoseViews
from hardware.transforms import Matrix4

_HUBER = 3.0  # Mahalanobis distance (6 dof) beyond which a view's weight falls off in the robust fit
_CHI2_6_999 = 22.458  # 99.9 % quantile of chi-square with 6 degrees of freedom
_CHI2_3_MEDIAN = 2.366  # median of chi-square with 3 degrees of freedom


@dataclass(frozen=True)
class PoseFit:
    """X and Y fitted to a set of views.

    Attributes:
        X: mount (T_flange_cam or T_base_cam).
        Y: target pose (T_base_target or T_flange_target).
        tau: per-view target-pose noise the fit assumed (rad, m).
        residuals: ``log(B_meas^-1 B_pred)`` per view, N x 6.
        distances: each view's Mahalanobis distance under its covariance ``C_i`` (6 dof).
        corrections: each view's most likely flange-pose correction, N x 6 (rad, m; flange frame).
        covariance: 12 x 12 covariance of the twists ``X exp(a)``, ``Y exp(b)``, or None.
        iterations: Gauss-Newton iterations used.
    """

    X: Matrix4
    Y: Matrix4
    tau: NDArray[np.float64]
    residuals: NDArray[np.float64]
    distances: NDArray[np.float64]
    corrections: NDArray[np.float64]
    covariance: NDArray[np.float64] | None
    iterations: int

    def mount_covariance(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Covariance of the mount's rotation (rad^2, its own frame) and translation (m^2, parent frame)."""
        if self.covariance is None:
            nan = np.full((3, 3), np.nan)
            return nan, nan
        R = self.X[:3, :3]
        return self.covariance[ROT, ROT], R @ self.covariance[TRA, TRA] @ R.T


def _whitener(views: PoseViews, Y: Matrix4, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """``L_i^-1`` with ``L_i L_i^T = C_i``: whitened residuals are ``L_i^-1 r_i``."""
    try:
        return np.asarray(np.linalg.inv(np.linalg.cholesky(views.total_covariance(Y, tau))))
    except np.linalg.LinAlgError as err:
        raise SolverError(
            "a view's pose covariance is not positive definite: give every covariance in a pose-pair file "
            "as a symmetric positive-definite 6 x 6 matrix (rotation rad^2 first, then translation m^2)"
        ) from err


def _white(views: PoseViews, X: Matrix4, Y: Matrix4, W: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.einsum("nij,nj->ni", W, views.residuals(X, Y))


def _jacobian(views: PoseViews, X: Matrix4, Y: Matrix4, W: NDArray[np.float64] | None) -> NDArray[np.float64]:
    """d(residuals)/d(a, b), 6N x 12; whitened by ``W`` unless it is None."""
    J = views.jacobian(X, Y)
    return (J if W is None else W @ J).reshape(views.n * 6, 12)


def _cost(z: NDArray[np.float64], robust: bool) -> float:
    d2 = np.sum(z**2, axis=1)
    if not robust:
        return float(d2.sum())
    d = np.sqrt(d2)
    return float(np.where(d <= _HUBER, d2, 2 * _HUBER * d - _HUBER**2).sum())


def fit_poses(
    views: PoseViews,
    X0: Matrix4,
    Y0: Matrix4,
    *,
    tau: NDArray[np.float64],
    robust: bool = False,
    covariance: bool = True,
    max_iterations: int = 50,
) -> PoseFit:
    """Gauss-Newton (robust: iteratively reweighted, Huber on each view's Mahalanobis distance).

    Raises:
        SolverError: if the normal equations are singular or the fit diverges.
    """
    X, Y = np.array(X0, dtype=np.float64), np.array(Y0, dtype=np.float64)
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        W = _whitener(views, Y, tau)
        z = _white(views, X, Y, W)
        J = _jacobian(views, X, Y, W)
        d = np.linalg.norm(z, axis=1)
        weight = np.repeat(np.minimum(1.0, _HUBER / np.maximum(d, 1e-12)) if robust else np.ones(views.n), 6)
        A, g = J.T @ (weight[:, None] * J), J.T @ (weight * z.ravel())
        try:
            delta = -np.linalg.solve(A + 1e-12 * np.trace(A) * np.eye(12), g)
        except np.linalg.LinAlgError as err:
            raise SolverError("the views do not determine the mount (singular normal equations)") from err
        if not np.isfinite(delta).all():
            raise SolverError("the refinement diverged (non-finite step)")
        before = _cost(z, robust)
        for _ in range(10):  # step halving keeps every step downhill
            Xn, Yn = X @ exp_twist(delta[:6]), Y @ exp_twist(delta[6:])
            after = _cost(_white(views, Xn, Yn, W), robust)
            if after <= before * (1 + 1e-12):
                break
            delta = delta / 2
        X, Y = Xn, Yn
        # Converged when the step is far below any noise (1e-9 rad or m) or the cost no longer falls.
        if np.abs(delta).max() < 1e-9 or before - after <= 1e-10 * before:
            break
    return _finish(views, X, Y, tau=tau, robust=robust, covariance=covariance, iterations=iterations)


def _finish(
    views: PoseViews,
    X: Matrix4,
    Y: Matrix4,
    *,
    tau: NDArray[np.float64],
    robust: bool,
    covariance: bool,
    iterations: int,
) -> PoseFit:
    W = _whitener(views, Y, tau)
    r = views.residuals(X, Y)
    z = np.einsum("nij,nj->ni", W, r)
    C_inv = W.transpose(0, 2, 1) @ W
    G = views.robot_jacobian(Y)
    # Most likely flange correction given the residual: d = -S G^T C^-1 r (S: stated robot covariance).
    corrections = -np.einsum("j,nkj,nkl,nl->nj", views.robot_sigma**2, G, C_inv, r)
    cov = None
    if covariance:
        J = _jacobian(views, X, Y, W)
        cov = np.asarray(np.linalg.pinv(J.T @ J), dtype=np.float64)
    return PoseFit(
        X=X,
        Y=Y,
        tau=np.asarray(tau, dtype=np.float64),
        residuals=r,
        distances=np.linalg.norm(z, axis=1),
        corrections=corrections,
        covariance=cov,
        iterations=iterations,
    )


def distances(views: PoseViews, X: Matrix4, Y: Matrix4, *, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each view's Mahalanobis distance from a candidate (X, Y) at target-pose noise ``tau``."""
    return np.asarray(np.linalg.norm(_white(views, X, Y, _whitener(views, Y, tau)), axis=1))


def information(views: PoseViews, X: Matrix4, Y: Matrix4, *, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 12 x 12 information matrix (J^T C^-1 J) the views carry about (X, Y), without solving."""
    W = _whitener(views, Y, tau)
    J = _jacobian(views, X, Y, W)
    return J.T @ J


def robust_target_noise(views: PoseViews, X: Matrix4, Y: Matrix4) -> NDArray[np.float64]:
    """A first target-pose noise (rad, m) from the median view, so a few outliers do not inflate it."""
    r = views.residuals(X, Y)
    C0 = np.einsum("nii->ni", views.total_covariance(Y, np.zeros(2)))
    tau2 = []
    for block in (ROT, TRA):
        excess = np.sum(r[:, block] ** 2, axis=1) - C0[:, block].sum(axis=1)
        tau2.append(max(float(np.median(excess)) / _CHI2_3_MEDIAN, 0.0))
    return np.sqrt(tau2)


def estimate_target_noise(views: PoseViews, fit: PoseFit) -> NDArray[np.float64]:
    """The target-pose noise (rad, m) that makes the residuals as large as the model expects.

    For a least-squares fit ``E[r r^T] = C - J Cov J^T``: the fitted parameters absorb part of the noise.
    Per block (rotation, translation) the sum of squared residuals is matched to that expectation, and
    solved for ``tau^2`` (never below zero: then the measurement covariances explain the scatter).
    """
    if fit.covariance is None:
        raise ValueError("estimating the target-pose noise needs a fit with its covariance")
    r = fit.residuals
    C0 = np.einsum("nii->ni", views.total_covariance(fit.Y, np.zeros(2)))
    J = _jacobian(views, fit.X, fit.Y, None)
    leverage = np.einsum("ij,jk,ik->i", J, fit.covariance, J).reshape(views.n, 6)
    tau2 = []
    for block in (ROT, TRA):
        excess = np.sum(r[:, block] ** 2) - C0[:, block].sum() + leverage[:, block].sum()
        tau2.append(max(float(excess) / (3 * views.n), 0.0))
    return np.sqrt(tau2)


def fit_with_noise(
    views: PoseViews, X0: Matrix4, Y0: Matrix4, *, tau0: NDArray[np.float64], robust: bool = False
) -> PoseFit:
    """Alternate the fit and the target-pose noise estimate until the noise settles (at most 8 rounds)."""
    tau = np.asarray(tau0, dtype=np.float64)
    fit = fit_poses(views, X0, Y0, tau=tau, robust=robust)
    for _ in range(8):
        new = estimate_target_noise(views, fit)
        settled = np.all(np.abs(new - tau) <= 0.02 * np.maximum(tau, 1e-9) + 1e-9)
        fit = fit_poses(views, fit.X, fit.Y, tau=new, robust=robust)
        tau = new
        if settled:
            break
    return fit


def outlier_distance(fit: PoseFit, factor: float) -> float:
    """A view further than this (Mahalanobis, 6 dof) from the joint solution disagrees with it."""
    return max(float(np.sqrt(_CHI2_6_999)), factor * float(np.median(fit.distances)))


def norm_quantile(cov: NDArray[np.float64], level: float) -> float:
    """The ``level`` quantile of ``|e|`` for ``e ~ N(0, cov)`` (3 x 3), by a fixed Monte Carlo draw."""
    if not np.isfinite(cov).all():
        return float("inf")
    eigen = np.clip(np.linalg.eigvalsh(cov), 0.0, None)
    z = np.random.default_rng(0).standard_normal((20000, 3))
    return float(np.quantile(np.sqrt(z**2 @ eigen), level))


def estimated_noise_factor(n_views: int, fraction: float, level: float) -> float:
    """How much wider a radius must be when ``fraction`` of its variance comes from a noise estimated
    on ``n_views`` views (3 n - 6 degrees of freedom per block).

    With the scale known, ``|e|^2 / sigma^2`` is chi-square with 3 degrees of freedom; with it estimated,
    ``|e|^2 / (3 sigma_hat^2)`` is F(3, nu): the radius grows by ``sqrt(3 F(level) / chi2(level))``.
    """
    nu = max(3 * n_views - 6, 1)
    full = float(np.sqrt(3.0 * stats.f.ppf(level, 3, nu) / stats.chi2.ppf(level, 3)))
    return 1.0 + float(np.clip(fraction, 0.0, 1.0)) * (full - 1.0)
