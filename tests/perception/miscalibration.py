"""A believed camera pose off by the errors a calibration leaves, for the leveling tests."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hardware.types import RGBDFrame


def miscalibrated(frame: RGBDFrame, *, tilt_deg: float, height_mm: float) -> RGBDFrame:
    """``frame`` with its believed pose turned ``tilt_deg`` about base x through the camera centre and
    raised ``height_mm``, as a calibration error would leave it."""
    a = math.radians(tilt_deg)
    turn = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]])
    pose = frame.T_base_cam.copy()
    pose[:3, :3] = turn @ pose[:3, :3]
    pose[2, 3] += height_mm / 1000.0
    return dataclasses.replace(frame, T_base_cam=pose)
