"""The heightmap grid: the one pixel <-> base-frame mapping used everywhere.

Pixel (row, col) has its centre at x = x_min + (col + 0.5) * res, y = y_min + (row + 0.5) * res.
Columns run along base +x, rows along base +y.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from hardware.config import Workspace


class HeightmapSpec(BaseModel):
    """Workspace footprint and resolution of a heightmap."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    x_min: float = 0.36
    x_max: float = 0.808
    y_min: float = -0.224
    y_max: float = 0.224
    resolution: float = Field(0.002, gt=0.0, description="metres per pixel")
    table_height: float = 0.0
    max_height: float = Field(0.30, gt=0.0, description="points higher than this above the table are dropped")

    @model_validator(mode="after")
    def _whole_pixels(self) -> HeightmapSpec:
        for lo, hi, axis in ((self.x_min, self.x_max, "x"), (self.y_min, self.y_max, "y")):
            if not lo < hi:
                raise ValueError(f"{axis}_min ({lo}) must be below {axis}_max ({hi})")
            cells = (hi - lo) / self.resolution
            if abs(cells - round(cells)) > 1e-6:
                raise ValueError(
                    f"the {axis} extent {hi - lo:.4f} m is not a whole number of {self.resolution} m pixels"
                )
        return self

    @classmethod
    def from_workspace(cls, workspace: Workspace, resolution: float = 0.002) -> HeightmapSpec:
        """The grid covering a cell's workspace footprint."""
        return cls(
            x_min=workspace.x_min,
            x_max=workspace.x_max,
            y_min=workspace.y_min,
            y_max=workspace.y_max,
            resolution=resolution,
            table_height=workspace.z_min,
            max_height=workspace.z_max - workspace.z_min,
        )

    @property
    def width(self) -> int:
        """Number of columns (along x)."""
        return round((self.x_max - self.x_min) / self.resolution)

    @property
    def height(self) -> int:
        """Number of rows (along y)."""
        return round((self.y_max - self.y_min) / self.resolution)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return self.height, self.width

    @property
    def padded_size(self) -> int:
        """Side of the square that holds the heightmap at any rotation (the diagonal, rounded up to 32)."""
        diag = math.hypot(self.height, self.width)
        return int(math.ceil(diag / 32.0) * 32)

    def pixel_to_base(self, row: float, col: float, height: float = 0.0) -> NDArray[np.float64]:
        """Base-frame point at the centre of pixel (row, col), ``height`` above the table."""
        return np.array(
            [
                self.x_min + (col + 0.5) * self.resolution,
                self.y_min + (row + 0.5) * self.resolution,
                self.table_height + height,
            ]
        )

    def base_to_pixel(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the pixel containing base-frame point (x, y); may lie outside the grid."""
        rows, cols = self.base_to_pixels(np.array([x, y]))
        return int(rows), int(cols)

    def base_to_pixels(self, points: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Rows and columns of the pixels containing base-frame points (x, y on the last axis); may lie
        outside the grid."""
        cols = np.floor((points[..., 0] - self.x_min) / self.resolution).astype(np.intp)
        rows = np.floor((points[..., 1] - self.y_min) / self.resolution).astype(np.intp)
        return rows, cols

    def contains_pixel(self, row: int, col: int) -> bool:
        """Whether (row, col) is on the grid."""
        return 0 <= row < self.height and 0 <= col < self.width
