"""Seeded scene generators: random clutter, "adhesive" rows of blocks in contact, and stacks.

Each generator builds the scene in its own headless PyBullet client, lets it settle, keeps the objects
that came to rest inside the workspace and returns their poses as a :class:`Scene`. The same seed gives
the same scene.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from adqn.sim.families import FamilyObject, draw_family_object
from adqn.sim.objects import (
    VPG_BLOCKS,
    ObjectSpec,
    Split,
    bottom_offset,
    mass_for_size,
    spawn,
    spec_extents,
    urdf_spec,
    usable_urdf_ids,
    vpg_block,
)
from adqn.sim.scene import Scene, object_at, settle, validated
from hardware.config import Workspace
from hardware.pybullet.furniture import add_table, connect_direct
from hardware.transforms import matrix_to_quat, quat_to_matrix

SceneKind = Literal["clutter", "adhesive", "stack"]
Library = Literal["mixed", "urdf", "blocks", "families"]
RGBA = tuple[float, float, float, float]

PALETTE: tuple[RGBA, ...] = (
    (0.90, 0.30, 0.25, 1.0),
    (0.95, 0.60, 0.15, 1.0),
    (0.95, 0.85, 0.25, 1.0),
    (0.40, 0.75, 0.30, 1.0),
    (0.25, 0.60, 0.85, 1.0),
    (0.45, 0.35, 0.80, 1.0),
    (0.85, 0.45, 0.70, 1.0),
    (0.55, 0.40, 0.25, 1.0),
    (0.35, 0.75, 0.70, 1.0),
    (0.75, 0.75, 0.75, 1.0),
)

DROP_MARGIN = 0.10  # clutter falls into the workspace shrunk by this much, so it stays a pile
DROP_CLEARANCE = 0.03  # a dropped object starts this far above the highest body
DROP_INTERVAL = 60  # steps between drops (0.25 s)
PLACE_GAP = 1e-4  # placed objects start this far above their support, so they do not start in contact
FINAL_SETTLE = 120  # steps after objects that left the workspace were removed
GROUP_GAP = 0.02  # clearance between the footprints of rows and stacks


@dataclass(frozen=True)
class _Footprint:
    """A rectangle on the table: centre, half sides along its own axes, and yaw."""

    centre: NDArray[np.float64]
    half: NDArray[np.float64]
    yaw: float

    def axes(self) -> NDArray[np.float64]:
        """Its unit axes as rows."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, s], [-s, c]])

    def overlaps(self, other: _Footprint) -> bool:
        """Separating-axis test of two rectangles."""
        offset = other.centre - self.centre
        for axis in np.concatenate([self.axes(), other.axes()]):
            reach = np.abs(self.axes() @ axis) @ self.half + np.abs(other.axes() @ axis) @ other.half
            if abs(offset @ axis) > reach:
                return False
        return True


@dataclass(frozen=True)
class Placed:
    """A body the generator put into its client, with the spec it was made from."""

    body: int
    spec: ObjectSpec


def random_block(rng: np.random.Generator) -> ObjectSpec:
    """A toy block of 25-100 mm: a box, cylinder, prism, arch or one of VPG's meshes."""
    kind = rng.choice(["box", "cylinder", "prism", "arch", "mesh"], p=[0.3, 0.2, 0.15, 0.1, 0.25])
    rgba = PALETTE[rng.integers(len(PALETTE))]
    if kind == "mesh":
        source = vpg_block(str(rng.choice(VPG_BLOCKS)))
        spec = ObjectSpec(kind="mesh", source=source, rgba=rgba)
    elif kind == "box":
        # x may be a long bar; y and z stay below 65 mm so some side always fits the jaws.
        dims = (rng.uniform(0.025, 0.10), rng.uniform(0.025, 0.065), rng.uniform(0.025, 0.065))
        spec = ObjectSpec(kind="box", dimensions=dims, rgba=rgba)
    elif kind == "cylinder":
        radius_height = (rng.uniform(0.0125, 0.032), rng.uniform(0.025, 0.10))
        spec = ObjectSpec(kind="cylinder", dimensions=radius_height, rgba=rgba)
    elif kind == "prism":
        dims = (rng.uniform(0.03, 0.08), rng.uniform(0.025, 0.065), rng.uniform(0.025, 0.06))
        spec = ObjectSpec(kind="prism", dimensions=dims, rgba=rgba)
    else:
        dims = (rng.uniform(0.06, 0.10), rng.uniform(0.025, 0.05), rng.uniform(0.035, 0.06))
        spec = ObjectSpec(kind="arch", dimensions=dims, rgba=rgba)
    return _with_mass(spec)


