"""Options of a solve: noise statements, outlier handling, uncertainty and the limits a result must meet."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from calibration.noise import RobotPoseNoise, TargetPoseNoise
from calibration.result import QualityLimits
from hardware.config import StrictModel


class SolverSettings(StrictModel):
    """Thresholds and options of the solve.

    ``loss`` other than ``linear`` makes the final fit robust (Huber on each view's Mahalanobis distance);
    ``screen_design`` False lets a design predicted worse than the limits be solved anyway (benchmarks).
    """

    min_corners: int = Field(default=8, ge=4)
    max_view_rms_px: float = Field(default=1.0, gt=0.0)
    corner_noise_px: float | None = Field(
        default=None, gt=0.0, description="None: estimate from the PnP residuals"
    )
    robot_noise: RobotPoseNoise = RobotPoseNoise()
    target_noise: TargetPoseNoise = TargetPoseNoise()
    loss: Literal["linear", "soft_l1", "huber"] = "linear"
    reject_outliers: bool = True
    outlier_factor: float = Field(default=3.0, gt=1.0)
    bootstrap_resamples: int = Field(default=100, ge=0)
    confidence_level: float = Field(default=0.95, gt=0.5, lt=1.0)
    leave_one_out: bool = True
    screen_design: bool = True
    seed: int = 0
    limits: QualityLimits = QualityLimits()
