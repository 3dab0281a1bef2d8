"""Packed scenes in a walled tray, where grasping alone cannot clear the tray and shifting must help.

A packed scene holds two rows of "wide" boxes, each box longer than the jaws open (105-115 mm) across the
row and flush against its neighbours along it, so no yaw fits the open gripper: across, the box is too
long; along, a finger would land in the neighbour. Rows of two are adhesive pairs; some rows are flat
slabs lying face to face. A row stands a pusher's width (35 mm) off one tray wall with free room on its
other side, so a shift from the wall side pushes one box out of the row, after which it can be grasped.
Its ends stay 38-45 mm off the side walls so that a box pushed out of a row's end fits the jaws.
Tall objects (cylinders and boxes whose tops are 25 mm above the walls, so the fingers pass over them)
stand flush in two opposite corners and against the walls: they are the scene's graspable objects at
the start, at most a third of them.

Layout (u along x, v along y, from the tray's inside corner; mirrored in x by the seed)::

    v ^  [tall] [tall]                 pusher gap
      |  free room for row 1 ->   <- [row 2 of wide boxes]
      |  [row 1 of wide boxes]        free room for row 2
      |  pusher gap                       [tall] [tall]
      +-------------------------------------------------> u
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from adqn.sim.objects import ObjectSpec, Split, bottom_offset, mass_for_size, spawn, spec_extents
from adqn.sim.scene import Scene, object_at, settle, validated
from adqn.sim.tray import Tray, TrayInside, spawn_tray, tray_inside
from hardware.config import Workspace
from hardware.pybullet.furniture import add_table, connect_direct

PACKED_TRAY = Tray(wall_height=0.04, wall_thickness=0.01, clearance=0.06)
WIDE_LENGTH = (0.105, 0.115)  # m across the row: a pad width beyond the 85 mm opening
WIDE_WIDTH = (0.03, 0.05)  # m along the row
WIDE_HEIGHT = (0.03, 0.045)
FLAT_HEIGHT = (0.018, 0.026)
PUSHER_GAP = 0.035  # m between a row and its wall: room for the closed fingers (20 mm) to touch down
END_GAP = (
    0.038,
    0.045,
)  # m between a row's end and the side wall: a box pushed out there still fits the jaws
TALL_ABOVE_WALL = (0.03, 0.04)  # m a tall object's top stands above the walls
PLACE_GAP = 1e-4  # objects start this far above the table
SETTLE_STEPS = 240
RGBA_WIDE = ((0.25, 0.60, 0.85, 1.0), (0.95, 0.60, 0.15, 1.0), (0.40, 0.75, 0.30, 1.0))
RGBA_TALL = ((0.90, 0.30, 0.25, 1.0), (0.85, 0.45, 0.70, 1.0))


def _box(sides: tuple[float, float, float], rgba: tuple[float, float, float, float]) -> ObjectSpec:
    spec = ObjectSpec(kind="box", dimensions=sides, rgba=rgba)
    return spec.model_copy(update={"mass": mass_for_size(spec_extents(spec))})


def _tall(rng: np.random.Generator, height: float) -> ObjectSpec:
    rgba = RGBA_TALL[int(rng.integers(len(RGBA_TALL)))]
    if rng.random() < 0.5:
        radius = float(rng.uniform(0.02, 0.026))
        spec = ObjectSpec(kind="cylinder", dimensions=(radius, height), rgba=rgba)
        return spec.model_copy(update={"mass": mass_for_size(spec_extents(spec))})
    side = float(rng.uniform(0.04, 0.05))
    return _box((side, side, height), rgba)


class _Layout:
    """Objects of one packed scene as specs and (u, v) centres in the tray's inside frame."""

    def __init__(self, rng: np.random.Generator, inside: TrayInside, wall_height: float) -> None:
        self.rng = rng
        self.size = inside.high - inside.low
        self.wall_height = wall_height
        self.items: list[tuple[ObjectSpec, float, float]] = []

    def wide_row(self, count: int, *, from_low_u: bool, from_low_v: bool) -> None:
        """A row of ``count`` wide boxes along u, ``PUSHER_GAP`` off the v wall on its side."""
        flat = self.rng.random() < 0.4
        length = float(self.rng.uniform(*WIDE_LENGTH))
        heights = self.rng.uniform(*(FLAT_HEIGHT if flat else WIDE_HEIGHT), size=count)
        # A row keeps to its half of the tray, so a box pushed out of it meets nothing of the other row.
        room = self.size[0] / 2 - END_GAP[1] - 0.006
        widths = self.rng.uniform(WIDE_WIDTH[0], min(WIDE_WIDTH[1], room / count), size=count)
        rgba = RGBA_WIDE[int(self.rng.integers(len(RGBA_WIDE)))]
        v = PUSHER_GAP + length / 2 if from_low_v else self.size[1] - PUSHER_GAP - length / 2
        u = float(self.rng.uniform(*END_GAP))
        for width, height in zip(widths, heights, strict=True):
            centre_u = u + width / 2 if from_low_u else self.size[0] - u - width / 2
            self.items.append((_box((float(width), length, float(height)), rgba), centre_u, v))
            u += float(width)

    def tall_corner(self, count: int, *, low_u: bool, low_v: bool) -> None:
        """``count`` tall objects flush in a corner and along its v wall, side by side along u."""
        u = 0.0
        for _ in range(count):
            height = self.wall_height + float(self.rng.uniform(*TALL_ABOVE_WALL))
            spec = _tall(self.rng, height)
            du, dv = spec_extents(spec)[:2]
            centre_u = u + du / 2 if low_u else self.size[0] - u - du / 2
            centre_v = dv / 2 if low_v else self.size[1] - dv / 2
            self.items.append((spec, centre_u, centre_v))
            u += float(du)


