"""The workspace a server serves over: the cell's own (``adqn serve --cell``), or the model card's grid.

The network sees heights above the table on a grid of cells, so a model serves any cell whose workspace
has its trained grid's size and resolution: the bounds and the table height come from the cell config,
and the workspace's yaw turns the grid over a bin that is not aligned with the base axes. The server
then works in the grid's frame (the base frame turned by the yaw about the workspace centre, so heights
and the table keep their base-frame values): camera poses go into it and actions come back out of it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adqn.actions import Action
from adqn.perception.grid import HeightmapSpec
from hardware.config import CellConfig
from hardware.transforms import Matrix4, invert, make_transform, matrix_to_quat, quat_to_matrix


class WorkspaceMismatchError(ValueError):
    """A cell's workspace does not fit the served model's trained heightmap grid."""


@dataclass(frozen=True)
class ServedWorkspace:
    """The heightmap grid served over and where it lies.

    Attributes:
        spec: the grid (the cell's bounds and table height at the model's resolution), in the grid frame.
        yaw: the grid's turn about its centre in the base frame (rad).
        cell: the cell config file it came from; None when it is the model card's own grid.
    """

    spec: HeightmapSpec
    yaw: float = 0.0
    cell: Path | None = None

    @property
    def T_base_grid(self) -> Matrix4:
        """Pose of the grid frame in the base frame: the turn by ``yaw`` about the workspace centre."""
        centre = np.array(
            [(self.spec.x_min + self.spec.x_max) / 2, (self.spec.y_min + self.spec.y_max) / 2, 0]
        )
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return make_transform(R, centre - R @ centre)

    def to_grid(self, T_base_cam: Matrix4) -> Matrix4:
        """A camera pose in the grid frame (T_grid_cam), which the heightmap is built in."""
        if not self.yaw:
            return T_base_cam
        return invert(self.T_base_grid) @ T_base_cam

    def to_base(self, action: Action) -> Action:
        """An action found on the grid, in the base frame (position, orientation, yaw, push)."""
        if not self.yaw:
            return action
        T = self.T_base_grid
        R = T[:3, :3]
        return dataclasses.replace(
            action,
            yaw=(action.yaw + self.yaw) % (2.0 * math.pi),
            position=R @ action.position + T[:3, 3],
            quat_xyzw=matrix_to_quat(R @ quat_to_matrix(action.quat_xyzw)),
            push=None if action.push is None else R @ action.push,
        )


def served_workspace(cell: CellConfig, trained: HeightmapSpec, *, cell_file: Path) -> ServedWorkspace:
    """The cell's workspace on the model's grid, checked to have the trained size.

    Args:
        cell: the cell config (its ``workspace`` and ``table_height``).
        trained: the model card's heightmap grid.
        cell_file: where the config came from, for messages and ``/v1/model``.

    Raises:
        WorkspaceMismatchError: naming both sizes and what to change, if the workspace is not the trained
            grid's size, or its floor is not the table.
    """
    ws = cell.workspace
    if not math.isclose(ws.z_min, cell.table_height, abs_tol=1e-9):
        raise WorkspaceMismatchError(
            f"{cell_file}: workspace.z_min ({ws.z_min:g} m) is not table_height ({cell.table_height:g} m): "
            "the heightmap measures heights above the table top; set both to the table's z in the base frame"
        )
    res = trained.resolution
    need_x, need_y = trained.width * res, trained.height * res
    have = f"x {ws.x_max - ws.x_min:.4g} m by y {ws.y_max - ws.y_min:.4g} m"
    fix = (
        f"make the cell's workspace {need_x:.4g} m along x by {need_y:.4g} m along y (e.g. x_max = x_min + "
        f"{need_x:.4g}, y_max = y_min + {need_y:.4g}), or serve a model trained on this workspace's size"
    )
    trained_size = (
        f"{trained.height} x {trained.width} cells of {res * 1000:g} mm ({need_x:.4g} x {need_y:.4g} m)"
    )
    try:
        spec = HeightmapSpec.from_workspace(ws, resolution=res)  # its floor is the table, checked above
    except ValueError as err:
        raise WorkspaceMismatchError(
            f"{cell_file}: the cell's workspace ({have}) is not a whole number of the model's "
            f"{res * 1000:g} mm cells, but the model was trained on {trained_size}: {fix}"
        ) from err
    if spec.shape != trained.shape:
        raise WorkspaceMismatchError(
            f"{cell_file}: the cell's workspace ({have}) is {spec.height} x {spec.width} cells of "
            f"{res * 1000:g} mm, but the model was trained on {trained_size}: {fix}"
        )
    return ServedWorkspace(spec=spec, yaw=ws.yaw, cell=cell_file)


def workspace_of(cell_file: Path | None, trained: HeightmapSpec) -> ServedWorkspace:
    """The workspace a server with ``cell_file`` (None: none) serves a model trained on ``trained`` over.

    Raises:
        WorkspaceMismatchError: if the cell's workspace does not fit the trained grid.
        ValueError: if the cell file is not a valid cell config.
    """
    if cell_file is None:
        return ServedWorkspace(spec=trained)
    from hardware.real_config import load_cell_config

    return served_workspace(load_cell_config(cell_file), trained, cell_file=cell_file)
