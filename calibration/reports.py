"""What a result reports beside the transform: each view's residuals, the rejected samples, every closed
form compared with the final answer, and what the robot motions offered."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calibration.refine import Refinement
from calibration.solvers import ClosedFormEstimate, MotionScreen
from calibration.uncertainty import deviation
from hardware.transforms import Matrix4, matrix_to_pose


@dataclass(frozen=True)
class ViewReport:
    """Residuals of one used view (``index`` counts the input samples)."""

    index: int
    stamp: float
    corners: int
    rms_px: float
    rms_nominal_px: float
    correction_mm: float
    correction_deg: float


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
    median_rms_px: float | None = None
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

    @classmethod
    def from_screen(cls, screen: MotionScreen) -> MotionSummary:
        """The summary of a motion screen."""
        return cls(
            pairs=screen.pairs,
            informative=screen.informative,
            small=screen.small,
            half_turn=screen.half_turn,
            axis_spread_deg=screen.axis_spread_deg,
        )


def view_reports(
    fit: Refinement, *, indices: Sequence[int], stamps: Sequence[float], corners: Sequence[int]
) -> tuple[ViewReport, ...]:
    """Per-view residuals and robot-pose corrections of a refinement (one entry per refined view)."""
    return tuple(
        ViewReport(
            index=index,
            stamp=float(stamps[k]),
            corners=int(corners[k]),
            rms_px=float(fit.view_rms_px[k]),
            rms_nominal_px=float(fit.view_rms_nominal_px[k]),
            correction_mm=float(np.linalg.norm(fit.corrections[k, 3:]) * 1000.0),
            correction_deg=float(np.degrees(np.linalg.norm(fit.corrections[k, :3]))),
        )
        for k, index in enumerate(indices)
    )


def method_reports(
    estimates: Sequence[ClosedFormEstimate], median_rms: dict[str, float], X_final: Matrix4
) -> tuple[MethodReport, ...]:
    """Each closed-form method's answer, its reprojection RMS and its distance from the final mount."""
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
                median_rms_px=median_rms.get(e.method),
                translation_diff_mm=change.translation_mm,
                rotation_diff_deg=change.rotation_deg,
            )
        )
    return tuple(reports)
