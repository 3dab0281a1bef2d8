"""The solve every input shares: screening, closed forms, robust fit, outlier removal, noise, uncertainty.

Steps on a ``JointProblem`` (images or pose pairs alike): screen the robot motions (one-axis or pure
translation sets refused) -> every OpenCV closed form, the one that fits the measured target poses best
kept -> predict the error the motions can reach and refuse a design worse than the limits (with the
rotations to add) -> robust fit at a first, median-based target-pose noise -> views that disagree dropped
once -> fit and target-pose noise alternated until the noise settles -> leave-one-out and bootstrap ->
the result with its quality checks.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TypedDict

import numpy as np

from calibration import DegenerateMotionError
from calibration.board import BoardSpec
from calibration.design import DesignPrediction, predict_design
from calibration.joint import MIN_VIEWS, JointProblem, outlier_views
from calibration.lens import LensDistortion
from calibration.pose_fit import (
    PoseFit,
    estimated_noise_factor,
    fit_poses,
    fit_with_noise,
    information,
    norm_quantile,
    robust_target_noise,
)
from calibration.pose_model import ROT, TRA, PoseViews
from calibration.reports import MotionSummary, RejectedView, method_reports, view_reports
from calibration.result import HandEyeResult, quality_failures
from calibration.settings import SolverSettings
from calibration.solvers import ClosedFormChoice, best_closed_form
from calibration.uncertainty import bootstrap, combine, leave_one_out
from hardware.transforms import invert
from hardware.types import CameraIntrinsics

Progress = Callable[[str], None]
"""Receives one line of progress at a time (e.g. ``print``)."""


@dataclass(frozen=True)
class ViewSource:
    """What a result reports about the views of a problem besides the fit.

    Attributes:
        source: ``images`` or ``pose pairs``.
        indices: input position (sample or pair) of each view of the problem.
        stamps: capture time of each view.
        corners: corners detected in each view (0 for pose pairs).
        rejected: inputs already rejected before the solve (no board, high PnP RMS).
        board: the board (images).
        intrinsics: the camera intrinsics (images).
        corner_sigma_px: corner noise used for the PnP covariances (images).
        distortion: the lens the corners were undistorted with (images; None: pinhole).
    """

    source: str
    indices: list[int]
    stamps: list[float]
    corners: list[int]
    rejected: list[RejectedView]
    board: BoardSpec | None = None
    intrinsics: CameraIntrinsics | None = None
    corner_sigma_px: float | None = None
    distortion: LensDistortion | None = None


@dataclass(frozen=True)
class FileIdentity:
    """What the calibration file records about the devices and frame names besides the transform."""

    camera_serial: str = ""
    robot_serial: str = ""
    camera_frame: str = "camera"


class SolveOptions(TypedDict, total=False):
    """The keyword options every hand-eye entry point takes besides its inputs and mode
    (``calibration.pipeline.calibrate`` and ``solve_hand_eye``, ``calibration.pairs.solve_pose_pairs``).

    Attributes:
        settings: thresholds and options (None: ``SolverSettings()``).
        camera_serial: recorded in the file.
        robot_serial: recorded in the file.
        camera_frame: name of the camera optical frame in the file ("camera" when not given).
        output: calibration file to write (``.yaml`` or ``.json``), only if the result passes its checks.
        progress: receives a line per step (e.g. ``print``).
    """

    settings: SolverSettings | None
    camera_serial: str
    robot_serial: str
    camera_frame: str
    output: str | Path | None
    progress: Progress | None


def solver_settings(options: SolveOptions) -> SolverSettings:
    """The settings the options name, else the defaults."""
    return options.get("settings") or SolverSettings()


def solve_and_save(problem: JointProblem, source: ViewSource, options: SolveOptions) -> HandEyeResult:
    """:func:`solve_problem` with the options' settings, file identity and progress; the result is
    written to the options' ``output`` when one is given.

    Raises:
        DegenerateMotionError, SolverError: see :func:`solve_problem`.
        QualityCheckError: if ``output`` is given and the result fails its checks (nothing is written).
    """
    identity = FileIdentity(
        camera_serial=options.get("camera_serial", ""),
        robot_serial=options.get("robot_serial", ""),
        camera_frame=options.get("camera_frame", "camera"),
    )
    result = solve_problem(
        problem,
        source,
        settings=solver_settings(options),
        identity=identity,
        progress=options.get("progress"),
    )
    output = options.get("output")
    if output is not None:
        result.save(output)
    return result


def _quiet(_: str) -> None:
    return None


def solve_problem(
    problem: JointProblem,
    source: ViewSource,
    *,
    settings: SolverSettings,
    identity: FileIdentity,
    progress: Progress | None = None,
) -> HandEyeResult:
    """Solve ``problem`` and judge the result (see the module docstring for the steps).

    Raises:
        DegenerateMotionError: if the motions cannot determine the mount, or are predicted to miss the
            limits (the message names the rotations to add).
        SolverError: if no closed form is valid or the fit fails.
    """
    cfg, say = settings, progress or _quiet
    everything = list(range(problem.views.n))
    screen = problem.screen(everything)
    prior = cfg.target_noise.sigma()
    initial = best_closed_form(problem.views, screen=screen, tau=prior)
    design = predict_design(problem.views, initial.X, initial.Y, tau=prior, level=cfg.confidence_level)
    say(
        f"{problem.views.n} views screened; best closed form {initial.best}; these motions can reach "
        f"{design.translation_mm:.2f} mm / {design.rotation_deg:.3f} deg ({design.level:.0%}, predicted)"
    )
    limits = cfg.limits
    refusal = design.problem(
        max_translation_mm=limits.max_ci_translation_mm, max_rotation_deg=limits.max_ci_rotation_deg
    )
    if cfg.screen_design and refusal is not None:
        raise DegenerateMotionError(refusal)
    active, rejected, fit = _robust_fit(problem, source, initial, cfg)
    screen = problem.screen(active)
    say(
        f"fitted {len(active)} views ({len(rejected) - len(source.rejected)} dropped as inconsistent); "
        f"target-pose noise {np.degrees(fit.tau[0]):.3f} deg / {fit.tau[1] * 1000:.3f} mm per view"
    )
    result = _result(problem, source, fit, active=active, rejected=rejected, settings=cfg, initial=initial)
    result = replace(
        result,
        motion=MotionSummary.from_screen(screen, design),
        camera_serial=identity.camera_serial,
        robot_serial=identity.robot_serial,
        camera_frame=identity.camera_frame,
    )
    return _with_uncertainty(problem, result, fit, active=active, settings=cfg, say=say)


def _robust_fit(
    problem: JointProblem, source: ViewSource, initial: ClosedFormChoice, cfg: SolverSettings
) -> tuple[list[int], list[RejectedView], PoseFit]:
    """Robust fit, outliers dropped once (if enough views remain), then fit and noise to convergence."""
    everything = list(range(problem.views.n))
    first = problem.fit(everything, initial.X, initial.Y, tau=cfg.target_noise.sigma(), robust=True)
    tau0 = robust_target_noise(problem.views, first.X, first.Y)
    first = fit_poses(problem.views, first.X, first.Y, tau=tau0, robust=True)
    outliers = outlier_views(problem, first, factor=cfg.outlier_factor) if cfg.reject_outliers else {}
    rejected = list(source.rejected)
    active = everything
    if outliers and len(everything) - len(outliers) >= MIN_VIEWS:
        for k, reason in outliers.items():
            rejected.append(RejectedView(index=source.indices[k], stamp=source.stamps[k], reason=reason))
        active = [k for k in everything if k not in outliers]
    views = problem.views.subset(active)
    fit = fit_with_noise(views, first.X, first.Y, tau0=tau0, robust=cfg.loss != "linear")
    return active, sorted(rejected, key=lambda r: r.index), fit


def _result(
    problem: JointProblem,
    source: ViewSource,
    fit: PoseFit,
    *,
    active: Sequence[int],
    rejected: Sequence[RejectedView],
    settings: SolverSettings,
    initial: ClosedFormChoice,
) -> HandEyeResult:
    """The result of the final ``fit`` on the ``active`` views, before its uncertainty."""
    per_view = problem.view_fit(active, fit)
    rms = None
    if per_view.rms_px is not None:
        counts = np.asarray([source.corners[k] for k in active], dtype=np.float64)
        rms = float(np.sqrt(np.sum(counts * per_view.rms_px**2) / counts.sum()))
    rotation, translation = fit.mount_covariance()
    return HandEyeResult(
        mode=problem.mode,
        X=fit.X,
        Y=fit.Y @ invert(problem.target_offset),
        method=f"joint refinement of the target poses with estimated per-view noise, from {initial.best}",
        initial_method=initial.best,
        rms_px=rms,
        sigma_translation_mm=tuple(float(v) for v in np.sqrt(np.diag(translation)) * 1000.0),
        sigma_rotation_deg=tuple(float(v) for v in np.degrees(np.sqrt(np.diag(rotation)))),
        views=view_reports(
            fit,
            per_view,
            indices=[source.indices[k] for k in active],
            stamps=[source.stamps[k] for k in active],
            corners=[source.corners[k] for k in active],
        ),
        rejected=tuple(rejected),
        closed_form=method_reports(initial.estimates, initial.median_distance, fit.X),
        motion=MotionSummary(pairs=0, informative=0, small=0, half_turn=0, axis_spread_deg=0.0),
        intrinsics=source.intrinsics,
        distortion=source.distortion,
        board=source.board,
        robot_noise=settings.robot_noise,
        corner_sigma_px=source.corner_sigma_px,
        target_noise_deg=float(np.degrees(fit.tau[0])),
        target_noise_mm=float(fit.tau[1] * 1000.0),
        source=source.source,
        limits=settings.limits,
    )


def _with_uncertainty(
    problem: JointProblem,
    result: HandEyeResult,
    fit: PoseFit,
    *,
    active: Sequence[int],
    settings: SolverSettings,
    say: Progress,
) -> HandEyeResult:
    """Leave-one-out, bootstrap and the headline interval; then the quality checks."""
    cfg = settings
    refit = problem.refit(active, fit, robust=cfg.loss != "linear")
    loo = leave_one_out(refit, len(active), fit.X) if cfg.leave_one_out else None

    def report(done: int, total: int) -> None:
        if done % 25 == 0 or done == total:
            say(f"bootstrap {done}/{total}")

    boot = bootstrap(
        refit,
        len(active),
        fit.X,
        resamples=cfg.bootstrap_resamples,
        level=cfg.confidence_level,
        seed=cfg.seed,
        progress=report,
    )
    confidence = None
    if boot is not None:
        t_mm, r_deg, share = _model_radius(problem.views.subset(active), fit, cfg.confidence_level)
        confidence = combine(
            boot,
            gauss_newton_translation_mm=t_mm,
            gauss_newton_rotation_deg=r_deg,
            target_noise_share=share,
            target_noise_deg=result.target_noise_deg,
            target_noise_mm=result.target_noise_mm,
        )
    result = replace(result, leave_one_out=loo, confidence=confidence)
    return replace(result, failures=quality_failures(result, cfg.limits))


def _model_radius(views: PoseViews, fit: PoseFit, level: float) -> tuple[float, float, tuple[float, float]]:
    """The error model's ``level`` radius (mm, deg), widened for the part of the variance that comes
    from the estimated target-pose noise (see ``estimated_noise_factor``), and that part's share of the
    translation and rotation variance."""
    rotation, translation = fit.mount_covariance()
    known = np.linalg.pinv(information(views, fit.X, fit.Y, tau=np.zeros(2)))
    R = fit.X[:3, :3]
    known_t, known_r = R @ known[TRA, TRA] @ R.T, known[ROT, ROT]
    radii, shares = [], []
    for cov, part in ((translation, known_t), (rotation, known_r)):
        share = float(np.clip(1.0 - float(np.trace(part)) / max(float(np.trace(cov)), 1e-30), 0.0, 1.0))
        radii.append(norm_quantile(cov, level) * estimated_noise_factor(views.n, share, level))
        shares.append(share)
    return radii[0] * 1000.0, float(np.degrees(radii[1])), (shares[0], shares[1])


__all__ = ["DesignPrediction", "FileIdentity", "Progress", "ViewSource", "solve_problem"]
