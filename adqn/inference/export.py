"""``adqn export``: a training checkpoint -> ONNX model + model card, verified against torch before it ships.

The export checks itself: on simulated states the ONNX Q maps must match the torch network's within
``tolerance`` (max abs) and pick the same best action, or the files are removed and export fails.
"""

from __future__ import annotations

import datetime
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch

from adqn.inference.model_card import ExportCheck, ModelCard, TensorInfo, card_path, sha256_of
from adqn.inference.predictor import BasePredictor, Checkpoint, Predictor, TorchPredictor, load_checkpoint
from adqn.model.network import INPUT_NAMES, OUTPUT_NAMES
from adqn.model.qmaps import input_rotations
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps, input_normalization

OPSET = 17
TOLERANCE = 1e-4
CHANNELS = {"color": ["red", "green", "blue", "valid"], "depth": ["height_above_table"]}


class ExportVerificationError(RuntimeError):
    """The exported ONNX model does not reproduce the torch network."""


def export_checkpoint(
    checkpoint_path: Path | str,
    out_path: Path | str,
    *,
    verify_states: int = 50,
    states: Sequence[Heightmaps] | None = None,
    evaluation: dict[str, Any] | None = None,
    tolerance: float = TOLERANCE,
) -> ModelCard:
    """Export a checkpoint (a .pt file or a run directory) to ONNX with its model card beside it.

    Args:
        checkpoint_path: the trainer's checkpoint, or a run directory (uses checkpoints/latest.pt).
        out_path: where to write the .onnx; the card goes to the same name with .json.
        verify_states: how many synthetic states to verify on when ``states`` is not given.
        states: the heightmaps to verify on (e.g. rendered simulation states); overrides verify_states.
        evaluation: evaluation results to record in the card (else the checkpoint's, if it has any).
        tolerance: largest allowed |ONNX - torch| over the Q maps.

    Returns:
        The model card, as written.

    Raises:
        FileNotFoundError: if the checkpoint does not exist.
        ExportVerificationError: if the ONNX model disagrees with torch (no files are left behind).
    """
    out = Path(out_path)
    if out.suffix != ".onnx":
        raise ValueError(f"the output must be a .onnx file, got {out}")
    checkpoint = load_checkpoint(checkpoint_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    _write_onnx(checkpoint, out)
    card = _card(checkpoint, out, evaluation=evaluation)
    card.save(card_path(out))
    try:
        check_states = (
            list(states) if states is not None else synthetic_states(checkpoint.spec, verify_states)
        )
        check = verify_export(
            Predictor(out, threads=1),
            TorchPredictor(checkpoint.network, checkpoint.spec, config=checkpoint.config),
            check_states,
            tolerance=tolerance,
        )
    except BaseException:
        # A model that failed its check must not be picked up by a server or the pick loop.
        out.unlink(missing_ok=True)
        card_path(out).unlink(missing_ok=True)
        raise
    card = card.model_copy(update={"export_check": check})
    card.save(card_path(out))
    return card


def verify_export(
    onnx_predictor: BasePredictor,
    torch_predictor: BasePredictor,
    states: Sequence[Heightmaps],
    *,
    tolerance: float,
) -> ExportCheck:
    """Compare two predictors' Q maps and best actions on ``states``.

    Raises:
        ExportVerificationError: naming the first state that differs, and how.
    """
    if len(states) == 0:
        raise ValueError("export verification needs at least one state")
    worst = 0.0
    for index, heightmaps in enumerate(states):
        onnx_q, torch_q = onnx_predictor.q_maps(heightmaps), torch_predictor.q_maps(heightmaps)
        diff = max(
            float(np.abs(onnx_q.shift_q - torch_q.shift_q).max()),
            float(np.abs(onnx_q.grasp_q - torch_q.grasp_q).max()),
        )
        worst = max(worst, diff)
        if not diff <= tolerance:
            raise ExportVerificationError(
                f"state {index}: ONNX and torch Q maps differ by {diff:.3g} (max abs), "
                f"more than {tolerance:g}"
            )
        best_onnx = onnx_predictor.rank(onnx_q, heightmaps, top_k=1)
        best_torch = torch_predictor.rank(torch_q, heightmaps, top_k=1)
        key_onnx = [(a.primitive, a.rotation, a.row, a.col) for a in best_onnx]
        key_torch = [(a.primitive, a.rotation, a.row, a.col) for a in best_torch]
        if key_onnx != key_torch:
            raise ExportVerificationError(
                f"state {index}: the best action differs: ONNX {key_onnx} vs torch {key_torch}"
            )
    return ExportCheck(states=len(states), max_abs_diff=worst, tolerance=tolerance, top1_agreement=1.0)


def synthetic_states(spec: HeightmapSpec, count: int, *, seed: int = 0) -> list[Heightmaps]:
    """Deterministic cluttered scenes: 1-8 boxes of random size, yaw, height and colour on a flat table.

    Args:
        spec: the heightmap grid.
        count: number of states.
        seed: random seed; the same seed gives the same states.

    Returns:
        ``count`` fully observed heightmaps.
    """
    rng = np.random.default_rng(seed)
    rows, cols = spec.shape
    centre_y, centre_x = np.meshgrid(
        (np.arange(rows) + 0.5) * spec.resolution, (np.arange(cols) + 0.5) * spec.resolution, indexing="ij"
    )
    span = min(rows, cols) * spec.resolution
    states = []
    for _ in range(count):
        depth = np.zeros((rows, cols), dtype=np.float32)
        color = np.empty((rows, cols, 3), dtype=np.uint8)
        color[:] = rng.integers(90, 150, size=3, dtype=np.uint8)
        for _box in range(int(rng.integers(1, 9))):
            half = rng.uniform(0.05, 0.2, size=2) * span
            x0, y0 = rng.uniform(0.1, 0.9, size=2) * np.array([cols, rows]) * spec.resolution
            yaw = rng.uniform(0.0, math.pi)
            c, s = math.cos(yaw), math.sin(yaw)
            u = (centre_x - x0) * c + (centre_y - y0) * s
            v = -(centre_x - x0) * s + (centre_y - y0) * c
            inside = (np.abs(u) <= half[0]) & (np.abs(v) <= half[1])
            height = np.float32(rng.uniform(0.01, min(0.12, spec.max_height)))
            higher = inside & (height > depth)
            depth[higher] = height
            color[higher] = rng.integers(0, 256, size=3, dtype=np.uint8)
        valid = np.ones((rows, cols), dtype=bool)
        states.append(Heightmaps(color=color, valid=valid, depth=depth, spec=spec))
    return states


def _write_onnx(checkpoint: Checkpoint, out: Path) -> None:
    config = checkpoint.config
    size = config.input_size
    batch = len(input_rotations(config.rotate, config.num_rotations))
    color = torch.zeros(batch, 4, size, size)
    depth = torch.zeros(batch, 1, size, size)
    dynamic = {name: {0: "rotations"} for name in (*INPUT_NAMES, *OUTPUT_NAMES)}
    with warnings.catch_warnings():
        # The TorchScript exporter is deprecated in favour of torch.export, but it exports this network
        # about ten times faster and to the same graph; the verification below checks the result.
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            checkpoint.network,
            (color, depth),
            str(out),
            input_names=list(INPUT_NAMES),
            output_names=list(OUTPUT_NAMES),
            dynamic_axes=dynamic,
            opset_version=OPSET,
            dynamo=False,
        )
    onnx.checker.check_model(str(out))


