"""PyBullet shapes and dynamics of one object: procedural and mesh shapes, a URDF's overridden values.

Kept apart from :mod:`adqn.sim.objects` (what an object is) so that module stays about the library; every
function here takes plain values and the client id.
"""

from __future__ import annotations

from pathlib import Path

import pybullet as p

from adqn.sim.shapes import COMPOUND_BOXES, compound_boxes, prism_mesh
from hardware.pybullet.boxes import box_compound_shapes

RGBA = tuple[float, float, float, float]


def make_shapes(
    client_id: int,
    kind: str,
    *,
    scale: float,
    dimensions: tuple[float, ...],
    rgba: RGBA,
    visual_file: Path | None = None,
    collision_file: Path | None = None,
) -> tuple[int, int]:
    """Collision and visual shape ids of a mesh or procedural object, centred on its centre of mass.

    Args:
        client_id: PyBullet client.
        kind: "mesh", "box", "cylinder", "sphere", "prism", "arch" or "cup".
        scale: global scale.
        dimensions: the kind's dimensions before scale (see :class:`adqn.sim.objects.ObjectSpec`).
        rgba: colour.
        visual_file: a mesh's visual OBJ file.
        collision_file: a mesh's collision OBJ file.
    """
    s = scale
    if kind == "mesh":
        if visual_file is None or collision_file is None:
            raise ValueError("a mesh needs its visual and collision files")
        return _mesh_shapes(client_id, visual_file, collision_file, scale=s, rgba=rgba)
    if kind in COMPOUND_BOXES:
        halves, centres = compound_boxes(kind, [d * s for d in dimensions])
        return box_compound_shapes(client_id, halves, centres, rgba)
    return _solid_shapes(client_id, kind, [d * s for d in dimensions], list(rgba))


def _solid_shapes(client_id: int, kind: str, sides: list[float], colour: list[float]) -> tuple[int, int]:
    """Collision and visual shapes of a single-shape kind from its scaled dimensions."""
    if kind == "box":
        half = [d / 2 for d in sides]
        collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client_id)
        visual = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=colour, physicsClientId=client_id
        )
    elif kind == "cylinder":
        radius, height = sides
        # PyBullet names the cylinder's height ``height`` for collision shapes and ``length`` for visuals.
        collision = p.createCollisionShape(
            p.GEOM_CYLINDER, radius=radius, height=height, physicsClientId=client_id
        )
        visual = p.createVisualShape(
            p.GEOM_CYLINDER, radius=radius, length=height, rgbaColor=colour, physicsClientId=client_id
        )
    elif kind == "sphere":
        radius = sides[0]
        collision = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=client_id)
        visual = p.createVisualShape(
            p.GEOM_SPHERE, radius=radius, rgbaColor=colour, physicsClientId=client_id
        )
    elif kind == "prism":
        vertices, indices, normals = prism_mesh(*sides)
        collision = p.createCollisionShape(p.GEOM_MESH, vertices=vertices, physicsClientId=client_id)
        visual = p.createVisualShape(
            p.GEOM_MESH,
            vertices=vertices,
            indices=indices,
            normals=normals,
            rgbaColor=colour,
            physicsClientId=client_id,
        )
    else:
        raise ValueError(f"no shapes for a {kind!r} object")
    return int(collision), int(visual)


def _mesh_shapes(
    client_id: int, visual_file: Path, collision_file: Path, *, scale: float, rgba: RGBA
) -> tuple[int, int]:
    scale3 = [scale] * 3
    collision = p.createCollisionShape(
        p.GEOM_MESH, fileName=str(collision_file), meshScale=scale3, physicsClientId=client_id
    )
    visual = p.createVisualShape(
        p.GEOM_MESH,
        fileName=str(visual_file),
        meshScale=scale3,
        rgbaColor=list(rgba),
        physicsClientId=client_id,
    )
    return int(collision), int(visual)


def override_urdf(
    client_id: int,
    body: int,
    *,
    rgba: RGBA | None,
    mass: float | None,
    lateral_friction: float | None,
) -> None:
    """Set the values given on a loaded URDF (None keeps the file's): every link's colour and lateral
    friction, the base's mass (its inertia scaled with it)."""
    links = range(-1, p.getNumJoints(body, physicsClientId=client_id))
    if rgba is not None:
        for link in links:
            p.changeVisualShape(body, link, rgbaColor=list(rgba), physicsClientId=client_id)
    if mass is not None:
        # PyBullet computed the inertia for the file's mass; keep it consistent with ours.
        file_mass, _, inertia = p.getDynamicsInfo(body, -1, physicsClientId=client_id)[:3]
        inertia_diagonal = [v * mass / file_mass for v in inertia]
        p.changeDynamics(
            body, -1, mass=mass, localInertiaDiagonal=inertia_diagonal, physicsClientId=client_id
        )
    if lateral_friction is not None:
        for link in links:
            p.changeDynamics(body, link, lateralFriction=lateral_friction, physicsClientId=client_id)


def add_rolling_friction(client_id: int, body: int, *, rolling: float, spinning: float) -> None:
    """Give links without spinning or rolling friction these values, so round parts do not roll for ever."""
    for link in range(-1, p.getNumJoints(body, physicsClientId=client_id)):
        file_rolling, file_spinning = p.getDynamicsInfo(body, link, physicsClientId=client_id)[6:8]
        if file_rolling == 0.0:
            p.changeDynamics(body, link, rollingFriction=rolling, physicsClientId=client_id)
        if file_spinning == 0.0:
            p.changeDynamics(body, link, spinningFriction=spinning, physicsClientId=client_id)
