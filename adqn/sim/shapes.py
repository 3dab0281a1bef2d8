"""Geometry of the procedural objects: a prism's flat-shaded mesh, an arch's three boxes, a cup's five.

Both are centred on the object's centre of mass, the frame PyBullet puts a body's base at.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

# Arch proportions: each leg is a quarter of the span, the beam 35 % of the height.
ARCH_LEG = 0.25
ARCH_BEAM = 0.35

Mesh = tuple[list[list[float]], list[int], list[list[float]]]
Boxes = tuple[list[list[float]], list[list[float]]]


def prism_mesh(base: float, length: float, height: float) -> Mesh:
    """Vertices, triangle indices and normals of a flat-shaded prism centred on its centre of mass."""
    low, apex, half_y = -height / 3, 2 * height / 3, length / 2
    corners = [(-base / 2, low), (base / 2, low), (0.0, apex)]
    front = [[x, -half_y, z] for x, z in corners]
    back = [[x, half_y, z] for x, z in corners]
    # Counter-clockwise seen from outside: the renderer culls faces wound the other way, and a prism
    # wound inward showed the cameras little more than its base.
    faces = [
        [front[0], front[1], front[2]],
        [back[0], back[2], back[1]],
        [front[0], back[0], back[1], front[1]],
        [front[1], back[1], back[2], front[2]],
        [front[2], back[2], back[0], front[0]],
    ]
    vertices: list[list[float]] = []
    indices: list[int] = []
    normals: list[list[float]] = []
    for face in faces:
        a, b, c = (np.array(v) for v in face[:3])
        normal = np.cross(b - a, c - a)
        normal /= np.linalg.norm(normal)
        start = len(vertices)
        vertices.extend(face)
        normals.extend([normal.tolist()] * len(face))
        for k in range(1, len(face) - 1):
            indices.extend([start, start + k, start + k + 1])
    return vertices, indices, normals


def arch_boxes(span: float, depth: float, height: float) -> Boxes:
    """Half extents and centres of an arch's two legs and beam, relative to its centre of mass."""
    leg, beam = ARCH_LEG * span, ARCH_BEAM * height
    leg_height = height - beam
    halves = [[leg / 2, depth / 2, leg_height / 2]] * 2 + [[span / 2, depth / 2, beam / 2]]
    centres = [
        [-(span - leg) / 2, 0.0, leg_height / 2],
        [(span - leg) / 2, 0.0, leg_height / 2],
        [0.0, 0.0, leg_height + beam / 2],
    ]
    return halves, _about_centre_of_mass(halves, centres)


def cup_boxes(width: float, depth: float, height: float, wall: float) -> Boxes:
    """Half extents and centres of an open box (a square cup): a floor and four walls of thickness ``wall``,
    outer sides ``width`` x ``depth`` x ``height``, open at the top, relative to its centre of mass.

    Raises:
        ValueError: if the walls leave no room inside (a solid block is not a cup).
    """
    if 2 * wall >= min(width, depth) or wall >= height:
        raise ValueError(f"a {width} x {depth} x {height} m cup has no room inside walls of {wall} m")
    inner_height = height - wall
    wall_z = wall + inner_height / 2
    halves = [
        [width / 2, depth / 2, wall / 2],
        [wall / 2, depth / 2, inner_height / 2],
        [wall / 2, depth / 2, inner_height / 2],
        [width / 2 - wall, wall / 2, inner_height / 2],
        [width / 2 - wall, wall / 2, inner_height / 2],
    ]
    centres = [
        [0.0, 0.0, wall / 2],
        [-(width - wall) / 2, 0.0, wall_z],
        [(width - wall) / 2, 0.0, wall_z],
        [0.0, -(depth - wall) / 2, wall_z],
        [0.0, (depth - wall) / 2, wall_z],
    ]
    return halves, _about_centre_of_mass(halves, centres)


def _about_centre_of_mass(halves: list[list[float]], centres: list[list[float]]) -> list[list[float]]:
    """The boxes' centres moved so that their common centre of mass (uniform density) is the origin."""
    volumes = np.array([np.prod(h) for h in halves])
    points = np.array(centres)
    centre_of_mass = (points * volumes[:, None]).sum(axis=0) / volumes.sum()
    return (points - centre_of_mass).tolist()


# Procedural kinds built as one body of several boxes, and how their boxes follow from the dimensions.
COMPOUND_BOXES: dict[str, Callable[..., Boxes]] = {"arch": arch_boxes, "cup": cup_boxes}


def compound_boxes(kind: str, dimensions: tuple[float, ...] | list[float]) -> Boxes:
    """Half extents and centres of a compound kind's boxes ("arch" or "cup"), about its centre of mass."""
    return COMPOUND_BOXES[kind](*dimensions)