def make_packed_scene(
    seed: int,
    split: Split = "test",
    workspace: Workspace | None = None,
    *,
    table_height: float = 0.0,
    tray: Tray = PACKED_TRAY,
) -> Scene:
    """Build, settle and record a packed tray scene of 5-9 objects; the same seed gives the same scene.

    Args:
        seed: seed of the numpy generator.
        split: recorded in the scene (packed scenes hold procedural blocks only, which both splits use).
        workspace: the cell's workspace (the default one if None); the tray stands inside it.
        table_height: table-top height in the base frame.
        tray: the tray's walls.
    """
    workspace = workspace or Workspace()
    rng = np.random.default_rng(seed)
    inside = tray_inside(tray, workspace)
    layout = _Layout(rng, inside, tray.wall_height)
    rows = [int(rng.integers(2, 4)), int(rng.integers(2, 4))]
    mirror = bool(rng.random() < 0.5)  # which half holds which row
    layout.wide_row(rows[0], from_low_u=not mirror, from_low_v=True)
    layout.wide_row(rows[1], from_low_u=mirror, from_low_v=False)
    tall = int(rng.integers(1, sum(rows) // 2 + 1))
    first = math.ceil(tall / 2)
    layout.tall_corner(first, low_u=not mirror, low_v=False)
    layout.tall_corner(tall - first, low_u=mirror, low_v=True)
    client_id = connect_direct()
    try:
        add_table(client_id, height=table_height)
        spawn_tray(client_id, tray, workspace, table_height=table_height)
        placed = []
        for spec, u, v in layout.items:
            z = table_height + PLACE_GAP + bottom_offset(spec)
            position = (inside.x_min + u, inside.y_min + v, z)
            placed.append((spawn(client_id, spec, position, (0.0, 0.0, 0.0, 1.0)), spec))
        settle(client_id, SETTLE_STEPS)
        data = {
            "name": f"packed-seed{seed}",
            "seed": seed,
            "split": split,
            "workspace": workspace,
            "table_height": table_height,
            "tray": tray,
            "objects": [object_at(client_id, body, spec) for body, spec in placed],
            "metadata": {"kind": "packed", "wide": sum(rows), "tall": tall},
        }
        return validated(data, origin=str(data["name"]))
    finally:
        p.disconnect(physicsClientId=client_id)
