"""Checkpoint files: written atomically by training, read by training (resume) and inference alike.

Checkpoints are read with ``torch.load(weights_only=True)``: a file can hold tensors, containers and
primitive values (and, in files written before numpy values were converted, numpy scalars and arrays),
never arbitrary pickled objects, so loading a checkpoint from elsewhere cannot run code. torch is imported
inside the functions so that :func:`checkpoint_problem` answers a command line in milliseconds.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import Any

CHECKPOINT_NAME = "latest.pt"
# torch.save's legacy format starts with a pickle protocol opcode; the current one is a zip archive.
_PICKLE_MAGIC = b"\x80"
_ZIP_MAGIC = b"PK\x03\x04"


class NotACheckpointError(ValueError):
    """A file given as a checkpoint is something else (an ONNX model, a JSON file, ...)."""


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` to ``path`` atomically (a killed process never leaves half a file).

    numpy scalars in the payload are stored as Python numbers, so the file loads with
    ``weights_only=True`` without allow-listing numpy.
    """
    import torch

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(_plain(payload), tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path, *, mmap: bool = False) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint` (tensors and plain values only).

    Args:
        path: the checkpoint file.
        mmap: map the tensors instead of reading them (fast when only the counters are wanted).

    Raises:
        FileNotFoundError: with a hint when the run has no checkpoint yet.
        NotACheckpointError: if the file is not a torch checkpoint, saying what it is.
    """
    import torch

    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}: the run has not reached its first checkpoint")
    problem = checkpoint_problem(path)
    if problem is not None:
        raise NotACheckpointError(problem)
    with torch.serialization.safe_globals(_numpy_globals()):
        payload: dict[str, Any] = torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    return payload


def checkpoint_problem(path: Path) -> str | None:
    """Why ``path`` is not a torch checkpoint file ("x.onnx is an ONNX model, ..."), or None if it is one.

    Reads only the file's first bytes (and a zip archive's table of contents); imports nothing heavy.
    """
    kind = describe_file(path)
    return None if kind is None else f"{path} is {kind}, not a training checkpoint"


def describe_file(path: Path) -> str | None:
    """What a file that is not a torch checkpoint is ("an ONNX model", "a JSON file"); None for one."""
    with path.open("rb") as stream:
        head = stream.read(64)
    if head.startswith(_ZIP_MAGIC):
        try:
            with zipfile.ZipFile(path) as archive:
                names = archive.namelist()
        except zipfile.BadZipFile:
            return "a damaged zip archive"
        return None if any(name.endswith("/data.pkl") for name in names) else "a zip archive"
    if head.startswith(_PICKLE_MAGIC) and path.suffix != ".onnx":
        return None
    if not head:
        return "an empty file"
    if path.suffix == ".onnx":
        return "an ONNX model"
    if head.lstrip()[:1] in (b"{", b"["):
        return "a JSON file"
    if head.startswith(b"\x89PNG"):
        return "a PNG image"
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        return "a binary file of unknown kind"
    return "a text file"


def _plain(value: Any) -> Any:
    """``value`` with numpy scalars turned into Python numbers, containers walked (tensors untouched)."""
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_plain(item) for item in value]
    if isinstance(value, tuple):
        return tuple(_plain(item) for item in value)
    return value


def _numpy_globals() -> list[Any]:
    """What a weights-only load needs for numpy scalars and arrays in older checkpoints: their
    reconstructors, ndarray and the dtype classes (looked up from objects, so any numpy version works)."""
    import numpy as np

    dtypes = [np.dtype(code) for code in "?bhilqBHILQefdgFDGUS"]
    return [
        np.float64(0.0).__reduce__()[0],  # numpy's scalar reconstructor
        np.zeros(1).__reduce__()[0],  # numpy's array reconstructor
        np.ndarray,
        np.dtype,
        *{type(dtype) for dtype in dtypes},
    ]
