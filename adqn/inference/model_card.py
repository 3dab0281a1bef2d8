"""The model card: the JSON document shipped beside every exported ONNX model.

It says what the model is (architecture, preset, method, training run), what it expects (heightmap
grid, channels, normalisation, rotations, tensor names and shapes) and what it is (the sha256 of the
.onnx), so a predictor can refuse a model that does not fit its inputs.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from adqn.model.config import Rotate
from adqn.perception.grid import HeightmapSpec

CARD_VERSION = 1


class TensorInfo(BaseModel):
    """One ONNX input or output; a string dimension is dynamic."""

    name: str
    shape: list[int | str]
    dtype: str = "float32"


class ExportCheck(BaseModel):
    """How the exported model compared with the torch network it came from."""

    states: int = Field(description="simulated states compared")
    max_abs_diff: float = Field(description="largest |ONNX - torch| over every Q map")
    tolerance: float
    top1_agreement: float = Field(description="fraction of states with the same best action")


class ParityReport(BaseModel):
    """How a variant (another precision or runtime) compares with the fp32 reference: the parity gate.

    A variant passes when its best action is the reference's on at least ``min_agreement`` of the
    observations and its best action's Q is within ``max_q_diff`` of the reference's on every one.
    """

    observations: int = Field(description="held-out observations compared")
    origin: str = Field(description="what the observations are (split, seeds)")
    reference: str = Field(description="what the variant was compared with")
    candidate: str = Field(description="the backend and file that ran the variant")
    top1_agreement: float = Field(description="fraction of observations with the same best action")
    max_top1_q_diff: float = Field(description="largest |Q(best, variant) - Q(best, reference)|")
    mean_top1_q_diff: float
    min_agreement: float
    max_q_diff: float
    passed: bool


class LiveCheck(BaseModel):
    """A few observations shipped beside a variant with the reference's answers, re-run at server start."""

    file: str = Field(description="the .npz beside the model (adqn.inference.observations format)")
    sha256: str
    observations: int


class ModelCard(BaseModel):
    """Everything a consumer of an exported model needs to know about it."""

    model_config = ConfigDict(extra="forbid", protected_namespaces=())

    card_version: int = CARD_VERSION
    name: str
    architecture: dict[str, Any] = Field(description="the ModelConfig the network was built from")
    preset: str
    method: str = Field(description="adqn, vpg, grasp-only or dqn")
    heightmap_spec: HeightmapSpec
    channels: dict[str, list[str]] = Field(description="channel meaning of each input")
    normalization: dict[str, Any] = Field(description="how heightmaps become network inputs")
    num_rotations: int
    padded_size: int = Field(description="side of the square input: the heightmap padded to its diagonal")
    inputs: list[TensorInfo]
    outputs: list[TensorInfo]
    opset: int
    onnx_file: str
    onnx_sha256: str
    run: str | None = None
    train_command: str | None = None
    commit: str | None = None
    actions: int | None = Field(None, description="actions the training run had executed at this checkpoint")
    evaluation: dict[str, Any] | None = Field(None, description="evaluation results, when known")
    export_check: ExportCheck | None = None
    precision: str = Field("fp32", description="fp32, fp16 (weights) or int8 (static QDQ)")
    source: str | None = Field(None, description="for a variant: the fp32 model it was made from (id)")
    calibration: str | None = Field(None, description="int8: the observations it was calibrated on")
    parity: ParityReport | None = Field(None, description="the parity gate, for variants")
    live_check: LiveCheck | None = None
    exported_at: str | None = None

    @property
    def rotate(self) -> Rotate:
        """Where the network rotates: "input" (16 rotated inputs) or "features" (rotation 0 as input)."""
        return "features" if self.architecture.get("rotate") == "features" else "input"

    @property
    def model_id(self) -> str:
        """Short id naming the model in logs and responses: the name and the first 12 hex of its sha."""
        return f"{self.name}@{self.onnx_sha256[:12]}"

    def save(self, path: Path) -> None:
        """Write the card as indented JSON."""
        path.write_text(self.model_dump_json(indent=2) + "\n")


class EvaluationMismatchError(ValueError):
    """An evaluation's results are not of the model file they would be recorded for."""


def card_evaluation(results: dict[str, Any], onnx_sha256: str) -> dict[str, Any]:
    """The part of an ``adqn eval`` results.json that belongs on a model's card.

    The model is found among the evaluated methods by its file's sha256, so a card can only record
    results measured on exactly its own file.

    Raises:
        EvaluationMismatchError: if no method of the evaluation was this file.
    """
    methods = [m for m in results.get("methods", []) if m.get("sha256") == onnx_sha256]
    if not methods:
        evaluated = ", ".join(
            f"{m.get('name')} ({str(m.get('sha256', 'no sha256'))[:12]})" for m in results.get("methods", [])
        )
        raise EvaluationMismatchError(
            f"the evaluation holds no results for this model file (sha256 {onnx_sha256[:12]}); it evaluated "
            f"{evaluated or 'nothing'}: run `adqn eval --model NAME=THIS.onnx` on the exported file"
        )
    name = methods[0]["name"]
    return {
        "command": results.get("command_line"),
        "runs_per_case": results.get("config", {}).get("runs"),
        "wall_time_s": results.get("wall_time_s"),
        "results": [row for row in results.get("results", []) if row.get("method") == name],
    }


def card_path(onnx_path: Path) -> Path:
    """Where the card of an ONNX model lives: beside it, with the suffix .json."""
    return onnx_path.with_suffix(".json")


def load_model_card(onnx_path: Path) -> ModelCard:
    """Read the card beside an ONNX model.

    Raises:
        FileNotFoundError: if there is no card beside the model.
        ValueError: if the card is not a valid model card.
    """
    path = card_path(onnx_path)
    if not path.is_file():
        raise FileNotFoundError(
            f"no model card {path} beside {onnx_path}: export models with `adqn export`, which writes both"
        )
    return ModelCard.model_validate_json(path.read_text())


def sha256_of(path: Path) -> str:
    """Hex sha256 of a file."""
    digest = hashlib.sha256()
    with path.open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