def _with_mass(spec: ObjectSpec) -> ObjectSpec:
    return spec.model_copy(update={"mass": mass_for_size(spec_extents(spec))})


def random_object(rng: np.random.Generator, *, split: Split, library: Library = "mixed") -> ObjectSpec:
    """An object from ``library``: random URDFs of ``split``, toy blocks, or half and half."""
    if library == "blocks" or (library == "mixed" and rng.random() < 0.5):
        return random_block(rng)
    urdf_id = int(rng.choice(usable_urdf_ids(split)))
    rgba = PALETTE[rng.integers(len(PALETTE))]
    return urdf_spec(urdf_id, split=split, largest=rng.uniform(0.045, 0.085), rgba=rgba)


def _box(rng: np.random.Generator, sides: tuple[float, float, float]) -> ObjectSpec:
    rgba = PALETTE[rng.integers(len(PALETTE))]
    return _with_mass(ObjectSpec(kind="box", dimensions=sides, rgba=rgba))


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


class _Builder:
    """Puts objects into one client: drops from above, or places them resting on a support."""

    def __init__(self, client_id: int, rng: np.random.Generator, workspace: Workspace, table: float) -> None:
        self.client_id = client_id
        self.rng = rng
        self.workspace = workspace
        self.table = table
        self.placed: list[Placed] = []
        self.footprints: list[_Footprint] = []

    def _colour(self) -> RGBA:
        return PALETTE[self.rng.integers(len(PALETTE))]

    def drop(self, item: ObjectSpec | FamilyObject) -> None:
        """Drop an object over the middle of the workspace, above everything: in a random orientation, or
        a family object in its resting orientation turned by a random yaw."""
        ws, m = self.workspace, DROP_MARGIN
        x = self.rng.uniform(ws.x_min + m, ws.x_max - m)
        y = self.rng.uniform(ws.y_min + m, ws.y_max - m)
        spec, rest = (item.spec, item.rest) if isinstance(item, FamilyObject) else (item, None)
        if rest is None:
            quat = self.rng.normal(size=4)  # a normalised Gaussian 4-vector is a uniform random rotation
            quat /= np.linalg.norm(quat)
        else:
            turn = quat_to_matrix(_yaw_quat(self.rng.uniform(-math.pi, math.pi)))
            quat = matrix_to_quat(turn @ quat_to_matrix(rest))
        tops = [p.getAABB(item.body, physicsClientId=self.client_id)[1][2] for item in self.placed]
        top = max([self.table, *tops])
        # Spawn, then lift so the object's lowest point clears everything placed so far.
        body = spawn(self.client_id, spec, (x, y, top), quat)
        low = p.getAABB(body, physicsClientId=self.client_id)[0][2]
        position = (x, y, top + (top + DROP_CLEARANCE - low))
        p.resetBasePositionAndOrientation(body, position, quat, physicsClientId=self.client_id)
        self.placed.append(Placed(body, spec))
        settle(self.client_id, DROP_INTERVAL)

    def free_spot(self, half_sides: tuple[float, float], yaw: float) -> NDArray[np.float64] | None:
        """A centre for a footprint rectangle that fits the workspace and clears earlier groups, or None."""
        ws = self.workspace
        footprint = _Footprint(np.zeros(2), np.array(half_sides) + GROUP_GAP / 2, yaw)
        reach = np.abs(footprint.axes().T) @ footprint.half  # half extents of its axis-aligned box
        low = np.array([ws.x_min, ws.y_min]) + reach
        high = np.array([ws.x_max, ws.y_max]) - reach
        if np.any(low >= high):
            return None
        for _ in range(200):
            candidate = _Footprint(self.rng.uniform(low, high), footprint.half, yaw)
            if not any(candidate.overlaps(other) for other in self.footprints):
                self.footprints.append(candidate)
                return candidate.centre
        return None

    def place(self, spec: ObjectSpec, xy: NDArray[np.float64], bottom: float, yaw: float) -> float:
        """Place an upright object with its base at height ``bottom``; returns the height of its top."""
        height = float(spec_extents(spec)[2])
        centre_z = bottom + PLACE_GAP + bottom_offset(spec)
        body = spawn(self.client_id, spec, (float(xy[0]), float(xy[1]), centre_z), _yaw_quat(yaw))
        self.placed.append(Placed(body, spec))
        return bottom + PLACE_GAP + height

    def add_row(self, count: int) -> bool:
        """Place ``count`` boxes side by side in contact, no gap for a finger; False if no room."""
        depth = self.rng.uniform(0.03, 0.055)
        widths = self.rng.uniform(0.03, 0.06, size=count)
        heights = self.rng.uniform(0.025, 0.06, size=count)
        length = float(widths.sum())
        yaw = self.rng.uniform(-math.pi, math.pi)
        centre = self.free_spot((length / 2, depth / 2), yaw)
        if centre is None:
            return False
        along = np.array([math.cos(yaw), math.sin(yaw)])
        offsets = np.cumsum(widths) - widths / 2 - length / 2
        for width, height, offset in zip(widths, heights, offsets, strict=True):
            box = _box(self.rng, (float(width), depth, float(height)))
            self.place(box, centre + offset * along, self.table, yaw)
        return True

    def add_stack(self, count: int) -> bool:
        """Stack ``count`` objects, each smaller than the one below; False if no room."""
        side = self.rng.uniform(0.045, 0.07, size=2)
        # Upper levels turn freely, so the footprint is the base's circumscribed square.
        reach = float(np.hypot(*side)) / 2 + 0.004
        centre = self.free_spot((reach, reach), 0.0)
        if centre is None:
            return False
        bottom = self.table
        for level in range(count):
            height = float(self.rng.uniform(0.025, 0.045))
            if level > 0 and level == count - 1 and self.rng.random() < 0.4:
                radius = float(self.rng.uniform(0.4, 0.5) * side.min())
                spec = _with_mass(
                    ObjectSpec(kind="cylinder", dimensions=(radius, height), rgba=self._colour())
                )
            else:
                spec = _box(self.rng, (float(side[0]), float(side[1]), height))
            xy = centre + self.rng.uniform(-0.004, 0.004, size=2)
            bottom = self.place(spec, xy, bottom, self.rng.uniform(-math.pi, math.pi))
            side = side * self.rng.uniform(0.7, 0.9)
        return True

    def add_groups(self, kind: SceneKind, n: int) -> int:
        """Place rows (adhesive) or stacks of up to ``n`` objects in all; returns how many were placed."""
        placed = 0
        while n - placed >= 2:
            size = int(self.rng.integers(2, 5)) if kind == "adhesive" else int(self.rng.integers(2, 4))
            # Where a group finds no room, smaller ones are tried before giving up.
            for count in range(min(size, n - placed), 1, -1):
                if self.add_row(count) if kind == "adhesive" else self.add_stack(count):
                    placed += count
                    break
            else:
                break
        return placed

    def kept(self) -> list[Placed]:
        """Remove bodies that left the workspace or fell below the table; return the others."""
        keep = []
        for item in self.placed:
            position = np.array(p.getBasePositionAndOrientation(item.body, physicsClientId=self.client_id)[0])
            inside = self.workspace.contains(position) and position[2] >= self.table
            if inside and position[2] <= self.workspace.z_max:
                keep.append(item)
            else:
                p.removeBody(item.body, physicsClientId=self.client_id)
        self.placed = keep
        return keep


