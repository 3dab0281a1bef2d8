"""The one plane fit: RANSAC over triples scored at once, refined by least squares."""

from __future__ import annotations

import numpy as np

from hardware.planes import fit_plane


def _tilted_table(rng: np.random.Generator, tilt_deg: float, n: int = 5_000) -> tuple[np.ndarray, np.ndarray]:
    """Points on a plane through (0, 0, 0.1) tilted about x, with 1 mm noise; and its unit normal."""
    tilt = np.radians(tilt_deg)
    normal = np.array([0.0, -np.sin(tilt), np.cos(tilt)])
    u, v = np.array([1.0, 0.0, 0.0]), np.cross(normal, [1.0, 0.0, 0.0])
    a, b = rng.uniform(-0.3, 0.3, size=(2, n))
    points = 0.1 * np.array([0, 0, 1.0]) + a[:, None] * u + b[:, None] * v
    return points + rng.normal(0, 0.001, size=points.shape) @ np.outer(normal, normal), normal


def test_the_table_is_found_under_objects_standing_on_it() -> None:
    rng = np.random.default_rng(3)
    table, normal = _tilted_table(rng, 10.0)
    objects = rng.uniform([-0.1, -0.1, 0.13], [0.1, 0.1, 0.25], size=(2_000, 3))  # 29 % of the points
    fit = fit_plane(np.vstack([table, objects]), threshold=0.004, seed=1)
    assert fit is not None
    assert np.degrees(np.arccos(min(1.0, float(fit.normal @ normal)))) < 0.3
    assert fit.inliers[: len(table)].mean() > 0.99
    assert fit.inliers[len(table) :].mean() < 0.02
    assert fit.rms < 0.0015
    assert abs(float((fit.centroid - [0, 0, 0.1]) @ normal)) < 0.001


def test_the_normal_points_as_asked() -> None:
    table, _ = _tilted_table(np.random.default_rng(0), 0.0, n=500)
    up = fit_plane(table, threshold=0.004)
    down = fit_plane(table, threshold=0.004, towards=np.array([0.0, 0.0, -1.0]))
    assert up is not None and down is not None
    assert up.normal[2] > 0.99 and down.normal[2] < -0.99


def test_points_that_span_no_plane_give_none() -> None:
    line = np.outer(np.linspace(0, 1, 50), [1.0, 2.0, 3.0])
    assert fit_plane(line, threshold=0.001) is None
    assert fit_plane(np.zeros((2, 3)), threshold=0.001) is None
