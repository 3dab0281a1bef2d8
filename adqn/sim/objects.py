"""The object library: PyBullet's random URDFs, VPG's toy-block meshes, procedural blocks, users' files.

An :class:`ObjectSpec` says what an object is (kind, source or file, scale, size, colour, mass,
friction); :func:`spawn` puts one into a PyBullet client. Random URDF ids 000-899 are for training,
900-999 for testing only. Every library object is sized to fit the 85 mm gripper. A user's own URDF or
mesh is named by ``file`` (see :mod:`adqn.sim.object_files`).
"""

from __future__ import annotations

import functools
import math
import re
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pybullet as p
import pybullet_data
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, model_validator

from adqn.sim.bodies import add_rolling_friction, make_shapes, override_urdf
from adqn.sim.collision_meshes import CONVEX_SUFFIX, build_convex_cache
from adqn.sim.object_files import check_digest, load_urdf, resolve_object_file, urdf_file_geometry
from adqn.sim.shapes import COMPOUND_BOXES, compound_boxes

DATA_DIR = Path(__file__).parent / "data"
VPG_BLOCKS = ("0", "1", "2", "3", "4", "6", "7", "8")
RANDOM_URDF_DIR = Path(pybullet_data.getDataPath()) / "random_urdfs"

TRAIN_IDS: tuple[int, ...] = tuple(range(0, 900))
TEST_IDS: tuple[int, ...] = tuple(range(900, 1000))
Split = Literal["train", "test"]

ObjectKind = Literal["urdf", "mesh", "box", "cylinder", "sphere", "prism", "arch", "cup"]
# How many numbers ``dimensions`` holds per kind; urdf and mesh objects take their size from the file.
DIMENSION_COUNT = dict(urdf=0, mesh=0, box=3, cylinder=2, sphere=1, prism=3, arch=3, cup=4)

# Rescaling targets for random URDFs (m): largest side about 75 mm, and the middle side below 65 mm so the
# narrower horizontal side fits the 85 mm jaws in whatever pose the object comes to rest.
URDF_LARGEST = 0.075
URDF_MIDDLE_MAX = 0.065
URDF_LARGEST_MIN = 0.030

# Small spinning and rolling friction (Bullet multiplies them by the table's friction of 1.0): enough to
# stop round objects rolling for ever, too little to stop a push.
SPINNING_FRICTION = 0.001
ROLLING_FRICTION = 0.001
# What an object without its own values gets; a user's URDF keeps the file's unless the scene sets them.
DEFAULT_MASS = 0.1
DEFAULT_FRICTION = 0.8
DEFAULT_RGBA = (0.6, 0.6, 0.6, 1.0)
RGBA = tuple[float, float, float, float]


class SceneError(ValueError):
    """A scene or object description is wrong; the message names the field and what to fix."""


