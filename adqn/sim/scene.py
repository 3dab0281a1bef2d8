"""Scenes: objects with their poses on the table, stored as JSON and loaded into a PyBullet client.

A scene is validated as a whole before anything is spawned, so a bad file changes nothing. Poses are the
objects' base frames (their centres of mass) in the robot base frame, quaternions (x, y, z, w). Object
files a scene names (``{"urdf": "parts/bolt.urdf"}``) are read relative to the scene file and written
back relative to it when they lie in its folder, so a folder of scenes and parts can be moved as one.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pybullet as p
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from adqn.sim.objects import TEST_IDS, ObjectSpec, SceneError, Split, spawn
from adqn.sim.tray import Tray
from hardware.config import Workspace

__all__ = [
    "Scene",
    "SceneError",
    "SceneObject",
    "capture_scene",
    "describe_errors",
    "load_scene",
    "object_at",
    "settle",
    "validated",
]

# A resting centre of mass may sit a hair below the table top only through contact penetration.
BELOW_TABLE_TOLERANCE = 0.002
DEFAULT_SETTLE_STEPS = 480  # 2 simulated seconds at 240 Hz


class SceneObject(BaseModel):
    """One object of a scene and its pose."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    spec: ObjectSpec
    position: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]

    @field_validator("position", "quat_xyzw")
    @classmethod
    def _finite(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if not all(math.isfinite(v) for v in value):
            raise ValueError(f"must be finite numbers, got {list(value)}")
        return value

    @field_validator("quat_xyzw")
    @classmethod
    def _unit(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if abs(math.sqrt(sum(v * v for v in value)) - 1.0) > 1e-3:
            raise ValueError(f"must be a unit quaternion (x, y, z, w), got {list(value)}")
        return value


class Scene(BaseModel):
    """Objects on the table with their poses, plus how the scene came about."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    format_version: Literal[1] = 1
    name: str = "scene"
    seed: int | None = None
    split: Split = Field(default="train", description="a train scene never holds a test object")
    workspace: Workspace = Workspace()
    table_height: float = Field(default=0.0, allow_inf_nan=False)
    tray: Tray | None = Field(default=None, description="a walled picking tray around the objects")
    objects: tuple[SceneObject, ...] = ()
    metadata: dict[str, str | int | float | bool] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _poses_on_table(self) -> Scene:
        ws = self.workspace
        for index, obj in enumerate(self.objects):
            x, y, z = obj.position
            named = (obj.spec.kind, obj.spec.source, Path(obj.spec.file).name if obj.spec.file else "")
            where = f"object {index} ({' '.join(filter(None, named))})"
            if not ws.contains(np.array([x, y])):
                raise ValueError(
                    f"{where} at x={x:.4f}, y={y:.4f} lies outside the table's workspace "
                    f"x [{ws.x_min}, {ws.x_max}], y [{ws.y_min}, {ws.y_max}]"
                )
            if z < self.table_height - BELOW_TABLE_TOLERANCE:
                raise ValueError(f"{where} at z={z:.4f} lies below the table top z={self.table_height}")
            if z > ws.z_max:
                raise ValueError(f"{where} at z={z:.4f} lies above the workspace ceiling z={ws.z_max}")
            if (
                self.split == "train"
                and obj.spec.kind == "urdf"
                and not obj.spec.file
                and obj.spec.urdf_id in TEST_IDS
            ):
                raise ValueError(f"{where} is a test object (ids 900-999) in a train scene")
        return self

    def to_json(self, *, folder: Path | None = None) -> str:
        """The scene as indented JSON; floats are written so that they read back exactly.

        Args:
            folder: where the scene file goes; object files inside it are written relative to it.
        """
        data = self.model_dump(mode="json")
        if folder is not None:
            for obj in data["objects"]:
                obj["spec"]["file"] = _relative(obj["spec"]["file"], folder)
        return _format_json(data) + "\n"

    @classmethod
    def from_json(cls, text: str, *, origin: str = "scene", folder: Path | None = None) -> Scene:
        """Parse and validate a scene from JSON text.

        Args:
            text: the JSON.
            origin: named in error messages.
            folder: what relative object file paths are relative to (the scene file's folder).

        Raises:
            SceneError: naming the line and column of a JSON syntax error, or the field that is wrong.
        """
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            where = f"line {err.lineno}, column {err.colno}"
            raise SceneError(f"{origin}: not valid JSON at {where}: {err.msg}") from err
        return validated(data, origin=origin, folder=folder)

    def save(self, path: str | Path) -> Path:
        """Write the scene to ``path`` (parent folders created); returns the path."""
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(self.to_json(folder=target.parent.resolve()))
        return target

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        """Read a scene file written by :meth:`save`.

        Raises:
            SceneError: if the file is missing, is not JSON, or describes an invalid scene.
        """
        source = Path(path)
        if not source.is_file():
            raise SceneError(f"scene file not found: {source}")
        return cls.from_json(source.read_text(), origin=str(source), folder=source.parent.resolve())


def _relative(file: str, folder: Path) -> str:
    """An object file's path relative to ``folder`` when it lies inside it, else as given."""
    if not file or not Path(file).is_relative_to(folder):
        return file
    return Path(file).relative_to(folder).as_posix()


def _format_json(value: Any, indent: int = 0) -> str:
    """JSON with one key per line but lists of numbers kept on one line, so a scene reads as a table."""
    pad, inner = "  " * indent, "  " * (indent + 1)
    if isinstance(value, dict) and value:
        items = [f"{inner}{json.dumps(k)}: {_format_json(v, indent + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value):
        items = [f"{inner}{_format_json(v, indent + 1)}" for v in value]
        return "[\n" + ",\n".join(items) + f"\n{pad}]"
    return json.dumps(value)


def validated(data: Any, *, origin: str = "scene", folder: Path | None = None) -> Scene:
    """Build a Scene from plain data, turning validation errors into one readable SceneError.

    Args:
        data: the scene as plain data.
        origin: named in error messages.
        folder: what relative object file paths are relative to (None: the working folder).
    """
    try:
        return Scene.model_validate(data, context={"scene_dir": folder})
    except ValidationError as err:
        raise SceneError(f"{origin}: invalid scene: {describe_errors(err)}") from err


def describe_errors(err: ValidationError) -> str:
    """Pydantic's errors as one line: ``field.path[index]: what is wrong; ...``."""
    problems = []
    for error in err.errors():
        message = str(error["msg"]).removeprefix("Value error, ")
        field = _field_path(error["loc"])
        problems.append(f"{field}: {message}" if field else message)
    return "; ".join(problems)


def _field_path(location: Sequence[int | str]) -> str:
    parts = []
    for item in location:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        elif parts:
            parts.append(f".{item}")
        else:
            parts.append(str(item))
    return "".join(parts)


def load_scene(client_id: int, scene: Scene) -> list[int]:
    """Spawn a scene's objects into a client (which should already hold a table).

    The whole scene is checked first (a Scene built with ``model_construct`` or edited in place is
    re-validated), so a bad scene adds no body.

    Returns:
        Body ids in the order of ``scene.objects``.

    Raises:
        SceneError: if the scene is invalid, or PyBullet refuses an object (spawned ones are removed).
    """
    checked = validated(scene.model_dump(mode="json"), origin=scene.name)
    bodies: list[int] = []
    try:
        for obj in checked.objects:
            bodies.append(spawn(client_id, obj.spec, obj.position, obj.quat_xyzw))
    except p.error as err:
        for body in bodies:
            p.removeBody(body, physicsClientId=client_id)
        raise SceneError(f"{scene.name}: PyBullet could not spawn object {len(bodies)}: {err}") from err
    return bodies


def settle(client_id: int, steps: int = DEFAULT_SETTLE_STEPS) -> None:
    """Step physics ``steps`` times (1/240 s each) so dropped or placed objects come to rest."""
    for _ in range(steps):
        p.stepSimulation(physicsClientId=client_id)


def capture_scene(client_id: int, bodies: Sequence[int], template: Scene) -> Scene:
    """The template scene with each object's pose replaced by its body's current pose.

    Args:
        client_id: PyBullet client.
        bodies: body ids in the order of ``template.objects``.
        template: the scene the bodies were spawned from (specs, name, seed, workspace, metadata).

    Raises:
        ValueError: if the number of bodies differs from the template's objects.
        SceneError: if a body now lies outside the workspace or below the table (remove it first).
    """
    if len(bodies) != len(template.objects):
        raise ValueError(f"{len(bodies)} bodies for a template of {len(template.objects)} objects")
    data = template.model_dump()
    data["objects"] = [
        object_at(client_id, body, obj.spec) for body, obj in zip(bodies, template.objects, strict=True)
    ]
    return validated(data, origin=template.name)


def object_at(client_id: int, body: int, spec: ObjectSpec) -> SceneObject:
    """A scene object made of ``spec`` at the current pose of ``body``.

    Raises:
        SceneError: if PyBullet reports a pose that is not finite (the body exploded).
    """
    position, quat = p.getBasePositionAndOrientation(body, physicsClientId=client_id)
    try:
        return SceneObject(spec=spec, position=position, quat_xyzw=quat)
    except ValidationError as err:
        raise SceneError(f"body {body} has no valid pose: {err.errors()[0]['msg']}") from err
