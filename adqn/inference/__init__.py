"""Inference: the one predictor (frames -> heightmaps -> Q maps -> ranked actions) and ONNX export."""

from adqn.inference.export import ExportVerificationError, export_checkpoint, synthetic_states, verify_export
from adqn.inference.model_card import ExportCheck, ModelCard, TensorInfo, load_model_card
from adqn.inference.predictor import (
    BasePredictor,
    Checkpoint,
    EmptyWorkspaceError,
    ModelMismatchError,
    Prediction,
    Predictor,
    QMaps,
    TorchPredictor,
    load_checkpoint,
    resolve_checkpoint,
)

__all__ = [
    "BasePredictor",
    "Checkpoint",
    "EmptyWorkspaceError",
    "ExportCheck",
    "ExportVerificationError",
    "ModelCard",
    "ModelMismatchError",
    "Prediction",
    "Predictor",
    "QMaps",
    "TensorInfo",
    "TorchPredictor",
    "export_checkpoint",
    "load_checkpoint",
    "load_model_card",
    "resolve_checkpoint",
    "synthetic_states",
    "verify_export",
]