class ObjectSpec(BaseModel):
    """What one object is.

    ``dimensions`` (m, before ``scale``): box (x, y, z) sides; cylinder (radius, height); sphere
    (radius,); prism (base width x, length y, apex height z) of an isosceles triangle in x-z extruded
    along y; arch (span x, depth y, height z); cup, an open box (outer x, y, height z, wall thickness).
    ``source``: a three-digit random-URDF id ("042") for ``urdf``, a mesh file relative to the package
    data folder ("vpg_blocks/4.obj") for ``mesh``, empty otherwise.
    ``file``: instead of ``source``, a user's URDF or mesh (OBJ) file, relative to the scene file or
    absolute (held absolute once read); ``sha256`` pins its content and is filled in when empty. A scene
    may write ``{"urdf": "part.urdf"}`` or ``{"mesh": "part.obj"}`` for ``kind`` and ``file``. ``mass``,
    ``lateral_friction`` and ``rgba`` left out (None) keep a user URDF's own values.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: ObjectKind
    source: str = ""
    file: str = ""
    sha256: str = ""
    scale: float = Field(default=1.0, gt=0.0, allow_inf_nan=False)
    dimensions: tuple[float, ...] = ()
    rgba: RGBA | None = None
    mass: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    lateral_friction: float | None = Field(default=None, ge=0.0, le=2.0)

    @model_validator(mode="before")
    @classmethod
    def _from_file(cls, data: Any, info: ValidationInfo) -> Any:
        """Read the ``{"urdf": PATH}`` shorthand, resolve and pin a file, fill the library defaults."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        for kind in ("urdf", "mesh"):
            if kind in data:
                if "kind" in data or "file" in data:
                    raise ValueError(f'give either "{kind}": PATH or "kind" and "file", not both')
                data["kind"], data["file"] = kind, data.pop(kind)
        if data.get("file"):
            scene_dir = (info.context or {}).get("scene_dir")
            path = resolve_object_file(str(data["file"]), scene_dir)
            data["file"], data["sha256"] = str(path), check_digest(path, str(data.get("sha256") or ""))
        if not (data.get("kind") == "urdf" and data.get("file")):
            defaults = {"mass": DEFAULT_MASS, "lateral_friction": DEFAULT_FRICTION, "rgba": DEFAULT_RGBA}
            data.update({k: v for k, v in defaults.items() if data.get(k) is None})
        return data

    @model_validator(mode="after")
    def _consistent(self) -> ObjectSpec:
        count = DIMENSION_COUNT[self.kind]
        if len(self.dimensions) != count:
            raise ValueError(f"a {self.kind} needs {count} dimensions, got {list(self.dimensions)}")
        if any(not (math.isfinite(d) and d > 0) for d in self.dimensions):
            raise ValueError(f"dimensions must be positive finite metres, got {list(self.dimensions)}")
        if self.kind == "cup":
            compound_boxes("cup", self.dimensions)  # refuses walls that leave no room inside
        if self.rgba is not None and any(not 0.0 <= c <= 1.0 for c in self.rgba):
            raise ValueError(f"rgba values must lie in [0, 1], got {list(self.rgba)}")
        if self.file:
            suffix = Path(self.file).suffix.lower()
            if self.source:
                raise ValueError("an object comes from a source or a file, not both")
            if self.kind not in ("urdf", "mesh") or (suffix == ".urdf") != (self.kind == "urdf"):
                raise ValueError(f"a {self.kind} object cannot come from file {self.file} (a .urdf is urdf)")
        elif self.kind == "urdf":
            if not re.fullmatch(r"\d{3}", self.source):
                raise ValueError(f"a urdf source is a three-digit id like '042', got {self.source!r}")
            if not urdf_path(int(self.source)).is_file():
                raise ValueError(f"URDF file not found: {urdf_path(int(self.source))}")
        elif self.kind == "mesh":
            path = mesh_path(self.source)
            if not path.is_file():
                raise ValueError(f"mesh file not found: {path} (source {self.source!r})")
        elif self.source:
            raise ValueError(f"a {self.kind} is built from its dimensions; source must be empty")
        return self

    @property
    def urdf_id(self) -> int:
        """The random-URDF id of a ``urdf`` object."""
        if self.kind != "urdf" or self.file:
            raise ValueError(f"a {self.kind} object from {self.file or 'its dimensions'} has no URDF id")
        return int(self.source)


def urdf_path(urdf_id: int) -> Path:
    """File of random URDF ``urdf_id`` (0..999) in pybullet_data."""
    return RANDOM_URDF_DIR / f"{urdf_id:03d}" / f"{urdf_id:03d}.urdf"


def check_split(urdf_id: int, split: Split) -> None:
    """Refuse a random-URDF id that does not belong to ``split``.

    Raises:
        ValueError: for an id outside 0..999, or a test id (900..999) asked for in training.
    """
    if not 0 <= urdf_id <= 999:
        raise ValueError(f"random-URDF ids run from 0 to 999, got {urdf_id}")
    if split == "train" and urdf_id in TEST_IDS:
        raise ValueError(f"random URDF {urdf_id:03d} is a test object (900-999) and never used in training")


def mesh_path(source: str) -> Path:
    """The visual mesh file of a ``mesh`` source, inside the package data folder.

    Raises:
        ValueError: if ``source`` is absolute or climbs out of the data folder.
    """
    relative = Path(source)
    if not source or relative.is_absolute() or ".." in relative.parts:
        raise ValueError(f"a mesh source is a path inside the package data folder, got {source!r}")
    return DATA_DIR / relative


def collision_mesh_path(source: str | Path) -> Path:
    """The collision mesh: the cached convex decomposition ``<stem>_convex.obj`` where one exists.

    Args:
        source: a package ``mesh`` source, or the absolute path of a user's mesh file.
    """
    visual = source if isinstance(source, Path) else mesh_path(source)
    decomposed = visual.with_name(f"{visual.stem}{CONVEX_SUFFIX}.obj")
    return decomposed if decomposed.is_file() else visual


