"""What a result reports beside the transform: each view's residuals, the rejected samples, every closed
form compared with the final answer, and what the robot motions offered."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calibration.design import DesignPrediction
from calibration.pose_fit import PoseFit
from calibration.solvers import ClosedFormEstimate, MotionScreen
from calibration.uncertainty import deviation
from hardware.transforms import Matrix4, matrix_to_pose


@dataclass(frozen=True)
class ViewReport:
    """Residuals of one used view (``index`` counts the input samples).

    Attributes:
        index: position among the input samples or pose pairs.
        stamp: capture time.
        corners: corners detected (0 for a pose pair).
        rms_px: reprojection RMS with the flange pose corrected within its noise (None for a pose pair).
        rms_nominal_px: likewise with the flange pose as recorded.
        correction_mm: most likely flange-pose correction, translation.
        correction_deg: likewise, rotation.
        residual_mm: distance of the measured target pose from the joint solution's prediction.
        residual_deg: likewise, rotation.
        sigma: that difference under the view's covariance (Mahalanobis distance, 6 dof; about 2-3).
    """

    index: int
    stamp: float
    corners: int
    rms_px: float | None
    rms_nominal_px: float | None
    correction_mm: float
    correction_deg: float
    residual_mm: float = 0.0
    residual_deg: float = 0.0
    sigma: float = 0.0


@dataclass(frozen=True)
class RejectedView:
    """A sample that was not used, and why."""

    index: int
    stamp: float
    reason: str


@dataclass(frozen=True)
class MethodReport:
    """One closed-form method on the same views, compared with the final answer."""

    method: str
    valid: bool
    problem: str | None = None
    position: tuple[float, ...] | None = None
    quat_xyzw: tuple[float, ...] | None = None
    median_sigma: float | None = None
    translation_diff_mm: float | None = None
    rotation_diff_deg: float | None = None


@dataclass(frozen=True)
class MotionSummary:
    """What the robot motions offered (see ``solvers.MotionScreen``)."""

    pairs: int
    informative: int
    small: int
    half_turn: int
    axis_spread_deg: float
    largest_rotation_deg: float = float("nan")
    predicted_translation_mm: float = float("nan")
    predicted_rotation_deg: float = float("nan")

    @classmethod
    def from_screen(cls, screen: MotionScreen, design: DesignPrediction | None = None) -> MotionSummary:
        """The summary of a motion screen and the error its design was predicted to reach."""
        return cls(
            pairs=screen.pairs,
            informative=screen.informative,
            small=screen.small,
            half_turn=screen.half_turn,
            axis_spread_deg=screen.axis_spread_deg,
            largest_rotation_deg=design.largest_rotation_deg if design else float("nan"),
            predicted_translation_mm=design.translation_mm if design else float("nan"),
            predicted_rotation_deg=design.rotation_deg if design else float("nan"),
        )


@dataclass(frozen=True)
class ViewFit:
    """Per-view figures of a fit (one entry per fitted view)."""

    rms_px: NDArray[np.float64] | None
    rms_nominal_px: NDArray[np.float64] | None
    residual_mm: NDArray[np.float64]
    residual_deg: NDArray[np.float64]
    needed_correction_sigmas: NDArray[np.float64]
    needed_correction: NDArray[np.float64]


def view_reports(
    fit: PoseFit,
    per_view: ViewFit,
    *,
    indices: Sequence[int],
    stamps: Sequence[float],
    corners: Sequence[int],
) -> tuple[ViewReport, ...]:
    """Per-view residuals and robot-pose corrections of a fit (one entry per fitted view)."""

    def px(values: NDArray[np.float64] | None, k: int) -> float | None:
        return None if values is None else float(values[k])

    return tuple(
        ViewReport(
            index=index,
            stamp=float(stamps[k]),
            corners=int(corners[k]),
            rms_px=px(per_view.rms_px, k),
            rms_nominal_px=px(per_view.rms_nominal_px, k),
            correction_mm=float(np.linalg.norm(fit.corrections[k, 3:]) * 1000.0),
            correction_deg=float(np.degrees(np.linalg.norm(fit.corrections[k, :3]))),
            residual_mm=float(per_view.residual_mm[k]),
            residual_deg=float(per_view.residual_deg[k]),
            sigma=float(fit.distances[k]),
        )
        for k, index in enumerate(indices)
    )


def method_reports(
    estimates: Sequence[ClosedFormEstimate], median_sigma: dict[str, float], X_final: Matrix4
) -> tuple[MethodReport, ...]:
    """Each closed-form method's answer, its median view distance (sigma) and its distance from the final
    mount."""
    reports = []
    for e in estimates:
        if e.X is None:
            reports.append(MethodReport(method=e.method, valid=False, problem=e.problem))
            continue
        position, quat = matrix_to_pose(e.X)
        change = deviation(e.X, X_final)
        reports.append(
            MethodReport(
                method=e.method,
                valid=e.valid,
                problem=e.problem,
                position=tuple(float(v) for v in position),
                quat_xyzw=tuple(float(v) for v in quat),
                median_sigma=median_sigma.get(e.method),
                translation_diff_mm=change.translation_mm,
                rotation_diff_deg=change.rotation_deg,
            )
        )
    return tuple(reports)
