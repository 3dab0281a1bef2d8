"""Inference: the one predictor (frames -> heightmaps -> Q maps -> ranked actions), its backends, ONNX
export with precision variants, and the parity gate that keeps every variant's answers fp32's."""

from adqn.inference.backends import Backend, BackendUnavailableError, available_backends, make_backend
from adqn.inference.export import ExportVerificationError, export_checkpoint, synthetic_states, verify_export
from adqn.inference.model_card import ExportCheck, ModelCard, ParityReport, TensorInfo, load_model_card
from adqn.inference.parity import ParityError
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
    "Backend",
    "BackendUnavailableError",
    "BasePredictor",
    "Checkpoint",
    "EmptyWorkspaceError",
    "ExportCheck",
    "ExportVerificationError",
    "ModelCard",
    "ModelMismatchError",
    "ParityError",
    "ParityReport",
    "Prediction",
    "Predictor",
    "QMaps",
    "TensorInfo",
    "TorchPredictor",
    "available_backends",
    "export_checkpoint",
    "load_checkpoint",
    "load_model_card",
    "make_backend",
    "resolve_checkpoint",
    "synthetic_states",
    "verify_export",
]