def vpg_block(name: str) -> str:
    """The ``mesh`` source of VPG toy block ``name`` ("0".."8", no "5")."""
    stem = name.removesuffix(".obj")
    if stem not in VPG_BLOCKS:
        raise ValueError(f"VPG has blocks {', '.join(VPG_BLOCKS)}; got {name!r}")
    return f"vpg_blocks/{stem}.obj"


@functools.cache
def obj_vertices(path: Path) -> NDArray[np.float64]:
    """The vertex positions (n x 3) of a Wavefront OBJ file, as written."""
    with open(path) as handle:
        rows = [line.split()[1:4] for line in handle if line.startswith("v ")]
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


@functools.cache
def urdf_vertices(urdf_id: int) -> NDArray[np.float64]:
    """Mesh vertices of random URDF ``urdf_id`` in its link frame at global scale 1 (mesh scale applied)."""
    found = re.search(r'scale="([^"]+)"', urdf_path(urdf_id).read_text())
    mesh_scale = np.array(found.group(1).split(), dtype=np.float64) if found else np.ones(3)
    return obj_vertices(urdf_path(urdf_id).with_suffix(".obj")) * mesh_scale


def urdf_extents(urdf_id: int) -> NDArray[np.float64]:
    """Bounding-box sides (m) of random URDF ``urdf_id`` at global scale 1."""
    vertices = urdf_vertices(urdf_id)
    return vertices.max(axis=0) - vertices.min(axis=0)


@functools.cache
def urdf_problem(urdf_id: int) -> str | None:
    """Why random URDF ``urdf_id`` is left out of the library, or None if it behaves.

    Found by dropping every object on a table: one has only NaN vertices, one has its frame origin
    (PyBullet's centre of mass) outside its shape, and flat sheets cannot be picked by a parallel gripper.
    """
    vertices = obj_vertices(urdf_path(urdf_id).with_suffix(".obj"))
    if len(vertices) < 4 or not np.isfinite(vertices).all():
        return "mesh vertices are missing or not finite"
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    sides = high - low
    if np.any(np.abs((low + high) / 2) > 0.35 * sides):
        return "the frame origin (its centre of mass) lies outside the shape"
    if sides.min() < sides.max() / 12:
        return "a flat sheet: thinner than 1/12 of its length"
    return None


@functools.cache
def usable_urdf_ids(split: Split) -> tuple[int, ...]:
    """The ids of ``split`` that load and behave (see :func:`urdf_problem`)."""
    ids = TRAIN_IDS if split == "train" else TEST_IDS
    return tuple(i for i in ids if urdf_problem(i) is None)


def urdf_scale(urdf_id: int, largest: float = URDF_LARGEST) -> float:
    """Global scale that fits random URDF ``urdf_id`` to the gripper.

    Scales the largest side to ``largest`` unless that makes the middle side wider than 65 mm, and never
    below a largest side of 30 mm.
    """
    _, middle, large = np.sort(urdf_extents(urdf_id))
    scale = min(largest / large, URDF_MIDDLE_MAX / middle)
    return float(max(scale, URDF_LARGEST_MIN / large))


def urdf_spec(
    urdf_id: int,
    *,
    split: Split,
    largest: float = URDF_LARGEST,
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0),
    lateral_friction: float = 0.8,
) -> ObjectSpec:
    """The spec of random URDF ``urdf_id`` rescaled for the gripper, its mass from its size.

    Raises:
        ValueError: if the id is not in ``split`` or is one of the objects left out (the reason is named).
    """
    check_split(urdf_id, split)
    problem = urdf_problem(urdf_id)
    if problem is not None:
        raise ValueError(f"random URDF {urdf_id:03d} is left out of the library: {problem}")
    scale = urdf_scale(urdf_id, largest)
    return ObjectSpec(
        kind="urdf",
        source=f"{urdf_id:03d}",
        scale=scale,
        rgba=rgba,
        mass=mass_for_size(urdf_extents(urdf_id) * scale),
        lateral_friction=lateral_friction,
    )


def mass_for_size(sides: NDArray[np.float64]) -> float:
    """A plausible mass (kg) for an object of these bounding sides: light wood, half filled, 20-300 g."""
    return float(np.clip(0.5 * 600.0 * np.prod(sides), 0.02, 0.3))


def visual_mesh(spec: ObjectSpec) -> Path:
    """The mesh file of a ``mesh`` object: the user's file or the package's."""
    return Path(spec.file) if spec.file else mesh_path(spec.source)


