"""A learned model as an agent, in process: an ONNX model in onnxruntime or a training checkpoint in torch.

Both go through the one predictor (:mod:`adqn.inference.predictor`), imported only when a model is loaded,
so the scripted agents work where torch or onnxruntime are missing.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from adqn.actions import trained_primitives
from adqn.agents.base import Observation, RankedActions
from adqn.perception.grid import HeightmapSpec

if TYPE_CHECKING:
    from adqn.inference.predictor import BasePredictor


class PredictorAgent:
    """A learned model as an Agent: greedy (epsilon 0) ranked actions from the one predictor.

    Args:
        predictor: an ONNX ``Predictor`` or a ``TorchPredictor``.
        name: the agent's name in reports.
        primitives: primitives the method may choose (("grasp",) for grasping-only).
        random_primitive: draw the primitive at random each step, as the DQN baseline does; the pixel and
            the rotation stay greedy.
        seed: seed of that draw.
        min_score: drop actions whose Q value is below this.
    """

    def __init__(
        self,
        predictor: BasePredictor,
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
        """The heightmap grid the model expects: observations must be fused on it."""
        return self.predictor.spec

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        """The predictor's ranked actions; ``inference_time`` is the measured wall time of the prediction,
        ``timings`` the predictor's own breakdown."""
        primitives = self.primitives
        if self.random_primitive:
            primitives = (str(self.rng.choice(list(self.primitives))),)
        t0 = time.perf_counter()
        prediction = self.predictor.predict_heightmaps(
            observation.heightmaps, top_k=top_k, primitives=primitives, min_score=self.min_score
        )
        elapsed = time.perf_counter() - t0
        from adqn.model.qmaps import QMaps  # the predictor has imported it (and torch) already

        q_maps = QMaps(shift_q=prediction.shift_q, grasp_q=prediction.grasp_q)
        return RankedActions(list(prediction.actions), elapsed, dict(prediction.timings), q_maps)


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


def load_predictor(path: Path, *, threads: int | None = None) -> BasePredictor:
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
    predictor: BasePredictor, *, name: str, trained_method: str, seed: int = 0
) -> PredictorAgent:
    """The agent of a trained method: grasping-only never shifts, DQN draws its primitive at random."""
    return PredictorAgent(
        predictor,
        name=name,
        primitives=trained_primitives(trained_method),
        random_primitive=trained_method == "dqn",
        seed=seed,
    )


def _predictor_module() -> Any:
    try:
        import adqn.inference.predictor as predictor_module
    except ImportError as err:
        raise PredictorUnavailableError(
            f"learned models run through adqn.inference.predictor, which cannot be imported: {err}"
        ) from err
    return predictor_module
