"""Agents: anything that looks at heightmaps and proposes ranked actions.

The learned policy (through the one Predictor), and two scripted baselines that need no training, share
one ``act()`` so that one loop serves evaluation, the pick loop, demos and tests.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from adqn.actions import NUM_ROTATIONS, Action, Primitive, make_action
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps

OBJECT_HEIGHT = 0.01  # m above the table: a pixel higher than this shows an object


@dataclass
class Decision:
    """Ranked actions (best first) and how long deciding took."""

    actions: list[Action]
    inference_time: float
    extras: dict[str, object] = field(default_factory=dict)


class Agent(Protocol):
    """Proposes actions for an observation."""

    name: str

    def act(self, heightmaps: Heightmaps, *, top_k: int = 10) -> Decision: ...


class RandomAgent:
    """Grasps (and optionally shifts) at random object pixels and yaws: the floor any method must beat."""

    name = "random"

    def __init__(self, *, seed: int = 0, shift_probability: float = 0.0) -> None:
        self.rng = np.random.default_rng(seed)
        self.shift_probability = shift_probability

    def act(self, heightmaps: Heightmaps, *, top_k: int = 10) -> Decision:
        """``top_k`` random actions on pixels that show an object (anywhere when none does)."""
        t0 = time.perf_counter()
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
        return Decision(actions, time.perf_counter() - t0)


class HeuristicAgent:
    """Grasp the highest object across its local principal axis.

    Objects are the connected regions of the depth heightmap above the table; each region's top surface
    (pixels within ``top_band`` of its highest point) gives the grasp point (its centroid) and, by PCA,
    its long axis. The jaws close across that axis, at the nearest of the network's rotations. Regions
    are ranked highest first: the top of a pile is the least obstructed.
    """

    name = "heuristic"

    def __init__(self, *, top_band: float = 0.015, min_pixels: int = 12) -> None:
        self.top_band = top_band
        self.min_pixels = min_pixels

    def act(self, heightmaps: Heightmaps, *, top_k: int = 10) -> Decision:
        """Up to ``top_k`` grasps, one per object region, highest first."""
        t0 = time.perf_counter()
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
            rotation = _closing_rotation(rows, cols)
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
        return Decision([a for _, a in candidates[:top_k]], time.perf_counter() - t0)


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


class HeightmapPredictor(Protocol):
    """What :class:`PredictorAgent` needs of a predictor (``adqn.inference.predictor``'s classes)."""

    @property
    def spec(self) -> HeightmapSpec: ...

    def predict_heightmaps(
        self,
        heightmaps: Heightmaps,
        *,
        top_k: int = 10,
        primitives: Sequence[str] = ("shift", "grasp"),
        min_score: float | None = None,
    ) -> Any: ...


class PredictorAgent:
    """A learned model as an Agent: greedy (epsilon 0) ranked actions from the one predictor.

    Args:
        predictor: an ONNX ``Predictor`` or a ``TorchPredictor``.
        name: the method's name in reports.
        primitives: primitives the method may choose (("grasp",) for grasping-only).
        random_primitive: draw the primitive at random each step, as the DQN baseline does; the pixel and
            the rotation stay greedy.
        seed: seed of that draw.
        min_score: drop actions whose Q value is below this.
    """

    def __init__(
        self,
        predictor: HeightmapPredictor,
        *,
        name: str = "model",
        primitives: Sequence[str] = ("shift", "grasp"),
        random_primitive: bool = False,
        seed: int = 0,
        min_score: float | None = None,
    ) -> None:
        if not primitives:
            raise ValueError("a PredictorAgent needs at least one primitive")
        self.predictor = predictor
        self.name = name
        self.primitives = tuple(primitives)
        self.random_primitive = random_primitive
        self.min_score = min_score
        self.rng = np.random.default_rng(seed)

    @property
    def spec(self) -> HeightmapSpec:
        """The heightmap grid the model expects."""
        return self.predictor.spec

    def act(self, heightmaps: Heightmaps, *, top_k: int = 10) -> Decision:
        """The predictor's ranked actions; ``inference_time`` is the measured wall time of the prediction."""
        primitives = self.primitives
        if self.random_primitive:
            primitives = (str(self.rng.choice(list(self.primitives))),)
        t0 = time.perf_counter()
        prediction = self.predictor.predict_heightmaps(
            heightmaps, top_k=top_k, primitives=primitives, min_score=self.min_score
        )
        elapsed = time.perf_counter() - t0
        return Decision(list(prediction.actions), elapsed, extras={"timings": dict(prediction.timings)})


class PredictorUnavailableError(RuntimeError):
    """The predictor module cannot be imported, so learned models cannot be run."""


@dataclass(frozen=True)
class ModelInfo:
    """What a model file says about itself before it is run."""

    spec: HeightmapSpec  # the heightmap grid it was trained on
    method: str  # the training method: adqn, vpg, grasp-only or dqn


def describe_model(path: Path) -> ModelInfo:
    """The grid and training method of an ONNX model (from its card) or a training checkpoint.

    Raises:
        FileNotFoundError: if the model, its card or the checkpoint is missing.
        ValueError: if the card or the checkpoint is malformed.
        PredictorUnavailableError: for a checkpoint, if the predictor module cannot be imported.
    """
    if path.suffix == ".onnx":
        from adqn.inference.model_card import load_model_card

        if not path.is_file():
            raise FileNotFoundError(f"no ONNX model at {path}")
        card = load_model_card(path)
        return ModelInfo(spec=card.heightmap_spec, method=card.method)
    predictor_module = _predictor_module()
    checkpoint = predictor_module.load_checkpoint(path)
    return ModelInfo(spec=checkpoint.spec, method=str(checkpoint.meta.get("method", "adqn")))


def load_predictor(path: Path, *, threads: int | None = None) -> HeightmapPredictor:
    """The one predictor for a model file: onnxruntime for ``.onnx``, torch for a checkpoint or run folder.

    Raises:
        PredictorUnavailableError: if the predictor module cannot be imported.
        FileNotFoundError, ValueError: from the predictor, for a missing or mismatched model.
    """
    predictor_module = _predictor_module()
    if path.suffix == ".onnx":
        return predictor_module.Predictor(path, threads=threads)  # type: ignore[no-any-return]
    if threads is not None:
        import torch

        torch.set_num_threads(threads)
    return predictor_module.TorchPredictor.from_checkpoint(path)  # type: ignore[no-any-return]


def make_model_agent(
    predictor: HeightmapPredictor, *, name: str, trained_method: str, seed: int = 0
) -> PredictorAgent:
    """The agent of a trained method: grasping-only never shifts, DQN draws its primitive at random."""
    primitives = ("grasp",) if trained_method == "grasp-only" else ("shift", "grasp")
    return PredictorAgent(
        predictor, name=name, primitives=primitives, random_primitive=trained_method == "dqn", seed=seed
    )


def _predictor_module() -> Any:
    try:
        import adqn.inference.predictor as predictor_module
    except ImportError as err:
        raise PredictorUnavailableError(
            f"learned models run through adqn.inference.predictor, which cannot be imported: {err}"
        ) from err
    return predictor_module
