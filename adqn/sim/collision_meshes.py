"""Convex decompositions of concave package meshes, cached beside them as ``<stem>_convex.obj``.

PyBullet collides a moving mesh with its convex hull, which fills an arch's opening. A multi-part OBJ
(one ``o`` group per convex part) is loaded as a compound of convex hulls instead. Two decompositions are
tried and the one that adds the least volume is kept: V-HACD (``pybullet.vhacd``) and slabs (the mesh cut
into equal slices along one axis, each slice replaced by its exact convex hull). For VPG's arch V-HACD
gives four parts whose hulls add 13 cm^3 (its opening is 50 cm^3); ten slab parts add 1.2 cm^3.
"""

from __future__ import annotations

import itertools
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pybullet as p
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

Points = NDArray[np.float64]

CONVEX_SUFFIX = "_convex"


def read_obj(path: Path) -> tuple[Points, NDArray[np.int64]]:
    """Vertices (n x 3) and triangles (m x 3, fans of larger faces) of an OBJ file."""
    vertices: list[list[float]] = []
    triangles: list[list[int]] = []
    with open(path) as handle:
        for line in handle:
            if line.startswith("v "):
                vertices.append([float(v) for v in line.split()[1:4]])
            elif line.startswith("f "):
                face = [int(token.split("/")[0]) - 1 for token in line.split()[1:]]
                triangles.extend([face[0], face[k], face[k + 1]] for k in range(1, len(face) - 1))
    return np.array(vertices, dtype=np.float64), np.array(triangles, dtype=np.int64).reshape(-1, 3)


def mesh_volume(vertices: Points, triangles: NDArray[np.int64]) -> float:
    """Enclosed volume of a closed triangle mesh (sum of signed tetrahedra from the origin)."""
    a, b, c = vertices[triangles[:, 0]], vertices[triangles[:, 1]], vertices[triangles[:, 2]]
    return abs(float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0)


def slab_parts(
    vertices: Points, triangles: NDArray[np.int64], axis: int, *, slabs: int = 64, tolerance: float = 1e-7
) -> list[Points]:
    """Cut a closed mesh into thin slabs along ``axis``, then merge neighbours while the hulls stay tight.

    The hull of a mesh between two planes is the hull of its vertices between them plus the points where
    its edges cross the planes, so each slab is exact. Neighbouring slabs are merged, cheapest first,
    while a merge adds less than ``tolerance`` (m^3) of volume, so flat stretches become one part.
    """
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    start, end = vertices[edges[:, 0]], vertices[edges[:, 1]]
    cuts = np.linspace(vertices[:, axis].min(), vertices[:, axis].max(), slabs + 1)
    parts = []
    for low, high in itertools.pairwise(cuts):
        inside = (vertices[:, axis] >= low) & (vertices[:, axis] <= high)
        points = [vertices[inside]]
        for plane in (low, high):
            a, b = start[:, axis] - plane, end[:, axis] - plane
            crossing = (a * b < 0) & (np.abs(b - a) > 1e-12)
            t = (a[crossing] / (a[crossing] - b[crossing]))[:, None]
            points.append(start[crossing] + t * (end[crossing] - start[crossing]))
        part = np.concatenate(points)
        if len(part) >= 4:
            parts.append(part[ConvexHull(part).vertices])
    while len(parts) > 1:
        costs = [_merge_cost(a, b) for a, b in itertools.pairwise(parts)]
        best = int(np.argmin(costs))
        if costs[best] > tolerance:
            break
        merged = np.concatenate(parts[best : best + 2])
        parts[best : best + 2] = [merged[ConvexHull(merged).vertices]]
    return parts


def _merge_cost(a: Points, b: Points) -> float:
    """Volume the hull of two neighbouring parts adds over the two hulls."""
    return ConvexHull(np.concatenate([a, b])).volume - ConvexHull(a).volume - ConvexHull(b).volume


def vhacd_parts(path: Path) -> list[Points]:
    """V-HACD's convex parts of an OBJ file (PyBullet's built-in decomposition)."""
    with tempfile.TemporaryDirectory() as scratch:
        target, log = Path(scratch) / "parts.obj", Path(scratch) / "vhacd.log"
        client_id = p.connect(p.DIRECT)
        try:
            with _quiet_stdout():  # V-HACD prints its progress straight to the C stdout
                p.vhacd(str(path), str(target), str(log), physicsClientId=client_id)
        finally:
            p.disconnect(physicsClientId=client_id)
        return _read_parts(target)


def filled_volume(parts: list[Points], volume: float) -> float:
    """Volume the parts' hulls add to a mesh of ``volume`` (0 for an exact decomposition)."""
    return sum(ConvexHull(part).volume for part in parts) - volume


def write_parts(path: Path, parts: list[Points]) -> None:
    """Write convex parts as one OBJ with an ``o`` group each, faces facing outwards."""
    lines, offset = [f"# {len(parts)} convex parts"], 1
    for index, part in enumerate(parts):
        hull = ConvexHull(part)
        lines.append(f"o part_{index}")
        lines.extend(f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in part)
        centre = part.mean(axis=0)
        for simplex in hull.simplices:
            a, b, c = part[simplex]
            if np.dot(np.cross(b - a, c - a), a - centre) < 0:
                simplex = simplex[::-1]
            lines.append("f " + " ".join(str(offset + int(i)) for i in simplex))
        offset += len(part)
    path.write_text("\n".join(lines) + "\n")


def build_convex_cache(folder: Path, *, concavity: float = 0.95) -> list[Path]:
    """Decompose each concave OBJ in ``folder`` and write ``<stem>_convex.obj`` beside it.

    A mesh counts as concave when its volume is below ``concavity`` times its hull's. Run once; the
    results are package data.

    Returns:
        The files written.
    """
    written = []
    for source in sorted(folder.glob("*.obj")):
        if source.stem.endswith(CONVEX_SUFFIX):
            continue
        vertices, triangles = read_obj(source)
        volume = mesh_volume(vertices, triangles)
        if volume >= concavity * ConvexHull(vertices).volume:
            continue
        candidates = [vhacd_parts(source)]
        candidates += [slab_parts(vertices, triangles, axis) for axis in range(3)]
        best = min(candidates, key=lambda parts: filled_volume(parts, volume))
        target = source.with_name(f"{source.stem}{CONVEX_SUFFIX}.obj")
        write_parts(target, best)
        written.append(target)
    return written


def _read_parts(path: Path) -> list[Points]:
    parts: list[list[list[float]]] = []
    with open(path) as handle:
        for line in handle:
            if line.startswith("o ") or not parts:
                parts.append([])
            if line.startswith("v "):
                parts[-1].append([float(v) for v in line.split()[1:4]])
    return [np.array(part) for part in parts if len(part) >= 4]


@contextmanager
def _quiet_stdout() -> Iterator[None]:
    saved = os.dup(1)
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)