def _card(checkpoint: Checkpoint, out: Path, *, evaluation: dict[str, Any] | None) -> ModelCard:
    config = checkpoint.config
    meta = checkpoint.meta
    size = config.input_size
    # A network that rotates its features takes rotation 0 alone and still answers every rotation.
    batch: int | str = 1 if config.rotate == "features" else "rotations"
    inputs = [
        TensorInfo(name=INPUT_NAMES[0], shape=[batch, 4, size, size]),
        TensorInfo(name=INPUT_NAMES[1], shape=[batch, 1, size, size]),
    ]
    outputs = [TensorInfo(name=name, shape=["rotations", 1, size, size]) for name in OUTPUT_NAMES]
    actions = meta.get("actions")
    return ModelCard(
        name=out.stem,
        architecture=config.model_dump(),
        preset=str(meta.get("preset", "custom")),
        method=str(meta.get("method", "adqn")),
        heightmap_spec=checkpoint.spec,
        channels=CHANNELS,
        normalization=input_normalization(),
        num_rotations=config.num_rotations,
        padded_size=size,
        inputs=inputs,
        outputs=outputs,
        opset=OPSET,
        onnx_file=out.name,
        onnx_sha256=sha256_of(out),
        run=_optional_str(meta.get("run")),
        train_command=_optional_str(meta.get("train_command")),
        commit=_optional_str(meta.get("commit")),
        actions=None if actions is None else int(actions),
        evaluation=evaluation if evaluation is not None else meta.get("evaluation"),
        exported_at=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    )


def _optional_str(value: object) -> str | None:
    return None if value is None else str(value)
