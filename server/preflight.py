"""Checks run before the server loads its model: is the model file usable, is the port free.

They are cheap and say what to do, so a typo in a path or a port already taken is reported in one line
within a second instead of after the model has loaded (or as a traceback from onnxruntime or uvicorn).
This module imports neither torch nor onnxruntime: :func:`check_model_file` and
:func:`bind_listening_socket` answer before those load; :func:`check_model_card` needs the project's
model card code, which brings torch in.
"""

from __future__ import annotations

import errno
import socket
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

if TYPE_CHECKING:
    from adqn.inference.model_card import ModelCard

EXPORT_HINT = "export one with `adqn export RUN --out MODEL.onnx`, which writes the card beside it"
# ModelProto fields every exported model has: ir_version (1, a varint) and graph (7, length-delimited).
_IR_VERSION, _GRAPH = 1, 7
_VARINT, _I64, _LEN, _I32 = 0, 1, 2, 5


class ModelFileError(ValueError):
    """The model file cannot be served: missing, not ONNX, or without a valid model card."""


class PortUnavailableError(OSError):
    """The address the server should listen on cannot be bound.

    Attributes:
        setting: which setting to change, ``"port"`` or ``"host"``.
    """

    def __init__(self, message: str, *, setting: str) -> None:
        super().__init__(message)
        self.setting = setting

    def __str__(self) -> str:
        return str(self.args[0])


def check_model_file(path: Path) -> None:
    """Check that ``path`` is an ONNX model with a card beside it, reading only the protobuf's framing.

    The top-level fields of the ONNX ``ModelProto`` are walked (skipping their payloads, so a model of
    any size costs microseconds): a JSON or text file, a truncated file or an empty one fails this.

    Raises:
        ModelFileError: naming the file and what to do about it.
    """
    if not path.is_file():
        what = "is a folder, not a file" if path.is_dir() else "does not exist"
        raise ModelFileError(f"{path} {what}: give the path of an .onnx file, or {EXPORT_HINT}")
    with path.open("rb") as stream:
        problem = _onnx_framing_problem(stream, size=path.stat().st_size)
    if problem is not None:
        raise ModelFileError(f"{path} is not an ONNX model ({problem}): {EXPORT_HINT}")
    # Where adqn.inference.model_card.card_path puts the card (that module would bring torch in).
    card = path.with_suffix(".json")
    if not card.is_file():
        raise ModelFileError(f"{path} has no model card {card.name} beside it: {EXPORT_HINT}")


def check_model_card(path: Path) -> ModelCard:
    """The model card beside ``path``, checked to be valid and to describe exactly this file.

    Raises:
        ModelFileError: if the card does not validate or the file's sha256 is not the card's.
    """
    from pydantic import ValidationError

    from adqn.inference.model_card import card_path, load_model_card, sha256_of

    try:
        card = load_model_card(path)
    except FileNotFoundError as err:
        raise ModelFileError(
            f"{path} has no model card {card_path(path).name} beside it: {EXPORT_HINT}"
        ) from err
    except (ValidationError, ValueError) as err:
        first = err.errors()[0]["msg"] if isinstance(err, ValidationError) else str(err)
        raise ModelFileError(
            f"the model card {card_path(path)} is not valid ({first}): {EXPORT_HINT}"
        ) from err
    if sha256_of(path) != card.onnx_sha256:
        raise ModelFileError(
            f"{path} does not match its card (sha256 {card.onnx_sha256[:12]}...): the model was changed "
            "after export; export it again"
        )
    return card


def _onnx_framing_problem(stream: BinaryIO, *, size: int) -> str | None:
    """Why the bytes are not a serialized ONNX ModelProto, or None when their framing is one."""
    seen: set[int] = set()
    while stream.tell() < size:
        tag = _varint(stream)
        if tag is None:
            return "it does not parse as one"
        field, wire = tag >> 3, tag & 7
        if field == 0 or wire not in (_VARINT, _I64, _LEN, _I32):
            return "it does not parse as one"
        if wire == _VARINT:
            if _varint(stream) is None:
                return "it does not parse as one"
        else:
            length = {_I64: 8, _I32: 4}.get(wire) or _varint(stream)
            if length is None or stream.tell() + length > size:
                return "it is truncated or does not parse as one"
            stream.seek(length, 1)
        seen.add(field if (field, wire) in ((_IR_VERSION, _VARINT), (_GRAPH, _LEN)) else -1)
    if not {_IR_VERSION, _GRAPH} <= seen:
        return "it holds no graph"
    return None


def _varint(stream: BinaryIO) -> int | None:
    """A protobuf base-128 varint, or None at the end of the data or past 10 bytes."""
    value = 0
    for shift in range(0, 70, 7):
        byte = stream.read(1)
        if not byte:
            return None
        value |= (byte[0] & 0x7F) << shift
        if byte[0] < 0x80:
            return value
    return None


def bind_listening_socket(host: str, port: int) -> socket.socket:
    """A TCP socket bound to ``host:port``, for uvicorn to serve on.

    Binding it here, before the model loads, both checks the port and holds it: nothing can take it
    while the model is loading.

    Raises:
        PortUnavailableError: if the port is taken or the address is not this machine's.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    # As uvicorn does: allows a restart while old connections linger in TIME_WAIT, never a second
    # listener on the same port.
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as err:
        sock.close()
        if err.errno == errno.EADDRINUSE:
            raise PortUnavailableError(
                "address already in use; pick another port or stop the other server", setting="port"
            ) from err
        if err.errno == errno.EACCES:
            raise PortUnavailableError(
                "permission denied (ports below 1024 need privileges); pick a port above 1023", setting="port"
            ) from err
        raise PortUnavailableError(
            f"cannot listen there ({err.strerror}): bind to an address of this machine, e.g. 127.0.0.1",
            setting="host",
        ) from err
    return sock