def make_scene(
    kind: SceneKind,
    n: int,
    seed: int,
    split: Split = "train",
    workspace: Workspace | None = None,
    *,
    table_height: float = 0.0,
    library: Library = "mixed",
    pool: Sequence[ObjectSpec] = (),
) -> Scene:
    """Build, settle and record a scene of ``n`` objects.

    Clutter is topped up until ``n`` objects rest in the workspace (at most ``2 n`` drops), so it falls
    short only if objects keep bouncing out. Rows and stacks that find no room are dropped as clutter.

    Args:
        kind: "clutter" (dropped one by one), "adhesive" (rows of 2-4 boxes in contact) or "stack"
            (towers of 2-3).
        n: number of objects (1..30).
        seed: seed of the numpy generator; the same seed gives the same scene.
        split: "train" never uses the test objects (random URDFs 900-999).
        workspace: where objects may rest; the cell's default workspace if None.
        table_height: table-top height in the base frame.
        library: what clutter (and objects that found no room in a row or stack) is drawn from: random
            "urdf" objects, toy "blocks", "mixed" (half and half), or the shape "families" of
            :mod:`adqn.sim.families` (their training ranges for split "train", unseen ranges for "test").
        pool: objects to draw from instead (uniformly, with replacement), e.g. a user's own files.

    Raises:
        ValueError: for an unknown kind or an object count outside 1..30.
    """
    if kind not in ("clutter", "adhesive", "stack"):
        raise ValueError(f"scene kind must be clutter, adhesive or stack, got {kind!r}")
    if not 1 <= n <= 30:
        raise ValueError(f"a scene holds 1 to 30 objects, got {n}")
    workspace = workspace or Workspace()
    rng = np.random.default_rng(seed)
    client_id = connect_direct()
    try:
        add_table(client_id, height=table_height)
        builder = _Builder(client_id, rng, workspace, table_height)
        left = n if kind == "clutter" else n - builder.add_groups(kind, n)
        _top_up(builder, left, n, _drawer(rng, split=split, library=library, pool=pool))
        settle(client_id, FINAL_SETTLE)
        data = {
            "name": f"{kind}-{n}-seed{seed}",
            "seed": seed,
            "split": split,
            "workspace": workspace,
            "table_height": table_height,
            "objects": [object_at(client_id, item.body, item.spec) for item in builder.kept()],
            "metadata": {"kind": kind, "requested": n, "library": "files" if pool else library},
        }
        return validated(data, origin=str(data["name"]))
    finally:
        p.disconnect(physicsClientId=client_id)


