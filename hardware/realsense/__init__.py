"""Real RealSense D435 backend over pyrealsense2 (the optional extra ``real``, imported lazily).

Import the backend from its module: ``hardware.realsense.camera.RealSenseCamera``.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from hardware.errors import MissingExtraError


def load_pyrealsense2() -> ModuleType:
    """Import pyrealsense2, or raise MissingExtraError naming the ``real`` extra."""
    try:
        return importlib.import_module("pyrealsense2")
    except ImportError as err:
        raise MissingExtraError("pyrealsense2") from err
