"""Checks run before the server loads its model: is the model file usable, is the port free.

They are cheap and say what to do, so a typo in a path or a port already taken is reported in one line
within a second instead of after the model has loaded (or as a traceback from onnxruntime or uvicorn).
"""

from __future__ import annotations

import errno
import socket
from pathlib import Path

import onnx
from google.protobuf.message import DecodeError
from pydantic import ValidationError

from adqn.inference.model_card import ModelCard, card_path, load_model_card, sha256_of

EXPORT_HINT = "export one with `adqn export RUN --out MODEL.onnx`, which writes the card beside it"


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


def check_model_file(path: Path) -> ModelCard:
    """Check that ``path`` is an ONNX model with its card beside it, without building a session.

    Parsing the protobuf and hashing the file cost a fraction of a second even for the paper-sized model;
    the tensor shapes are checked against the card when the predictor loads it.

    Returns:
        The model card.

    Raises:
        ModelFileError: naming the file and what to do about it.
    """
    if not path.is_file():
        what = "is a folder, not a file" if path.is_dir() else "does not exist"
        raise ModelFileError(f"{path} {what}: give the path of an .onnx file, or {EXPORT_HINT}")
    try:
        model = onnx.load_model(str(path), load_external_data=False)
    except (DecodeError, OSError) as err:
        raise ModelFileError(
            f"{path} is not an ONNX model (it does not parse as one): {EXPORT_HINT}"
        ) from err
    # Protobuf parses some arbitrary bytes (an empty file, some text) into an empty message: a real
    # model has an IR version and a graph with nodes.
    if model.ir_version <= 0 or len(model.graph.node) == 0:
        raise ModelFileError(f"{path} is not an ONNX model (it holds no graph): {EXPORT_HINT}")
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
