"""Actions: what the policy chooses and the robot executes, in pixels and in the base frame."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from adqn.perception.grid import HeightmapSpec
from hardware.transforms import matrix_to_quat, top_down_rotation

NUM_ROTATIONS = 16
ROTATION_STEP = 2.0 * math.pi / NUM_ROTATIONS


class Primitive(str, Enum):
    """The two motion primitives of the paper."""

    SHIFT = "shift"
    GRASP = "grasp"


def trained_primitives(trained_method: str) -> tuple[str, ...]:
    """The primitives a trained method may choose: grasp-only never shifts (its shift head is untrained)."""
    return ("grasp",) if trained_method == "grasp-only" else ("shift", "grasp")


def rotation_yaw(rotation: int, num_rotations: int = NUM_ROTATIONS) -> float:
    """Yaw (rad) of rotation index k: k * 360 / num_rotations degrees."""
    return rotation * 2.0 * math.pi / num_rotations


@dataclass(frozen=True)
class Action:
    """One shift or grasp, located on the heightmap and in the base frame.

    For a grasp, ``position`` is the TCP target (between the fingertips) and ``yaw`` the direction of the
    jaws' closing axis; ``width`` the opening before closing. For a shift, ``position`` is where the closed
    fingers touch down and ``push`` the straight push vector (yaw direction x push length).
    """

    primitive: Primitive
    score: float
    row: int
    col: int
    rotation: int
    yaw: float
    position: NDArray[np.float64]
    quat_xyzw: NDArray[np.float64]
    width: float | None = None
    push: NDArray[np.float64] | None = None

    @property
    def pixel(self) -> tuple[int, int]:
        """(row, col) on the heightmap."""
        return self.row, self.col

    @property
    def end_position(self) -> NDArray[np.float64]:
        """Where a shift ends (the grasp position for a grasp)."""
        return self.position if self.push is None else self.position + self.push

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form (lists, floats, strings) for logs and reports."""
        return {
            "primitive": self.primitive.value,
            "score": float(self.score),
            "pixel": [int(self.row), int(self.col)],
            "rotation": int(self.rotation),
            "yaw": float(self.yaw),
            "position": [float(v) for v in self.position],
            "quat_xyzw": [float(v) for v in self.quat_xyzw],
            "width": None if self.width is None else float(self.width),
            "push": None if self.push is None else [float(v) for v in self.push],
        }


def make_action(
    primitive: Primitive,
    *,
    row: int,
    col: int,
    rotation: int,
    surface_height: float,
    spec: HeightmapSpec,
    score: float = 0.0,
    num_rotations: int = NUM_ROTATIONS,
    grasp_width: float = 0.085,
    grasp_depth: float = 0.02,
    push_length: float = 0.10,
    push_clearance: float = 0.01,
) -> Action:
    """The one mapping from a Q-map cell (primitive, row, col, rotation) to a base-frame action.

    Args:
        primitive: shift or grasp.
        row: heightmap row.
        col: heightmap column.
        rotation: rotation index k (yaw = k * 2 pi / num_rotations).
        surface_height: heightmap value at the pixel (m above the table).
        spec: the heightmap grid.
        score: Q value of the action.
        num_rotations: number of rotations of the network.
        grasp_width: jaw opening before a grasp closes.
        grasp_depth: how far below the surface the fingertips go for a grasp (never below the table).
        push_length: straight push length of a shift.
        push_clearance: fingertip height above the table at the start of a shift.

    Returns:
        The action with its TCP pose.
    """
    yaw = rotation_yaw(rotation, num_rotations)
    point = spec.pixel_to_base(row, col)
    # Grasp yaw and yaw + pi are the same grasp; keep the TCP orientation in (-pi/2, pi/2] so the wrist
    # never turns more than it must.
    tool_yaw = yaw if primitive is Primitive.SHIFT else _fold_half_turn(yaw)
    quat = matrix_to_quat(top_down_rotation(tool_yaw))
    if primitive is Primitive.GRASP:
        z = spec.table_height + max(surface_height - grasp_depth, 0.01)
        position = np.array([point[0], point[1], z])
        return Action(primitive, score, row, col, rotation, yaw, position, quat, width=grasp_width)
    position = np.array([point[0], point[1], spec.table_height + push_clearance])
    direction = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    return Action(primitive, score, row, col, rotation, yaw, position, quat, push=direction * push_length)


def _fold_half_turn(yaw: float) -> float:
    folded = math.remainder(yaw, math.pi)
    return math.pi / 2 if math.isclose(folded, -math.pi / 2) else folded
