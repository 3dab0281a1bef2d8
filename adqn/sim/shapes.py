"""Geometry of the procedural objects: a prism's flat-shaded mesh and an arch's three boxes.

Both are centred on the object's centre of mass, the frame PyBullet puts a body's base at.
"""

from __future__ import annotations

import numpy as np

# Arch proportions: each leg is a quarter of the span, the beam 35 % of the height.
ARCH_LEG = 0.25
ARCH_BEAM = 0.35

Mesh = tuple[list[list[float]], list[int], list[list[float]]]


def prism_mesh(base: float, length: float, height: float) -> Mesh:
    """Vertices, triangle indices and normals of a flat-shaded prism centred on its centre of mass."""
    low, apex, half_y = -height / 3, 2 * height / 3, length / 2
    corners = [(-base / 2, low), (base / 2, low), (0.0, apex)]
    front = [[x, -half_y, z] for x, z in corners]
    back = [[x, half_y, z] for x, z in corners]
    faces = [
        [front[0], front[2], front[1]],
        [back[0], back[1], back[2]],
        [front[0], front[1], back[1], back[0]],
        [front[1], front[2], back[2], back[1]],
        [front[2], front[0], back[0], back[2]],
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


def arch_boxes(span: float, depth: float, height: float) -> tuple[list[list[float]], list[list[float]]]:
    """Half extents and centres of an arch's two legs and beam, relative to its centre of mass."""
    leg, beam = ARCH_LEG * span, ARCH_BEAM * height
    leg_height = height - beam
    halves = [[leg / 2, depth / 2, leg_height / 2]] * 2 + [[span / 2, depth / 2, beam / 2]]
    centres = np.array(
        [
            [-(span - leg) / 2, 0.0, leg_height / 2],
            [(span - leg) / 2, 0.0, leg_height / 2],
            [0.0, 0.0, leg_height + beam / 2],
        ]
    )
    volumes = np.array([np.prod(h) for h in halves])
    centre_of_mass = (centres * volumes[:, None]).sum(axis=0) / volumes.sum()
    return halves, (centres - centre_of_mass).tolist()
