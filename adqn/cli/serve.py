"""`adqn serve`: the grasp server (FastAPI + uvicorn) over an exported ONNX model."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from adqn import SHIPPED_MODEL


def register(subparsers: Any) -> None:
    """Add the ``serve`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "serve",
        help="serve ranked shift/grasp poses over HTTP",
        description="Serve an ONNX model: POST RGB-D frames to /v1/grasps and receive ranked shift and "
        "grasp poses in the robot base frame. Binds to 127.0.0.1 unless --host says otherwise; any other "
        "address needs an API key (--api-key or ADQN_API_KEY). Settings may also come from ADQN_* "
        "environment variables.",
    )
    parser.add_argument("--model", type=Path, default=None, help="ONNX model (default: models/adqn.onnx)")
    parser.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=None, help="TCP port (default 8000)")
    parser.add_argument("--api-key", default=None, help="shared secret expected in X-API-Key")
    parser.add_argument("--calibration", type=Path, default=None, help="hand-eye calibration file")
    parser.add_argument("--threads", type=int, default=None, help="onnxruntime threads")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build the settings (flags over ADQN_* variables) and run the server until interrupted."""
    import os

    from pydantic import ValidationError

    from adqn.cli.main import UserError
    from server.app import run_server
    from server.settings import ServerSettings

    values = {
        key: value
        for key, value in {
            "model": args.model,
            "host": args.host,
            "port": args.port,
            "api_key": args.api_key,
            "calibration": args.calibration,
            "threads": args.threads,
        }.items()
        if value is not None
    }
    if "model" not in values and "ADQN_MODEL" not in os.environ:
        values["model"] = SHIPPED_MODEL
    try:
        settings = ServerSettings(**values)
    except ValidationError as err:
        raise UserError("; ".join(e["msg"] for e in err.errors())) from err
    run_server(settings)
    return 0
