"""What the solve is told about the noise before the views show theirs."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from hardware.config import StrictModel


class RobotPoseNoise(StrictModel):
    """Stated standard deviation of the robot's reported flange pose, per axis."""

    translation_m: float = Field(default=1e-4, gt=0.0)
    rotation_deg: float = Field(default=0.01, gt=0.0)

    def sigma(self) -> NDArray[np.float64]:
        """As a twist sigma: 3 x rad, 3 x m."""
        return np.array([np.radians(self.rotation_deg)] * 3 + [self.translation_m] * 3)


class TargetPoseNoise(StrictModel):
    """Per-view target-pose noise assumed before the views have shown theirs, per axis.

    Used to predict what a design can reach before solving and to weight the first robust fit; the
    solve then estimates the real value from the views' agreement. The default is what a sharp ChArUco
    detection at 0.3-0.5 m shows beyond its corner noise.
    """

    rotation_deg: float = Field(default=0.05, ge=0.0)
    translation_mm: float = Field(default=0.25, ge=0.0)

    def sigma(self) -> NDArray[np.float64]:
        """(rad, m)."""
        return np.array([np.radians(self.rotation_deg), self.translation_mm / 1000.0])
