"""ADQN: Attention-DQN grasping in clutter with shift and grasp actions."""

__version__ = "0.1.0"

from pathlib import Path

# Models shipped with the project (ONNX + card); `adqn demo` and `adqn serve` default to SHIPPED_MODEL.
MODELS_DIR = Path(__file__).resolve().parents[1] / "models"
SHIPPED_MODEL = MODELS_DIR / "adqn.onnx"
