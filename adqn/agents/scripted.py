"""Scripted agents: baselines that need no training (random, heuristic).

They look only at the depth heightmap of an observation, work on any grid and report the wall time of
their ranking as ``inference``.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from adqn.actions import NUM_ROTATIONS, Action, Primitive, make_action
from adqn.agents.base import Observation, RankedActions
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import OBJECT_HEIGHT

# The jaws open this wide for a grasp (make_action's grasp_width): a wider object cannot be held there.
MAX_JAW_WIDTH = 0.085  # m (a 2F-85)
# The band inside an object's edge where the jaws' pads meet it.
FACE_BAND = 0.006  # m
# Faces lower than this fraction of the grasp point's height in that band slope away from the jaws.
SLOPED_FACE = 0.6
# Faces at least this fraction of it stand: the jaws close on them instead.
STANDING_FACE = 0.8


class RandomAgent:
    """Grasps (and optionally shifts) at random object pixels and yaws: the floor any method must beat."""

    name = "random"
    spec: HeightmapSpec | None = None  # any grid

    def __init__(self, *, seed: int = 0, shift_probability: float = 0.0) -> None:
        self.rng = np.random.default_rng(seed)
        self.shift_probability = shift_probability

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        """``top_k`` random actions on pixels that show an object (anywhere when none does)."""
        t0 = time.perf_counter()
        heightmaps = observation.heightmaps
        rows, cols = np.nonzero(heightmaps.depth > OBJECT_HEIGHT)
        if len(rows) == 0:
            rows, cols = np.nonzero(np.ones_like(heightmaps.depth, dtype=bool))
        actions = []
        for _ in range(top_k):
            i = int(self.rng.integers(len(rows)))
            shift = self.rng.random() < self.shift_probability
            actions.append(
                make_action(
                    Primitive.SHIFT if shift else Primitive.GRASP,
                    row=int(rows[i]),
                    col=int(cols[i]),
                    rotation=int(self.rng.integers(NUM_ROTATIONS)),
                    surface_height=float(heightmaps.depth[rows[i], cols[i]]),
                    spec=heightmaps.spec,
                )
            )
        return _ranked(actions, time.perf_counter() - t0)


class HeuristicAgent:
    """Grasp the highest object across its local principal axis, on faces that hold.

    Objects are the connected regions of the depth heightmap above the table; each region's top surface
    (pixels within ``top_band`` of its highest point) gives the grasp point (its centroid) and, by PCA,
    its long axis. The jaws close across that axis, at the nearest of the network's rotations, unless
    the faces they would meet there slope away (a prism's roof, from which it slides out of the jaws)
    and those at right angles, within the jaws' reach, stand (its end faces). Regions are ranked
    highest first: the top of a pile is the least obstructed.
    """

    name = "heuristic"
    spec: HeightmapSpec | None = None  # any grid

    def __init__(self, *, top_band: float = 0.015, min_pixels: int = 12) -> None:
        self.top_band = top_band
        self.min_pixels = min_pixels

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        """Up to ``top_k`` grasps, one per object region, highest first."""
        t0 = time.perf_counter()
        heightmaps = observation.heightmaps
        depth = heightmaps.depth
        mask = (depth > OBJECT_HEIGHT).astype(np.uint8)
        count, labels = cv2.connectedComponents(mask, connectivity=8)
        candidates: list[tuple[float, Action]] = []
        for label in range(1, count):
            region = labels == label
            if region.sum() < self.min_pixels:
                continue
            peak = float(depth[region].max())
            top = region & (depth >= peak - self.top_band)
            rows, cols = np.nonzero(top)
            row, col = round(float(rows.mean())), round(float(cols.mean()))
            if not top[row, col]:  # a concave top: use its highest pixel instead of the centroid
                i = int(np.argmax(depth[rows, cols]))
                row, col = int(rows[i]), int(cols[i])
            rotation = _held_rotation(
                depth, region, row, col, _closing_rotation(rows, cols), spec=heightmaps.spec
            )
            action = make_action(
                Primitive.GRASP,
                row=row,
                col=col,
                rotation=rotation,
                surface_height=float(depth[row, col]),
                spec=heightmaps.spec,
                score=peak,
            )
            candidates.append((peak, action))
        candidates.sort(key=lambda c: -c[0])
        return _ranked([a for _, a in candidates[:top_k]], time.perf_counter() - t0)


def _closing_rotation(rows: np.ndarray, cols: np.ndarray) -> int:
    """Rotation index whose yaw closes the jaws across the principal axis of the pixels."""
    if len(rows) < 3:
        return 0
    # Columns are base x, rows base y: the covariance is that of (x, y).
    cov = np.cov(np.stack([cols.astype(float), rows.astype(float)]))
    _, eigvecs = np.linalg.eigh(cov)
    minor = eigvecs[:, 0]  # smallest spread: the object's narrow direction
    yaw = math.atan2(minor[1], minor[0])
    step = 2 * math.pi / NUM_ROTATIONS
    return round(yaw / step) % (NUM_ROTATIONS // 2)


def _held_rotation(
    depth: np.ndarray, region: np.ndarray, row: int, col: int, rotation: int, *, spec: HeightmapSpec
) -> int:
    """``rotation``, or the one at right angles where the jaws would meet faces that slope away at
    ``rotation`` and faces that stand about as high as the grasp point there (see :func:`_face_height`);
    where either side lies beyond the jaws' reach (a wide object, or touching ones), ``rotation``."""
    across = (rotation + NUM_ROTATIONS // 4) % (NUM_ROTATIONS // 2)
    here = _face_height(depth, region, row, col, rotation, spec=spec)
    there = _face_height(depth, region, row, col, across, spec=spec)
    if here is None or there is None:
        return rotation
    peak = float(depth[row, col])
    return across if here < SLOPED_FACE * peak and there >= STANDING_FACE * peak else rotation


def _face_height(
    depth: np.ndarray, region: np.ndarray, row: int, col: int, rotation: int, *, spec: HeightmapSpec
) -> float | None:
    """How high the faces stand where jaws closing at ``rotation`` through (row, col) meet the region:
    the lower side's highest heightmap value within :data:`FACE_BAND` inside its edge (m), or None if
    an edge lies beyond the open jaws' reach."""
    yaw = rotation * 2 * math.pi / NUM_ROTATIONS
    step_col, step_row = math.cos(yaw), math.sin(yaw)  # columns are base x, rows base y
    reach = int(MAX_JAW_WIDTH / 2 / spec.resolution)
    band = max(1, round(FACE_BAND / spec.resolution))
    heights = []
    for sign in (1, -1):
        line = []
        for k in range(reach + 1):
            r, c = round(row + sign * k * step_row), round(col + sign * k * step_col)
            if not (0 <= r < region.shape[0] and 0 <= c < region.shape[1]) or not region[r, c]:
                break
            line.append(float(depth[r, c]))
        else:
            return None
        heights.append(max(line[-band:]))
    return min(heights)


def _ranked(actions: list[Action], elapsed: float) -> RankedActions:
    """A scripted agent's answer: its ranking time is its inference time (the pick loop's ``inference``)."""
    return RankedActions(actions, elapsed, {"inference": elapsed})