def _drawer(
    rng: np.random.Generator, *, split: Split, library: Library, pool: Sequence[ObjectSpec]
) -> Callable[[], ObjectSpec | FamilyObject]:
    """What clutter draws each object from: the pool, the shape families or the library."""
    if pool:
        return lambda: pool[int(rng.integers(len(pool)))]
    if library == "families":
        return lambda: draw_family_object(rng, split, PALETTE[rng.integers(len(PALETTE))])
    return lambda: random_object(rng, split=split, library=library)


def _top_up(builder: _Builder, left: int, n: int, draw: Callable[[], ObjectSpec | FamilyObject]) -> None:
    """Drop ``left`` drawn objects, then more until ``n`` rest in the workspace (2 n drops in all)."""
    drops = 0
    while True:
        for _ in range(min(left, 2 * n - drops)):
            builder.drop(draw())
            drops += 1
        settle(builder.client_id)
        left = n - len(builder.kept())
        if left == 0 or drops >= 2 * n:
            return


def generate_scene_file(
    *, seed: int, objects: int, kind: SceneKind, split: Split, out: str | Path, library: Library = "mixed"
) -> Path:
    """Generate a scene with :func:`make_scene` and save it as JSON at ``out``; returns the path."""
    return make_scene(kind, objects, seed, split, library=library).save(out)
