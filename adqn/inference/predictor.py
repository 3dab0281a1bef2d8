"""The one predictor: RGB-D frames -> heightmaps -> rotated batch -> Q maps -> ranked actions with poses.

``Predictor`` runs an exported ONNX model on an inference backend (onnxruntime, OpenVINO, int8; see
:mod:`adqn.inference.backends`); ``TorchPredictor`` runs a torch network in
eager mode. They share everything but the forward pass, so evaluation, the server, the pick loop and
the benchmarks all see the same pipeline.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from adqn.actions import Action, Primitive
from adqn.cpu import CpuInfo
from adqn.inference.backends import Backend, OrtBackend, check_interface, make_backend, variant_path
from adqn.inference.model_card import ModelCard, load_model_card, sha256_of
from adqn.model.checkpoint import load_checkpoint as read_checkpoint
from adqn.model.config import ModelConfig, Rotate
from adqn.model.network import build_network
from adqn.model.qmaps import QMaps, compute_q_maps
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps, make_heightmaps
from adqn.policy import rank_actions
from hardware.types import RGBDFrame

PrimitiveLike = Primitive | str


class EmptyWorkspaceError(ValueError):
    """No observed point falls inside the heightmap's workspace."""


class ModelMismatchError(ValueError):
    """A model, its card or its inputs do not fit together."""


@dataclass
class Prediction:
    """What one prediction produced.

    Attributes:
        actions: ranked best first.
        shift_q: [R, H, W] unrotated shift Q maps.
        grasp_q: [R, H, W] unrotated grasp Q maps.
        heightmaps: the heightmaps the maps were computed on.
        timings: seconds spent in decode (0 unless the caller decoded), heightmap, inference, ranking.
    """

    actions: list[Action]
    shift_q: NDArray[np.float32]
    grasp_q: NDArray[np.float32]
    heightmaps: Heightmaps
    timings: dict[str, float] = field(default_factory=dict)


