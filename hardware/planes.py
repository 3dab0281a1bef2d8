"""The dominant plane of a point cloud: RANSAC over random triples, then least squares on its inliers.

One fit for every place that looks for the table in depth (``adqn check-frame``, the server's per-view
checks, the calibration's table check). The candidate planes are scored all at once on a random subset of
the points, as one matrix product, instead of one pass over every point per candidate: a request's frame
check runs this on the serving path, where a Python loop of several hundred full passes cost more than
the inference itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

SCORE_POINTS = 2_000  # candidates are ranked by their inliers among this many points
MIN_POINTS = 3


@dataclass(frozen=True)
class PlaneFit:
    """A plane through ``centroid`` with unit ``normal`` and the points within the threshold of it.

    Attributes:
        normal: unit normal, oriented as the caller asked (see :func:`fit_plane`).
        centroid: mean of the inliers.
        inliers: mask over the points given.
        rms: RMS distance of the inliers from the refined plane.
    """

    normal: NDArray[np.float64]
    centroid: NDArray[np.float64]
    inliers: NDArray[np.bool_]
    rms: float


def fit_plane(
    points: NDArray[np.float64],
    *,
    threshold: float,
    trials: int = 300,
    seed: int = 0,
    towards: NDArray[np.float64] | None = None,
) -> PlaneFit | None:
    """The plane most points lie within ``threshold`` of, or None if no three points span one.

    Args:
        points: N x 3 finite points.
        threshold: inlier distance (m).
        trials: random triples tried.
        seed: seed of the triples and of the scoring subset.
        towards: orient the normal so this point lies on its positive side (default: +z up).
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) < MIN_POINTS:
        return None
    rng = np.random.default_rng(seed)
    triples = points[rng.integers(0, len(points), size=(trials, 3))]
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    spanning = lengths > 1e-12
    if not spanning.any():
        return None
    normals = normals[spanning] / lengths[spanning, None]
    offsets = np.einsum("ij,ij->i", normals, triples[spanning, 0])
    score = points[rng.choice(len(points), size=min(SCORE_POINTS, len(points)), replace=False)]
    counts = (np.abs(score @ normals.T - offsets) < threshold).sum(axis=0)
    best = int(np.argmax(counts))
    inliers = np.abs(points @ normals[best] - offsets[best]) < threshold
    on_plane = points[inliers]
    if len(on_plane) < MIN_POINTS:
        return None
    centroid = on_plane.mean(axis=0)
    normal = np.linalg.svd(on_plane - centroid, full_matrices=False)[2][-1]
    up = (np.asarray(towards, dtype=np.float64) - centroid) if towards is not None else np.array([0, 0, 1.0])
    if normal @ up < 0:
        normal = -normal
    rms = float(np.sqrt(np.mean(((on_plane - centroid) @ normal) ** 2)))
    return PlaneFit(normal=normal, centroid=centroid, inliers=inliers, rms=rms)
