"""`adqn serve`: the grasp server (FastAPI + uvicorn) over an exported ONNX model.

Everything that can be checked cheaply is checked before the model loads (settings, the model file and
its card, the port), so a mistake costs one line and exit code 2, not a traceback after a long start.
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from adqn import SHIPPED_MODEL
from adqn.cli.args import LEVEL_TABLE_HELP

if TYPE_CHECKING:
    from server.settings import ServerSettings

logger = logging.getLogger(__name__)

# Settings field -> the flag that sets it (the environment variable is ADQN_<FIELD>).
FLAGS = {
    "model": "--model",
    "host": "--host",
    "port": "--port",
    "api_key": "--api-key",
    "api_key_file": "--api-key-file",
    "allowed_hosts": "--allowed-host",
    "calibration": "--calibration",
    "cell": "--cell",
    "threads": "--threads",
    "processes": "--workers",
    "backend": "--backend",
    "level_table": "--level-table",
}


def register(subparsers: Any) -> None:
    """Add the ``serve`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "serve",
        help="serve ranked shift/grasp poses over HTTP",
        description="Serve an ONNX model: POST RGB-D frames to /v1/grasps and receive ranked shift and "
        "grasp poses in the robot base frame; interactive docs at /docs (served offline). Binds to "
        "127.0.0.1 unless --host says otherwise; any other address needs an API key (--api-key-file or "
        "ADQN_API_KEY) and answers only its own Host names (--allowed-host). Settings may also come from "
        "ADQN_* environment variables.",
    )
    parser.add_argument("--model", type=Path, default=None, help="ONNX model (default: models/adqn.onnx)")
    _access_arguments(parser)
    _cell_arguments(parser)
    parser.set_defaults(func=run)


def _access_arguments(parser: argparse.ArgumentParser) -> None:
    """Where the server listens and whom it answers."""
    parser.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=None, help="TCP port, 1-65535 (default 8000)")
    parser.add_argument(
        "--api-key-file",
        type=Path,
        default=None,
        help="file whose first line is the shared secret expected in X-API-Key (or set ADQN_API_KEY)",
    )
    parser.add_argument(
        "--api-key",
        default=None,
        help="the secret itself; visible to anyone listing processes: prefer --api-key-file or ADQN_API_KEY",
    )
    parser.add_argument(
        "--allowed-host",
        dest="allowed_hosts",
        action="append",
        default=None,
        metavar="NAME",
        help="off loopback: a Host name clients use for this server (repeat; default: the bind address, "
        "localhost and this machine's names)",
    )


def _cell_arguments(parser: argparse.ArgumentParser) -> None:
    """The cell the answers are for (cameras, workspace) and what runs the model."""
    parser.add_argument(
        "--calibration",
        action="append",
        default=None,
        metavar="[NAME=]FILE",
        help="a hand-eye calibration file from adqn calibrate (repeat for several cameras; NAME defaults to "
        "the file's name without suffix): an eye-to-hand file lets requests name the fixed camera "
        '("camera": NAME) instead of sending T_base_cam; an eye-in-hand file lets them send T_base_flange',
    )
    parser.add_argument(
        "--cell",
        type=Path,
        default=None,
        metavar="FILE",
        help="cell YAML whose workspace (bounds, yaw over the bin) and table height the heightmap covers; "
        "it must have the model's trained heightmap size (default: the model card's workspace)",
    )
    parser.add_argument(
        "--level-table",
        action="store_const",
        const=True,
        default=None,
        help=LEVEL_TABLE_HELP + ", reported per view in the answer (or set ADQN_LEVEL_TABLE=1)",
    )
    parser.add_argument("--threads", type=int, default=None, help="inference threads (default: all cores)")
    parser.add_argument(
        "--workers",
        dest="processes",
        type=int,
        default=None,
        help="server processes on the one port, each with its own model and its own queue of "
        "ADQN_MAX_IN_FLIGHT requests (default 1); --threads then defaults to the cores divided among them",
    )
    parser.add_argument(
        "--backend",
        default=None,
        help="what runs the model: auto (the fastest on this CPU of those whose variant passed its parity "
        "gate, timed at start), ort (default), openvino (needs the fast extra), int8 (NAME-int8.onnx beside "
        "the model), cuda (onnxruntime-gpu)",
    )


def run(args: argparse.Namespace) -> int:
    """Build the settings (flags over ADQN_* variables), check them, and serve until interrupted.

    Returns:
        0 after a clean shutdown, 3 if the server did not start (the log says why).

    Raises:
        UserError: for bad settings, an unusable model file or a port that cannot be bound.
    """
    from adqn.cli.main import UserError
    from server.preflight import ModelFileError, PortUnavailableError, bind_listening_socket, check_model_file

    settings = build_settings(args)
    given = _given(args)
    # Cheap checks first, before torch and onnxruntime are even imported: a typo costs a second.
    try:
        check_model_file(settings.model)
    except ModelFileError as err:
        raise UserError(f"{_name('model', given)} {err}") from err
    try:
        sock = bind_listening_socket(settings.host, settings.port)
    except PortUnavailableError as err:
        value = settings.port if err.setting == "port" else settings.host
        raise UserError(f"{_name(err.setting, given)} {value}: {err}") from err
    try:
        from server.preflight import check_model_card
        from server.runner import run_server

        card = check_model_card(settings.model)
    except ModelFileError as err:
        sock.close()
        raise UserError(f"{_name('model', given)} {err}") from err
    try:
        from server.workspace import workspace_of

        workspace_of(settings.cell, card.heightmap_spec)
    except ValueError as err:
        sock.close()
        raise UserError(f"{_name('cell', given)} {err}") from err
    try:
        from adqn.inference.backends import BackendUnavailableError
        from adqn.inference.parity import ParityError
        from adqn.inference.selection import check_backend

        check_backend(settings.model, settings.backend)
    except (BackendUnavailableError, ParityError, FileNotFoundError, ValueError) as err:
        sock.close()
        raise UserError(f"{_name('backend', given)} {settings.backend}: {err}") from err
    return 0 if run_server(settings, sock=sock) else 3


def build_settings(args: argparse.Namespace) -> ServerSettings:
    """The server's settings: flags over ``ADQN_*`` variables, the shipped model by default.

    A key given with ``--api-key`` works but is warned about: any user of the machine can read it in
    the process list.

    Raises:
        UserError: naming the flag or variable whose value is refused.
    """
    from pydantic import ValidationError

    from adqn.cli.main import UserError
    from server.settings import ServerSettings

    given = _given(args)
    values = dict(given)
    if "model" not in values and "ADQN_MODEL" not in os.environ:
        values["model"] = SHIPPED_MODEL
    if "api_key" in given:
        logger.warning(
            "--api-key is visible in the process list to every user of this machine: give the key with "
            "--api-key-file FILE or the ADQN_API_KEY environment variable instead"
        )
    try:
        return ServerSettings(**values)
    except ValidationError as err:
        raise UserError("; ".join(_describe(error, given) for error in err.errors())) from err


def _given(args: argparse.Namespace) -> dict[str, Any]:
    return {field: getattr(args, field) for field in FLAGS if getattr(args, field, None) is not None}


def _name(field: str, given: dict[str, object]) -> str:
    """The flag, or the environment variable when that is where the value came from."""
    variable = f"ADQN_{field.upper()}"
    if field not in given and variable in os.environ:
        return variable
    return FLAGS.get(field, variable)


def _describe(error: Any, given: dict[str, object]) -> str:
    # A validator's own message is the useful one; pydantic prefixes it with "Value error, ".
    cause = error.get("ctx", {}).get("error")
    message = str(cause) if cause is not None else str(error["msg"])
    loc = error.get("loc", ())
    return f"{_name(str(loc[0]), given)}: {message}" if loc else message
