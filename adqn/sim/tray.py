"""A walled picking tray over the workspace: a real cell's tote, as a static body on the table.

The tray is four walls standing on the table around the workspace, ``clearance`` inside its edges, so
the fixed cameras see the walls and they appear in the depth heightmap like any other surface. Its
floor is the table itself: scene heights, the heightmap's zero and the grasp depth keep their meaning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from hardware.config import Workspace
from hardware.pybullet.boxes import box_compound_shapes

TRAY_RGBA = (0.30, 0.32, 0.36, 1.0)
TRAY_FRICTION = 0.5  # moulded plastic: objects slide along the walls when pushed


class Tray(BaseModel):
    """A tray's walls.

    Attributes:
        wall_height: wall height above the table (m). Fingertips go 20 mm below an object's top, so an
            object against a wall can be grasped across it only when its top is that much above the wall.
        wall_thickness: wall thickness (m).
        clearance: gap between the workspace's edge and the walls' outer faces (m), so the gripper's body
            (130 mm across its jaws) can reach the tray's inside without leaving the workspace.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    wall_height: float = Field(default=0.04, gt=0.0, le=0.15, allow_inf_nan=False)
    wall_thickness: float = Field(default=0.01, gt=0.0, le=0.05, allow_inf_nan=False)
    clearance: float = Field(default=0.06, ge=0.0, le=0.15, allow_inf_nan=False)


@dataclass(frozen=True)
class TrayInside:
    """The rectangle inside a tray's walls (m, base frame)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    @property
    def low(self) -> NDArray[np.float64]:
        """(x_min, y_min)."""
        return np.array([self.x_min, self.y_min])

    @property
    def high(self) -> NDArray[np.float64]:
        """(x_max, y_max)."""
        return np.array([self.x_max, self.y_max])


def tray_inside(tray: Tray, workspace: Workspace) -> TrayInside:
    """The rectangle inside the tray's walls.

    Raises:
        ValueError: if clearance and walls leave less than 0.15 m inside (no room for a grasp).
    """
    inset = tray.clearance + tray.wall_thickness
    inside = TrayInside(
        workspace.x_min + inset, workspace.x_max - inset, workspace.y_min + inset, workspace.y_max - inset
    )
    if min(inside.x_max - inside.x_min, inside.y_max - inside.y_min) < 0.15:
        raise ValueError(
            f"a tray with clearance {tray.clearance} m and walls of {tray.wall_thickness} m leaves less than "
            "0.15 m inside the workspace: lower the clearance"
        )
    return inside


def wall_boxes(
    tray: Tray, workspace: Workspace, table_height: float
) -> list[tuple[list[float], list[float]]]:
    """Half extents and centres of the four walls (x_min, x_max, y_min, y_max sides), base frame."""
    inside = tray_inside(tray, workspace)
    t, h = tray.wall_thickness, tray.wall_height
    z = table_height + h / 2
    cx, cy = (inside.x_min + inside.x_max) / 2, (inside.y_min + inside.y_max) / 2
    half_x = (inside.x_max - inside.x_min) / 2 + t  # the x walls' length covers the corners
    half_y = (inside.y_max - inside.y_min) / 2
    return [
        ([t / 2, half_y, h / 2], [inside.x_min - t / 2, cy, z]),
        ([t / 2, half_y, h / 2], [inside.x_max + t / 2, cy, z]),
        ([half_x, t / 2, h / 2], [cx, inside.y_min - t / 2, z]),
        ([half_x, t / 2, h / 2], [cx, inside.y_max + t / 2, z]),
    ]


def spawn_tray(client_id: int, tray: Tray, workspace: Workspace, *, table_height: float = 0.0) -> int:
    """Add the tray to a client as one static body of four wall boxes; returns its body id."""
    boxes = wall_boxes(tray, workspace, table_height)
    halves = [half for half, _ in boxes]
    centres = [centre for _, centre in boxes]
    collision, visual = box_compound_shapes(client_id, halves, centres, TRAY_RGBA)
    body = p.createMultiBody(0.0, collision, visual, [0.0, 0.0, 0.0], physicsClientId=client_id)
    p.changeDynamics(body, -1, lateralFriction=TRAY_FRICTION, physicsClientId=client_id)
    return int(body)