class BasePredictor(ABC):
    """The shared pipeline; subclasses provide only the forward pass."""

    def __init__(
        self, spec: HeightmapSpec, *, num_rotations: int, padded_size: int, rotate: Rotate = "input"
    ) -> None:
        rows, cols = spec.shape
        if padded_size < max(rows, cols):
            raise ModelMismatchError(
                f"the model's padded input ({padded_size}) is smaller than the {rows} x {cols} heightmap"
            )
        self._spec = spec
        self.num_rotations = num_rotations
        self.padded_size = padded_size
        self.rotate: Rotate = rotate

    @property
    def spec(self) -> HeightmapSpec:
        """The heightmap grid the model was trained on; every input must use it."""
        return self._spec

    def place(self, spec: HeightmapSpec) -> None:
        """Serve over a cell's own workspace (bounds, table height) on the grid the model was trained on.

        The network sees heights above the table on a grid of cells; where that grid lies in the base
        frame is the cell's, so only its size and resolution must match. Call before serving.

        Raises:
            ModelMismatchError: if ``spec`` has another size or resolution than the trained grid.
        """
        trained = self._spec
        if spec.shape != trained.shape or not np.isclose(spec.resolution, trained.resolution):
            raise ModelMismatchError(
                f"a {spec.height} x {spec.width} grid at {spec.resolution * 1000:g} mm is not the trained "
                f"{trained.height} x {trained.width} at {trained.resolution * 1000:g} mm"
            )
        self._spec = spec

    def predict(
        self,
        frames: Sequence[RGBDFrame],
        *,
        top_k: int = 10,
        primitives: Sequence[PrimitiveLike] = ("shift", "grasp"),
        min_score: float | None = None,
    ) -> Prediction:
        """Ranked actions for the scene seen by one or more RGB-D frames.

        Args:
            frames: captures with their camera poses in the base frame.
            top_k: number of actions to return.
            primitives: which primitives may be chosen.
            min_score: drop actions whose Q value is below this.

        Returns:
            The prediction (actions, Q maps, heightmaps, timings).

        Raises:
            EmptyWorkspaceError: if no frame observed any point inside the workspace.
            ValueError: if ``top_k`` or ``primitives`` are invalid.
        """
        _check_options(top_k, primitives)
        start = time.perf_counter()
        heightmaps = make_heightmaps(frames, self._spec)
        heightmap_s = time.perf_counter() - start
        if not heightmaps.valid.any():
            s = self._spec
            raise EmptyWorkspaceError(
                f"none of the {len(frames)} view(s) sees a point inside the workspace "
                f"x [{s.x_min}, {s.x_max}], "
                f"y [{s.y_min}, {s.y_max}], z [{s.table_height}, {s.table_height + s.max_height}] m: check "
                "T_base_cam (base frame, metres), the depth scale and that the camera looks at the table"
            )
        prediction = self.predict_heightmaps(
            heightmaps, top_k=top_k, primitives=primitives, min_score=min_score
        )
        prediction.timings["heightmap"] = heightmap_s
        return prediction

    def predict_heightmaps(
        self,
        heightmaps: Heightmaps,
        *,
        top_k: int = 10,
        primitives: Sequence[PrimitiveLike] = ("shift", "grasp"),
        min_score: float | None = None,
    ) -> Prediction:
        """Ranked actions for ready-made heightmaps (simulation, replays); see :meth:`predict`.

        Raises:
            ModelMismatchError: if the heightmaps use another grid than the model.
        """
        _check_options(top_k, primitives)
        start = time.perf_counter()
        q = self.q_maps(heightmaps)
        ranked = time.perf_counter()
        actions = self.rank(q, heightmaps, top_k=top_k, primitives=primitives, min_score=min_score)
        timings = {
            "decode": 0.0,
            "heightmap": 0.0,
            "inference": ranked - start,
            "ranking": time.perf_counter() - ranked,
        }
        return Prediction(actions, q.shift_q, q.grasp_q, heightmaps, timings)

    def q_maps(self, heightmaps: Heightmaps) -> QMaps:
        """Unrotated shift and grasp Q maps of every rotation for these heightmaps.

        Raises:
            ModelMismatchError: if the heightmaps use another grid than the model.
        """
        if heightmaps.spec != self._spec:
            raise ModelMismatchError(
                f"the heightmaps use the grid {heightmaps.spec.model_dump()} but the model was trained on "
                f"{self._spec.model_dump()}: build heightmaps with Predictor.spec"
            )
        return compute_q_maps(
            self._forward,
            heightmaps,
            num_rotations=self.num_rotations,
            padded_size=self.padded_size,
            rotate=self.rotate,
        )

    def rank(
        self,
        q: QMaps,
        heightmaps: Heightmaps,
        *,
        top_k: int = 10,
        primitives: Sequence[PrimitiveLike] = ("shift", "grasp"),
        min_score: float | None = None,
    ) -> list[Action]:
        """Ranked actions (best first, with NMS) from Q maps already computed for ``heightmaps``."""
        return rank_actions(
            q.shift_q,
            q.grasp_q,
            heightmaps.depth,
            self._spec,
            top_k=top_k,
            primitives=_primitives(primitives),
            min_score=min_score,
        )

    def warm_up(self, runs: int = 1) -> None:
        """Run the whole pipeline on a bare table so first requests do not pay for lazy initialisation."""
        rows, cols = self._spec.shape
        table = Heightmaps(
            color=np.full((rows, cols, 3), 128, dtype=np.uint8),
            valid=np.ones((rows, cols), dtype=bool),
            depth=np.zeros((rows, cols), dtype=np.float32),
            spec=self._spec,
        )
        for _ in range(runs):
            self.predict_heightmaps(table, top_k=1)

    @abstractmethod
    def _forward(self, color: torch.Tensor, depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(shift_q, grasp_q) [R, 1, S, S] for the rotated batch color [R, 4, S, S], depth [R, 1, S, S]."""


class Predictor(BasePredictor):
    """Runs an exported ONNX model (with its model card beside it) on one inference backend.

    The backend (:mod:`adqn.inference.backends`) runs only the graph; heightmaps, rotation and ranking are
    the shared pipeline. Thread-safe: every backend may be called from several threads.
    """

    def __init__(
        self,
        model_path: Path | str,
        *,
        threads: int | None = None,
        backend: str = "ort",
        cpu: CpuInfo | None = None,
    ) -> None:
        """Load a model (the variant the backend reads, see ``variant_path``) and check it against its card.

        Args:
            model_path: the .onnx file; its card (same name, .json) must lie beside it. For the ``int8``
                backend, its int8 variant NAME-int8.onnx is loaded instead.
            threads: intra-op threads of the backend (None: the runtime's default, all cores).
            backend: ``ort``, ``cuda``, ``openvino`` or ``int8``.
            cpu: the CPU whose features choose fast paths (None: this machine's).

        Raises:
            FileNotFoundError: if the model or its card is missing.
            ModelMismatchError: if the file's sha256 or its input shapes disagree with the card.
            BackendUnavailableError: if the backend cannot run here (names the extra to install).
        """
        path = variant_path(Path(model_path), backend)
        if not path.is_file():
            how = "`adqn export --precision int8`" if backend == "int8" else "`adqn export`"
            raise FileNotFoundError(f"no ONNX model at {path}: export one with {how}")
        self.path = path
        self.card: ModelCard = load_model_card(path)
        self.sha256 = sha256_of(path)
        if self.sha256 != self.card.onnx_sha256:
            raise ModelMismatchError(
                f"{path} has sha256 {self.sha256} but its card says {self.card.onnx_sha256}: the model was "
                "changed after export; export it again"
            )
        self.backend: Backend = make_backend(backend, path, threads=threads, cpu=cpu)
        super().__init__(
            self.card.heightmap_spec,
            num_rotations=self.card.num_rotations,
            padded_size=self.card.padded_size,
            rotate=self.card.rotate,
        )
        problem = check_interface(self.backend, self.padded_size)
        if problem is not None:
            raise ModelMismatchError(problem)

    @property
    def model_id(self) -> str:
        """Name and short sha of the model."""
        return self.card.model_id

    @property
    def backend_name(self) -> str:
        """The backend running the graph: ort, cuda, openvino or int8."""
        return self.backend.name

    @property
    def providers(self) -> list[str]:
        """The onnxruntime execution providers the session runs on (empty for other runtimes)."""
        return self.backend.providers if isinstance(self.backend, OrtBackend) else []

    def _forward(self, color: torch.Tensor, depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        shift, grasp = self.backend.run(color.numpy(), depth.numpy())
        return torch.from_numpy(shift), torch.from_numpy(grasp)


@dataclass(frozen=True)
class Checkpoint:
    """A training checkpoint: the network with its weights and the metadata saved beside them."""

    network: torch.nn.Module
    config: ModelConfig
    spec: HeightmapSpec
    path: Path
    meta: dict[str, Any]


def resolve_checkpoint(path: Path | str) -> Path:
    """The checkpoint file named by ``path``: a .pt file, or a run directory's checkpoints/latest.pt.

    Raises:
        FileNotFoundError: if neither exists.
    """
    path = Path(path)
    if path.is_dir():
        latest = path / "checkpoints" / "latest.pt"
        if not latest.is_file():
            raise FileNotFoundError(
                f"{path} is a directory without checkpoints/latest.pt: is it a run directory?"
            )
        return latest
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}: give a .pt file or a run directory")
    return path


def load_checkpoint(path: Path | str) -> Checkpoint:
    """Load a checkpoint written by the trainer (a .pt file or a run directory), network in eval mode.

    Checkpoints carry the full training state (pickled), so only load files of runs you trust.

    Raises:
        FileNotFoundError: if there is no checkpoint there.
        ValueError: if the file lacks the model state, the model config or the heightmap spec.
    """
    file = resolve_checkpoint(path)
    data = read_checkpoint(file)
    missing = [key for key in ("model_state", "model_config", "heightmap_spec") if key not in data]
    if missing:
        raise ValueError(f"{file} is not a training checkpoint: it lacks {', '.join(missing)}")
    config = ModelConfig.model_validate(data["model_config"])
    network = build_network(config)
    network.load_state_dict(data["model_state"])
    network.eval()
    meta = {k: v for k, v in data.items() if k not in ("model_state", "model_config", "heightmap_spec")}
    spec = HeightmapSpec.model_validate(data["heightmap_spec"])
    return Checkpoint(network=network, config=config, spec=spec, path=file, meta=meta)


class TorchPredictor(BasePredictor):
    """Runs a torch network in eager mode: the benchmarks' baseline, and the policy of checkpoints."""

    def __init__(self, network: torch.nn.Module, spec: HeightmapSpec, *, config: ModelConfig) -> None:
        """Wrap a network built from ``config`` for heightmaps on ``spec`` (puts it in eval mode)."""
        super().__init__(
            spec, num_rotations=config.num_rotations, padded_size=config.input_size, rotate=config.rotate
        )
        self.network = network.eval()
        self.config = config

    @classmethod
    def from_checkpoint(cls, path: Path | str) -> TorchPredictor:
        """The predictor of a checkpoint file or run directory."""
        checkpoint = load_checkpoint(path)
        return cls(checkpoint.network, checkpoint.spec, config=checkpoint.config)

    def _forward(self, color: torch.Tensor, depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.inference_mode():
            shift, grasp = self.network(color, depth)
        return shift, grasp


def _check_options(top_k: int, primitives: Sequence[PrimitiveLike]) -> None:
    if top_k < 1:
        raise ValueError(f"top_k must be at least 1, got {top_k}")
    _primitives(primitives)


def _primitives(primitives: Sequence[PrimitiveLike]) -> tuple[Primitive, ...]:
    if isinstance(primitives, str) or len(primitives) == 0:
        raise ValueError(f"primitives must be a non-empty list of 'shift'/'grasp', got {primitives!r}")
    try:
        return tuple(dict.fromkeys(Primitive(p) for p in primitives))
    except ValueError as error:
        raise ValueError(f"unknown primitive in {list(primitives)}: use 'shift' and/or 'grasp'") from error