def spec_extents(spec: ObjectSpec) -> NDArray[np.float64]:
    """Bounding-box sides (m) of an object in its own frame, scale applied.

    A user's URDF is measured by PyBullet's collision bounding box, whatever its geometry.
    """
    if spec.kind == "urdf" and spec.file:
        sides = urdf_file_geometry(spec.file, spec.sha256)[0]
    elif spec.kind == "urdf":
        sides = urdf_extents(spec.urdf_id)
    elif spec.kind == "mesh":
        vertices = obj_vertices(visual_mesh(spec))
        sides = vertices.max(axis=0) - vertices.min(axis=0)
    elif spec.kind == "cylinder":
        radius, height = spec.dimensions
        sides = np.array([2 * radius, 2 * radius, height])
    elif spec.kind == "sphere":
        sides = np.full(3, 2 * spec.dimensions[0])
    elif spec.kind == "cup":
        sides = np.array(spec.dimensions[:3], dtype=np.float64)
    else:
        sides = np.array(spec.dimensions, dtype=np.float64)
    return np.asarray(sides, dtype=np.float64) * spec.scale


def bottom_offset(spec: ObjectSpec) -> float:
    """Height of an object's base frame above its lowest point when it stands upright (m)."""
    if spec.kind == "urdf" and spec.file:
        low = -urdf_file_geometry(spec.file, spec.sha256)[1]
    elif spec.kind == "urdf":
        low = urdf_vertices(spec.urdf_id)[:, 2].min()
    elif spec.kind == "mesh":
        low = obj_vertices(collision_mesh_path(visual_mesh(spec)))[:, 2].min()
    elif spec.kind == "prism":
        low = -spec.dimensions[2] / 3
    elif spec.kind in COMPOUND_BOXES:
        halves, centres = compound_boxes(spec.kind, spec.dimensions)
        low = min(c[2] - h[2] for h, c in zip(halves, centres, strict=True))
    else:
        low = -spec_extents(spec)[2] / 2 / spec.scale
    return float(-low * spec.scale)


def spawn(
    client_id: int,
    spec: ObjectSpec,
    position: tuple[float, float, float] | NDArray[np.float64],
    quat_xyzw: tuple[float, float, float, float] | NDArray[np.float64],
) -> int:
    """Add one object to a PyBullet client; its base frame (its centre of mass) at the given pose.

    Returns:
        The new body id.
    """
    pos = [float(v) for v in position]
    quat = [float(v) for v in quat_xyzw]
    if spec.kind == "urdf":
        path = Path(spec.file) if spec.file else urdf_path(spec.urdf_id)
        body = load_urdf(client_id, path, pos, quat, scale=spec.scale)
        override_urdf(
            client_id,
            body,
            rgba=spec.rgba,
            mass=spec.mass,
            lateral_friction=spec.lateral_friction if spec.file else None,
        )
        if spec.file:  # a user's file keeps its own spinning and rolling friction where it has any
            add_rolling_friction(client_id, body, rolling=ROLLING_FRICTION, spinning=SPINNING_FRICTION)
            return body
    else:
        mesh = visual_mesh(spec) if spec.kind == "mesh" else None
        collision, visual = make_shapes(
            client_id,
            spec.kind,
            scale=spec.scale,
            dimensions=spec.dimensions,
            rgba=spec.rgba or DEFAULT_RGBA,
            visual_file=mesh,
            collision_file=collision_mesh_path(mesh) if mesh else None,
        )
        body = p.createMultiBody(_mass(spec), collision, visual, pos, quat, physicsClientId=client_id)
    p.changeDynamics(
        body,
        -1,
        lateralFriction=_friction(spec),
        spinningFriction=SPINNING_FRICTION,
        rollingFriction=ROLLING_FRICTION,
        physicsClientId=client_id,
    )
    return int(body)


def _mass(spec: ObjectSpec) -> float:
    return DEFAULT_MASS if spec.mass is None else spec.mass


def _friction(spec: ObjectSpec) -> float:
    return DEFAULT_FRICTION if spec.lateral_friction is None else spec.lateral_friction


def build_collision_cache() -> list[Path]:
    """Write convex decompositions of the concave package meshes (see :mod:`adqn.sim.collision_meshes`).

    Returns:
        The files written.
    """
    return build_convex_cache(DATA_DIR / "vpg_blocks")
