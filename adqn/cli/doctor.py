"""`adqn doctor`: check a real cell and say what to fix."""

from __future__ import annotations

import argparse
from typing import Any

from adqn.cli.args import existing_file

MARKS = {"ok": "ok  ", "warn": "WARN", "fail": "FAIL"}


def register(subparsers: Any) -> None:
    """Add the ``doctor`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "doctor",
        help="check a real cell's SDKs, connections, kinematics and calibration",
        description="Connect to the devices of a cell YAML and check SDK versions, connections, FK "
        "agreement with the project's URDF, camera intrinsics and the calibration's validity and age. "
        "Nothing moves.",
    )
    parser.add_argument("--cell", type=existing_file, required=True, help="cell YAML with a `real:` section")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print one line per check; exit 1 if any failed."""
    from hardware.factory import doctor
    from hardware.real_config import load_cell_config

    checks = doctor(load_cell_config(args.cell))
    for check in checks:
        print(f"[{MARKS[check.status]}] {check.name}: {check.detail}")
        if check.fix and check.status != "ok":
            print(f"        fix: {check.fix}")
    return 0 if all(c.ok for c in checks) else 1
